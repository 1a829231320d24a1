#include "model/skeleton.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <set>

#include "core/error.h"

namespace hs::model {

namespace {

Eigen::Vector3d Centroid(const Vertices& V, const std::vector<int>& indices) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i : indices) c += V.row(i).transpose();
  return c / static_cast<double>(indices.size());
}

double AngleDeg(const Eigen::Matrix3d& R) {
  // Via the quaternion: acos of the trace loses half the digits near 0.
  return Eigen::AngleAxisd(Eigen::Quaterniond(R).normalized()).angle() * 180.0 / std::numbers::pi;
}

}  // namespace

Rigid3d Skeleton::ParentFromBone(int bone) const {
  const int p = kBones[bone].parent_bone;
  if (p < 0) return WorldFromBone(bone);
  return Rigid3d(LocalRotation(bone), Eigen::Vector3d(lengths[p], 0.0, 0.0));
}

Eigen::Matrix3d Skeleton::LocalRotation(int bone) const {
  const int p = kBones[bone].parent_bone;
  if (p < 0) return rotations[bone];
  return rotations[p].transpose() * rotations[bone];
}

KeyPoints EstimateKeyPoints(const HandTemplate& t, const Vertices& V) {
  if (V.rows() != t.mesh.V.rows())
    throw InputError(Concat("mesh has ", V.rows(), " vertices but the template (id ", t.id, ") has ",
                            t.mesh.V.rows(), ": it is not in template topology"));
  KeyPoints points;
  for (int j = 0; j < kNumJoints; ++j) {
    HS_CHECK(!t.joint_vertices[j].empty(), "template joint ", kJointNames[j], " has no vertices");
    const std::vector<double>& w = t.joint_weights[j];
    if (w.empty()) {
      points.row(j) = Centroid(V, t.joint_vertices[j]).transpose();
      continue;
    }
    HS_CHECK(w.size() == t.joint_vertices[j].size(), "template joint ", kJointNames[j], ": ", w.size(),
             " weights for ", t.joint_vertices[j].size(), " vertices");
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < w.size(); ++k) p += w[k] * V.row(t.joint_vertices[j][k]).transpose();
    points.row(j) = p.transpose();
  }
  for (int d = 0; d < kNumFingertips; ++d) {
    HS_CHECK(!t.fingertip_vertices[d].empty(), "template fingertip ", kFingertipNames[d], " has no vertices");
    points.row(kNumJoints + d) = Centroid(V, t.fingertip_vertices[d]).transpose();
  }
  if (!points.allFinite()) throw InputError("mesh has non-finite vertices at the joint rings");
  return points;
}

Skeleton SkeletonFromKeyPoints(const KeyPoints& points) {
  Skeleton s;
  s.points = points;
  std::array<Eigen::Vector3d, kNumBones> x;
  for (int b = 0; b < kNumBones; ++b) {
    const Eigen::Vector3d d = s.End(b) - s.Origin(b);
    s.lengths[b] = d.norm();
    if (!(s.lengths[b] > 1e-9))
      throw InputError(Concat("bone ", b, " (", kJointNames[kBones[b].from], " -> ",
                              kBones[b].to < kNumJoints ? kJointNames[kBones[b].to]
                                                        : kFingertipNames[kBones[b].to - kNumJoints],
                              ") has zero length: joint rings collapsed"));
    x[b] = d / s.lengths[b];
  }
  // Root frame from the palm plane.
  const Eigen::Vector3d wrist = points.row(kWrist);
  Eigen::Vector3d n = (Eigen::Vector3d(points.row(kIndexMcp)) - wrist)
                          .cross(Eigen::Vector3d(points.row(kLittleMcp)) - wrist);
  n -= n.dot(x[0]) * x[0];
  if (!(n.norm() > 1e-9 * (1.0 + s.lengths[0])))
    throw InputError("palm plane (wrist, index MCP, little MCP) is degenerate or contains the wrist->palm axis");
  n.normalize();
  s.rotations[0].col(0) = x[0];
  s.rotations[0].col(1) = n;
  s.rotations[0].col(2) = x[0].cross(n);
  for (int b = 1; b < kNumBones; ++b) {
    const int p = kBones[b].parent_bone;
    // Minimal rotation taking the parent's x onto ours, applied to the parent's frame.
    const Eigen::Matrix3d R = Eigen::Quaterniond::FromTwoVectors(x[p], x[b]).toRotationMatrix();
    Eigen::Vector3d y = R * s.rotations[p].col(1);
    y -= y.dot(x[b]) * x[b];  // remove round-off
    y.normalize();
    s.rotations[b].col(0) = x[b];
    s.rotations[b].col(1) = y;
    s.rotations[b].col(2) = x[b].cross(y);
  }
  return s;
}

Eigen::Vector3d AffineLandmark::Evaluate(const Vertices& V) const {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < vertices.size(); ++k) {
    HS_CHECK(vertices[k] >= 0 && vertices[k] < V.rows(), "landmark vertex ", vertices[k]);
    p += weights[k] * V.row(vertices[k]).transpose();
  }
  return p;
}

AffineLandmark MakeAffineLandmark(const HandTemplate& t, const Eigen::Vector3d& point, int part, double radius_mm) {
  AffineLandmark l;
  for (int i = 0; i < t.mesh.NumVertices(); ++i)
    if ((part < 0 || t.mesh.labels[i] == part) && (t.mesh.V.row(i).transpose() - point).norm() <= radius_mm)
      l.vertices.push_back(i);
  if (l.vertices.size() < 4)
    throw InputError(Concat("landmark at (", point.transpose(), "): only ", l.vertices.size(), " template vertices of part ",
                            part, " within ", radius_mm, " mm"));
  // Minimum-norm w with A w = b, A = [V^T; 1^T] (4 x n), b = [point; 1]; centred for conditioning.
  const int n = static_cast<int>(l.vertices.size());
  Eigen::MatrixXd A(4, n);
  for (int k = 0; k < n; ++k) {
    A.block<3, 1>(0, k) = t.mesh.V.row(l.vertices[k]).transpose() - point;
    A(3, k) = 1.0;
  }
  const Eigen::Matrix4d AAt = A * A.transpose();
  Eigen::Vector4d b(0, 0, 0, 1);
  const Eigen::FullPivLU<Eigen::Matrix4d> lu(AAt);
  if (lu.rank() < 4) throw InputError(Concat("landmark at (", point.transpose(), "): its template vertices are coplanar"));
  const Eigen::VectorXd w = A.transpose() * lu.solve(b);
  l.weights.assign(w.data(), w.data() + n);
  return l;
}

Skeleton EstimateSkeleton(const HandTemplate& t, const Vertices& V, FrameTwist twist, const AffineLandmark& thumb_cmc) {
  Skeleton s = SkeletonFromKeyPoints(EstimateKeyPoints(t, V));
  if (twist == FrameTwist::kTransport) return s;
  HS_CHECK(t.mesh.HasLabels(), "template has no part labels");
  const Skeleton ts = SkeletonFromKeyPoints(EstimateKeyPoints(t, t.mesh.V));
  const std::vector<int> cmc = PartBoundaryVertices(t.mesh.NumVertices(), t.mesh.F, t.mesh.labels, kPalm,
                                                    kThumbMetacarpal);
  if (!thumb_cmc.empty()) {
    s.thumb_cmc = thumb_cmc.Evaluate(V);
    s.has_thumb_cmc = true;
  } else if (!cmc.empty()) {
    s.thumb_cmc = Centroid(V, cmc);
    s.has_thumb_cmc = true;
  }
  std::array<std::vector<int>, kNumParts> part_vertices;
  for (int i = 0; i < t.mesh.NumVertices(); ++i) part_vertices[t.mesh.labels[i]].push_back(i);
  for (int b = 0; b < kNumBones; ++b) {
    const int part = kBones[b].part;
    if (part == kPalm || part_vertices[part].size() < 3) continue;
    const auto& idx = part_vertices[part];
    Vertices src(idx.size(), 3), dst(idx.size(), 3);
    for (size_t k = 0; k < idx.size(); ++k) {
      src.row(k) = t.mesh.V.row(idx[k]);
      dst.row(k) = V.row(idx[k]);
    }
    const Eigen::Matrix3d R = FitRigid(src, dst).rotation.toRotationMatrix();
    const Eigen::Vector3d x = s.rotations[b].col(0);
    Eigen::Vector3d y = R * ts.rotations[b].col(1);
    y -= y.dot(x) * x;
    if (!(y.norm() > 1e-3)) continue;  // the fit turned y onto the bone: keep the transported frame
    y.normalize();
    s.rotations[b].col(1) = y;
    s.rotations[b].col(2) = x.cross(y);
  }
  return s;
}

std::array<double, kNumBones> RelativeRotationAnglesDeg(const Skeleton& s, const Skeleton& ref) {
  std::array<double, kNumBones> out{};
  for (int b = 0; b < kNumBones; ++b) out[b] = AngleDeg(ref.LocalRotation(b) * s.LocalRotation(b).transpose());
  return out;
}

std::array<int, 2> JointPartPair(int joint) {
  for (int b = 0; b < kNumBones; ++b) {
    if (kBones[b].from != joint || kBones[b].parent_bone < 0) continue;
    if (joint == kPalmCentre) break;
    return {kBones[kBones[b].parent_bone].part, kBones[b].part};
  }
  return {-1, -1};
}

std::vector<int> PartBoundaryVertices(int num_vertices, const Faces& F, const std::vector<int>& labels, int a,
                                      int b) {
  HS_CHECK(static_cast<int>(labels.size()) == num_vertices, "", labels.size(), " labels for ", num_vertices);
  std::set<int> out;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int u = F(f, k), v = F(f, (k + 1) % 3);
      HS_CHECK(u >= 0 && u < num_vertices && v >= 0 && v < num_vertices, "face ", f, " out of range");
      if ((labels[u] == a && labels[v] == b) || (labels[u] == b && labels[v] == a)) {
        out.insert(u);
        out.insert(v);
      }
    }
  return {out.begin(), out.end()};
}

std::array<std::vector<int>, kNumJoints> JointRingsFromLabels(int num_vertices, const Faces& F,
                                                              const std::vector<int>& labels) {
  HS_CHECK(static_cast<int>(labels.size()) == num_vertices, "", labels.size(), " labels for ", num_vertices);
  std::map<std::pair<int, int>, int> pair_to_joint;
  for (int j = 0; j < kNumJoints; ++j) {
    const auto pp = JointPartPair(j);
    if (pp[0] >= 0) pair_to_joint[{std::min(pp[0], pp[1]), std::max(pp[0], pp[1])}] = j;
  }
  std::array<std::set<int>, kNumJoints> rings;
  std::map<std::pair<int, int>, int> edge_count;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      HS_CHECK(a >= 0 && a < num_vertices && b >= 0 && b < num_vertices, "face ", f, " out of range");
      ++edge_count[{std::min(a, b), std::max(a, b)}];
      const int la = labels[a], lb = labels[b];
      if (la == lb) continue;
      auto it = pair_to_joint.find({std::min(la, lb), std::max(la, lb)});
      if (it == pair_to_joint.end()) continue;
      rings[it->second].insert(a);
      rings[it->second].insert(b);
    }
  // Wrist: boundary edges (used by one face) whose both ends are palm vertices.
  for (const auto& [edge, count] : edge_count)
    if (count == 1 && labels[edge.first] == kPalm && labels[edge.second] == kPalm) {
      rings[kWrist].insert(edge.first);
      rings[kWrist].insert(edge.second);
    }
  std::array<std::vector<int>, kNumJoints> out;
  for (int j = 0; j < kNumJoints; ++j) out[j].assign(rings[j].begin(), rings[j].end());
  return out;
}

}  // namespace hs::model
