#include "register/articulated_pose.h"

#include <Eigen/SVD>
#include <chrono>
#include <algorithm>
#include <cmath>
#include <optional>

#include "core/error.h"
#include "core/geometry.h"
#include "core/mesh_measures.h"
#include "core/timing.h"
#include "model/hand_topology.h"
#include "model/skeleton.h"

namespace hs::reg {

using model::kBones;
using model::kNumBones;

namespace {

// Swing-twist decomposition R = swing * twist (twist about `axis`, unit): the swing.
Eigen::Matrix3d WithoutTwist(const Eigen::Matrix3d& R, const Eigen::Vector3d& axis) {
  const Eigen::Quaterniond q(R);
  const Eigen::Vector3d along = q.vec().dot(axis) * axis;
  Eigen::Quaterniond twist(q.w(), along.x(), along.y(), along.z());
  if (twist.norm() < 1e-12) return R;  // a half turn about a perpendicular axis: no twist part
  twist.normalize();
  return (q * twist.conjugate()).toRotationMatrix();
}

// The rotation about `axis` (unit) nearest to R: the twist of its swing-twist decomposition.
Eigen::Matrix3d TwistAbout(const Eigen::Matrix3d& R, const Eigen::Vector3d& axis) {
  const Eigen::Quaterniond q(R);
  const Eigen::Vector3d along = q.vec().dot(axis) * axis;
  Eigen::Quaterniond twist(q.w(), along.x(), along.y(), along.z());
  if (twist.norm() < 1e-12) return Eigen::Matrix3d::Identity();
  return twist.normalized().toRotationMatrix();
}

// PIP, DIP and the thumb's IP: bones whose parent is itself a digit bone past the MCP.
bool IsInterphalangeal(int b) {
  const int parent = kBones[b].parent_bone;
  return parent > 0 && kBones[parent].part != model::kPalm && kBones[parent].part != model::kThumbMetacarpal;
}

// Per-bone affine x = A v + t (rest -> posed): rotations, the root's scale along the
// hand's axes (palm length and breadth differ between hands independently) and the
// digit bones' uniform scales.
struct Motion {
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d operator*(const Eigen::Vector3d& v) const { return A * v + t; }
  Motion operator*(const Motion& o) const { return {A * o.A, A * o.t + t}; }
};

// The rotation R about the line through `pivot`, as a motion.
Motion RotationAbout(const Eigen::Matrix3d& R, const Eigen::Vector3d& pivot) { return {R, pivot - R * pivot}; }

// What SearchFingerPostures needs of the pose fit's state.
struct FingerSearchInput {
  const model::HandTemplate& hand_template;
  const model::KeyPoints& rest_joints;                          // of the template as it lies
  const Vertices& normals;                                      // the template's vertex normals
  const std::vector<int>& bone_of_vertex;
  const std::array<std::vector<int>, kNumBones>& samples;       // per bone, its subtree's sample vertices
  const TriangleTree& scan;
  const Vertices& face_normals;
  const Vertices& scan_vertices;
  double cos_max_normal_angle;
};

// A finger's posture about the template's rest joints, degrees: flexion at the MCP, PIP
// and DIP (towards the palm positive), abduction at the MCP (about the palm's normal).
struct FingerPosture {
  double mcp = 0, abduction = 0, pip = 0, dip = 0;
};

// Every finger's posture (index to little; the thumb is left to the ICP) from a grid over
// the postures a hand takes, then a pattern search from the best, scored by how well the
// finger and the scan explain each other. Started from straight fingers, the ICP brings a
// finger flexed by more than about 30 degrees onto its neighbour (the flexed finger's scan
// is beyond the match threshold, the neighbour within it). Only the fingers' bones of T
// change, and only where the search beats their current posture.
void SearchFingerPostures(const FingerSearchInput& in, std::vector<Motion>& T) {
  const model::HandTemplate& t = in.hand_template;
  const model::KeyPoints& J0 = in.rest_joints;
  // Coarse subsets: the search compares postures several mm apart.
  constexpr int kSampleStride = 4;      // of the bones' samples
  constexpr int kScanSamples = 1500;    // scan vertices (whole scan) for the scan -> hand term
  constexpr double kTruncation = 10.0;  // mm: a distance counts at most this much (squared)
  constexpr double kExplained = 2.0;    // mm: scan points this close to the rest of the hand are its
  const Eigen::Vector3d palm_normal = Eigen::Vector3d::UnitZ();
  auto Radians = [](double a) { return a * M_PI / 180.0; };
  auto FlexionAxis = [&](int b) {
    const Eigen::Vector3d a = (J0.row(kBones[b].to) - J0.row(kBones[b].from)).transpose().cross(palm_normal);
    return Eigen::Vector3d(a.norm() > 1e-9 ? a.normalized() : Eigen::Vector3d::UnitX());
  };
  auto Rest = [&](int i) { return Eigen::Vector3d(t.mesh.V.row(i).transpose()); };
  const int scan_stride = std::max<int>(1, static_cast<int>(in.scan_vertices.rows()) / kScanSamples);

  for (int finger = 1; finger <= 4; ++finger) {
    const int metacarpal = 4 * finger, proximal = metacarpal + 1, middle = metacarpal + 2, distal = metacarpal + 3;
    std::vector<int> S;  // the finger's samples
    for (size_t k = 0; k < in.samples[proximal].size(); k += kSampleStride) S.push_back(in.samples[proximal][k]);
    if (S.size() < 10) continue;
    const int ns = static_cast<int>(S.size());
    // The rest of the hand as posed now, and the scan points this finger may explain:
    // within its reach of the MCP and not explained by the rest of the hand.
    std::vector<Eigen::Vector3d> others;
    for (int b = 0; b < kNumBones; ++b) {
      if (b == proximal || b == middle || b == distal) continue;
      for (size_t k = 0; k < in.samples[b].size(); k += kSampleStride) {
        const int i = in.samples[b][k];
        if (in.bone_of_vertex[i] == b) others.push_back(T[b] * Rest(i));
      }
    }
    const Eigen::Vector3d mcp_rest = J0.row(kBones[proximal].from).transpose();
    const Eigen::Vector3d pip_rest = J0.row(kBones[middle].from).transpose();
    const Eigen::Vector3d dip_rest = J0.row(kBones[distal].from).transpose();
    const Eigen::Vector3d mcp = T[metacarpal] * mcp_rest;
    const double reach = 1.25 * (J0.row(kBones[distal].to).transpose() - mcp_rest).norm();
    std::vector<Eigen::Vector3d> zone;
    std::vector<double> zone_other;  // squared distance to the rest of the hand, truncated
    for (int k = 0; k < in.scan_vertices.rows(); k += scan_stride) {
      const Eigen::Vector3d p = in.scan_vertices.row(k).transpose();
      if ((p - mcp).norm() > reach) continue;
      double d2 = kTruncation * kTruncation;
      for (const Eigen::Vector3d& o : others) d2 = std::min(d2, (p - o).squaredNorm());
      if (d2 < kExplained * kExplained) continue;
      zone.push_back(p);
      zone_other.push_back(d2);
    }
    const Eigen::Vector3d axis_proximal = FlexionAxis(proximal), axis_middle = FlexionAxis(middle),
                          axis_distal = FlexionAxis(distal);
    // For the zone -> finger term the finger is three capsules (a point's distance to the
    // skin: its distance to the bone's axis less the bone's radius), far cheaper than its
    // samples and as good at the search's resolution. Radius: the median distance of the
    // bone's samples to its axis, at rest.
    const std::array<int, 3> bones = {proximal, middle, distal};
    std::array<double, 3> radius{};
    for (int j = 0; j < 3; ++j) {
      std::vector<double> r;
      for (int i : S)
        if (in.bone_of_vertex[i] == bones[j])
          r.push_back(PointSegmentDistance(Rest(i), J0.row(kBones[bones[j]].from).transpose(),
                                        J0.row(kBones[bones[j]].to).transpose()));
      if (r.empty()) continue;
      std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
      radius[j] = r[r.size() / 2];
    }
    using FingerMotions = std::array<Motion, 3>;  // proximal, middle, distal
    auto MotionsOf = [&](const FingerPosture& f) {
      const Eigen::Matrix3d at_mcp = Eigen::AngleAxisd(Radians(f.abduction), palm_normal).toRotationMatrix() *
                                     Eigen::AngleAxisd(Radians(f.mcp), axis_proximal).toRotationMatrix();
      FingerMotions M;
      M[0] = T[metacarpal] * RotationAbout(at_mcp, mcp_rest);
      M[1] = M[0] * RotationAbout(Eigen::AngleAxisd(Radians(f.pip), axis_middle).toRotationMatrix(), pip_rest);
      M[2] = M[1] * RotationAbout(Eigen::AngleAxisd(Radians(f.dip), axis_distal).toRotationMatrix(), dip_rest);
      return M;
    };
    // Mean truncated squared distance, finger -> scan (with compatible normals; every
    // stride-th sample) plus scan zone -> hand. hint: per sample, a scan face near its
    // answer (read only while calls run in parallel); faces: if given, the faces found.
    std::vector<int> hint(ns, -1);
    auto Score = [&](const FingerMotions& M, int stride, std::vector<int>* faces = nullptr) {
      double forward = 0;
      int used = 0;
      for (int k = 0; k < ns; k += stride, ++used) {
        const int i = S[k];
        const Motion& Mb = M[std::clamp(in.bone_of_vertex[i] - proximal, 0, 2)];
        const TriangleTree::Hit h = in.scan.Closest(Mb * Rest(i), hint[k], kTruncation);
        if (faces) (*faces)[k] = h.face;
        double d2 = kTruncation * kTruncation;
        if (h.face >= 0 && (Mb.A * Eigen::Vector3d(in.normals.row(i).transpose()))
                                   .normalized()
                                   .dot(in.face_normals.row(h.face).transpose()) >= in.cos_max_normal_angle)
          d2 = std::min(d2, h.distance * h.distance);
        forward += d2;
      }
      std::array<Eigen::Vector3d, 3> from, to;
      for (int j = 0; j < 3; ++j) {
        from[j] = M[j] * Eigen::Vector3d(J0.row(kBones[bones[j]].from).transpose());
        to[j] = M[j] * Eigen::Vector3d(J0.row(kBones[bones[j]].to).transpose());
      }
      double reverse = 0;
      for (size_t z = 0; z < zone.size(); ++z) {
        double d2 = zone_other[z];
        for (int j = 0; j < 3; ++j) {
          const double d = PointSegmentDistance(zone[z], from[j], to[j]) - radius[j];
          d2 = std::min(d2, d * d);
        }
        reverse += d2;
      }
      return forward / used + (zone.empty() ? 0.0 : reverse / zone.size());
    };
    // The best of `candidates` if it beats best_score (ties: the first), else -1.
    double best_score = 0;
    auto BestOf = [&](const std::vector<FingerPosture>& candidates, int stride) {
      std::vector<double> scores(candidates.size());
#pragma omp parallel for schedule(dynamic)
      for (int c = 0; c < static_cast<int>(candidates.size()); ++c) scores[c] = Score(MotionsOf(candidates[c]), stride);
      int best = -1;
      for (int c = 0; c < static_cast<int>(candidates.size()); ++c)
        if (scores[c] < best_score) {
          best_score = scores[c];
          best = c;
        }
      return best;
    };
    // Flexion -10 to 70 degrees at the MCP, 0 to 80 at the PIP with the DIP following
    // (0.7 of the PIP), abduction -12 to 12: the range of the wide preset and beyond;
    // against the finger as posed now. A third of the samples: the grid's postures are
    // 10 to 20 degrees apart.
    constexpr int kGridStride = 3;
    std::vector<FingerPosture> grid;
    for (double mcp = -10; mcp <= 70; mcp += 10)
      for (double pip = 0; pip <= 80; pip += 20)
        for (double abduction = -12; abduction <= 12; abduction += 12) grid.push_back({mcp, abduction, pip, 0.7 * pip});
    best_score = Score({T[proximal], T[middle], T[distal]}, kGridStride);
    const int g = BestOf(grid, kGridStride);
    if (g < 0) continue;
    // Pattern search, all samples: the best of the 8 neighbours (each angle up and down by
    // the step) while one improves, at 5 then 2.5 degrees; the hints from the best so far.
    FingerPosture posture = grid[g];
    best_score = Score(MotionsOf(posture), 1, &hint);
    for (double step = 5.0; step >= 2.5; step /= 2) {
      for (;;) {
        std::vector<FingerPosture> neighbours;
        for (double* angle : {&posture.mcp, &posture.abduction, &posture.pip, &posture.dip})
          for (const double sign : {-1.0, 1.0}) {
            *angle += sign * step;
            neighbours.push_back(posture);
            *angle -= sign * step;
          }
        const int n = BestOf(neighbours, 1);
        if (n < 0) break;
        posture = neighbours[n];
        Score(MotionsOf(posture), 1, &hint);
      }
    }
    const FingerMotions M = MotionsOf(posture);
    T[proximal] = M[0];
    T[middle] = M[1];
    T[distal] = M[2];
  }
}

}  // namespace

void ArticulatedPoseOptions::Check() const {
  HS_CHECK(sweeps >= 1 && iterations_per_bone >= 1, "sweeps ", sweeps, " iterations ", iterations_per_bone);
  HS_CHECK(start_distance_mm >= end_distance_mm && end_distance_mm > 0, "distances ", start_distance_mm, " ",
           end_distance_mm);
  HS_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180, "max_normal_angle_deg ", max_normal_angle_deg);
  HS_CHECK(vertex_stride >= 1, "vertex_stride ", vertex_stride);
  HS_CHECK(joint_slack_mm >= 0, "joint_slack_mm ", joint_slack_mm);
  HS_CHECK(max_reverse_distance_mm > 0, "max_reverse_distance_mm ", max_reverse_distance_mm);
}

nlohmann::json ArticulatedPose::ToJson() const {
  return {{"root_axis_scale", {root_axis_scale.x(), root_axis_scale.y(), root_axis_scale.z()}}, {"inlier_rmse_mm", inlier_rmse}, {"fitness", fitness}, {"seconds", seconds},
          {"finger_search_seconds", finger_search_seconds}};
}

ArticulatedPose FitArticulatedPose(const model::HandTemplate& t, const model::SkinningWeights& weights,
                                   const TriangleTree& query, const Vertices& face_normals,
                                   const Vertices& scan_vertices, const Vertices& scan_vertex_normals,
                                   const std::vector<bool>& wrist_cap, const ArticulatedPoseOptions& o,
                                   const std::vector<Eigen::Affine3d>* initial) {
  o.Check();
  const auto start = std::chrono::steady_clock::now();
  const int nv = t.mesh.NumVertices();
  if (weights.NumVertices() != nv || weights.NumBones() != kNumBones)
    throw InputError(Concat("skinning weights have ", weights.NumVertices(), " vertices and ", weights.NumBones(),
                            " bones; the template has ", nv, " vertices and ", kNumBones, " bones"));
  HS_CHECK(t.mesh.HasLabels(), "template without part labels");
  HS_CHECK(static_cast<int>(wrist_cap.size()) == nv, "wrist cap mask size ", wrist_cap.size());
  const Vertices normals = t.mesh.HasNormals() ? t.mesh.normals : VertexNormals(t.mesh);
  const model::KeyPoints J0 = model::EstimateKeyPoints(t, t.mesh.V);

  // The bone that moves each part, and each bone's subtree (itself and its descendants).
  std::array<int, model::kNumParts> bone_of_part{};
  for (int b = 0; b < kNumBones; ++b)
    if (kBones[b].part != model::kPalm || b == 0) bone_of_part[kBones[b].part] = b;
  std::array<std::vector<int>, kNumBones> subtree;
  for (int b = 0; b < kNumBones; ++b)
    for (int c = 0; c < kNumBones; ++c)
      for (int a = c; a >= 0; a = kBones[a].parent_bone)
        if (a == b) {
          subtree[b].push_back(c);
          break;
        }
  // Samples per bone: vertices of the parts in its subtree (fitted bones only).
  std::array<std::vector<int>, kNumBones> samples;
  // Per bone, the positions in samples[b] in spatial order: the order of its closest-point
  // queries (coherent queries, triangle_tree.h).
  std::array<std::vector<int>, kNumBones> query_order;
  std::vector<int> bone_of_vertex(nv);
  for (int i = 0; i < nv; ++i) bone_of_vertex[i] = bone_of_part[t.mesh.labels[i]];
  for (int b = 0; b < kNumBones; ++b) {
    if (kBones[b].part == model::kPalm && b != 0) continue;
    std::vector<bool> in(kNumBones, false);
    for (int c : subtree[b]) in[c] = true;
    for (int i = 0, k = 0; i < nv; ++i) {
      if (wrist_cap[i] || !in[bone_of_vertex[i]]) continue;
      if (b == 0 && bone_of_vertex[i] != 0 && !o.root_whole_hand) continue;  // the root fits the palm alone
      // ... without its proximal band: the scan goes on into the forearm there, so that
      // band would let the palm slide or stretch along the forearm.
      if (b == 0 && t.mesh.V(i, 1) < o.root_proximal_band_mm) continue;
      if (k++ % o.vertex_stride == 0) samples[b].push_back(i);
    }
    const std::vector<int> spatial = SpatialOrder(t.mesh.V, samples[b]);
    std::vector<int> position(nv, -1);
    for (int k = 0; k < static_cast<int>(samples[b].size()); ++k) position[samples[b][k]] = k;
    for (const int i : spatial) query_order[b].push_back(position[i]);
  }

  std::vector<Motion> T(kNumBones);
  if (initial) {
    HS_CHECK(static_cast<int>(initial->size()) == kNumBones, "initial bone transforms ", initial->size());
    for (int b = 0; b < kNumBones; ++b) {
      T[b].A = (*initial)[b].linear();
      T[b].t = (*initial)[b].translation();
    }
  }
  std::vector<double> relative_scale(kNumBones, 1.0);
  Eigen::Vector3d root_axis_scale = Eigen::Vector3d::Ones();
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);
  double last_sq = 0, finger_search_seconds = 0;
  int last_inliers = 0, last_total = 0;
  const TriangleTree* scan = &query;
  // Per template vertex, the scan face of its last closest point (the search's hint).
  std::vector<int> scan_hint(nv, -1);
  // The posed template's tree, refitted every sweep, and per scan sample its last face.
  std::optional<TriangleTree> template_tree;
  std::vector<int> template_hint, reverse_order;
  auto Posed = [&](int i) { return T[bone_of_vertex[i]] * Eigen::Vector3d(t.mesh.V.row(i).transpose()); };
  // Scan vertices for the reverse matches, and the wrist plane rest positions.
  const Vertices& SV = scan_vertices;
  const int stride = o.reverse_samples > 0 ? std::max<int>(1, static_cast<int>(SV.rows()) / o.reverse_samples) : 0;
  std::vector<bool> in_subtree_vertex(nv);
  // Flexion axis of a bone as posed now: across its rest direction, in the palm's plane.
  auto HingeAxis = [&](int b) {
    const Eigen::Vector3d dir = (J0.row(kBones[b].to) - J0.row(kBones[b].from)).transpose();
    Eigen::Vector3d axis = dir.cross(Eigen::Vector3d::UnitZ());
    if (axis.norm() < 1e-9) axis = Eigen::Vector3d::UnitX();
    axis = T[b].A * axis.normalized();
    return Eigen::Vector3d(axis.normalized());
  };
  for (int sweep = 0; sweep < o.sweeps; ++sweep) {
    const double f = o.sweeps > 1 ? static_cast<double>(sweep) / (o.sweeps - 1) : 1.0;
    const double threshold = o.start_distance_mm * std::pow(o.end_distance_mm / o.start_distance_mm, f);
    last_sq = 0;
    last_inliers = last_total = 0;
    // Reverse matches for this sweep: (template vertex, scan point).
    std::vector<std::pair<int, int>> reverse;  // (vertex, scan vertex)
    if (stride > 0) {
      TriangleMesh current;
      current.V.resize(nv, 3);
      for (int i = 0; i < nv; ++i) current.V.row(i) = Posed(i).transpose();
      current.F = t.mesh.F;
      if (template_tree) {
        template_tree->Refit(current.V);
      } else {
        template_tree.emplace(current.V, current.F);
      }
      const TriangleTree& tq = *template_tree;
      const Vertices cn = VertexNormals(current);
      Eigen::Vector3d wrist = Eigen::Vector3d::Zero(), palm = Eigen::Vector3d::Zero();
      for (int v : t.joint_vertices[model::kWrist]) wrist += current.V.row(v).transpose();
      for (int v : t.joint_vertices[model::kPalmCentre]) palm += current.V.row(v).transpose();
      wrist /= std::max<size_t>(1, t.joint_vertices[model::kWrist].size());
      palm /= std::max<size_t>(1, t.joint_vertices[model::kPalmCentre].size());
      const Eigen::Vector3d axis = (palm - wrist).normalized();
      const int count = static_cast<int>(SV.rows()) / stride;
      std::vector<int> pulled(count, -1);
      template_hint.resize(count, -1);
      if (static_cast<int>(reverse_order.size()) != count) reverse_order = SpatialSampleOrder(SV, count, stride);
#pragma omp parallel for schedule(static)
      for (int kk = 0; kk < count; ++kk) {
        const int k = reverse_order[kk];
        const Eigen::Vector3d p = SV.row(k * stride).transpose();
        if ((p - wrist).dot(axis) < o.root_proximal_band_mm) continue;
        const double reach = std::min(threshold, o.max_reverse_distance_mm);
        const TriangleTree::Hit h = tq.Closest(p, template_hint[k], reach);
        if (h.face < 0) continue;
        template_hint[k] = h.face;
        if (h.distance > reach) continue;
        int corner;
        h.barycentric.maxCoeff(&corner);
        const int v = t.mesh.F(h.face, corner);
        if (wrist_cap[v] || cn.row(v).dot(scan_vertex_normals.row(k * stride)) < cos_max) continue;
        pulled[k] = v;
      }
      for (int k = 0; k < count; ++k)
        if (pulled[k] >= 0) reverse.emplace_back(pulled[k], k * stride);
    }
    for (int b = 0; b < kNumBones; ++b) {
      if (samples[b].size() < 10) continue;
      const std::vector<int>& S = samples[b];
      std::fill(in_subtree_vertex.begin(), in_subtree_vertex.end(), false);
      for (int i : S) in_subtree_vertex[i] = true;
      std::vector<std::pair<int, int>> rev;
      for (const auto& pr : reverse) {
        const int v = pr.first;
        const bool mine = b == 0 ? (o.root_whole_hand || bone_of_vertex[v] == 0)
                                 : std::find(subtree[b].begin(), subtree[b].end(), bone_of_vertex[v]) != subtree[b].end();
        if (mine) rev.push_back(pr);
      }
      const int n = static_cast<int>(S.size());
      const int nr = static_cast<int>(rev.size());
      for (int it = 0; it < o.iterations_per_bone; ++it) {
        Vertices X(n + nr, 3), C(n + nr, 3);
        Eigen::VectorXd w(n + nr);
#pragma omp parallel for
        for (int kk = 0; kk < n; ++kk) {
          const int k = query_order[b][kk];
          const int i = S[k];
          const Motion& Tb = T[bone_of_vertex[i]];
          const Eigen::Vector3d x = Posed(i);
          const TriangleTree::Hit h = scan->Closest(x, scan_hint[i], threshold);  // farther: no weight anyway
          X.row(k) = x.transpose();
          C.row(k) = h.point.transpose();
          w(k) = 0.0;
          if (h.face < 0) continue;
          scan_hint[i] = h.face;
          const Eigen::Vector3d nx = (Tb.A * Eigen::Vector3d(normals.row(i).transpose())).normalized();
          w(k) = h.distance < threshold && nx.dot(face_normals.row(h.face).transpose()) >= cos_max ? 1.0 : 0.0;
        }
        for (int k = 0; k < nr; ++k) {
          X.row(n + k) = Posed(rev[k].first).transpose();
          C.row(n + k) = SV.row(rev[k].second);
          w(n + k) = (X.row(n + k) - C.row(n + k)).norm() < std::min(threshold, o.max_reverse_distance_mm) ? 1.0 : 0.0;
        }
        const double inliers = w.head(n).sum();
        if (it == o.iterations_per_bone - 1) {
          last_inliers += static_cast<int>(inliers);
          last_total += n;
          for (int k = 0; k < n; ++k)
            if (w(k) > 0) last_sq += (X.row(k) - C.row(k)).squaredNorm();
        }
        if (inliers < 10) break;
        // The delta motion x -> sigma R (x - p) + p (root: sigma R x + tr) of this bone's subtree.
        Eigen::Matrix3d R;
        Eigen::Vector3d tr;
        double sigma = 1.0;
        Eigen::Matrix3d S = Eigen::Matrix3d::Identity();  // root only: scale along the hand's axes
        if (b == 0) {
          const Rigid3d d = FitRigid(X, C, w);
          R = d.rotation.toRotationMatrix();
          tr = d.translation;
          if (o.root_scale) {
            // Axis scales in the template's frame: x = R (S A0 v + t0) + tr with the current
            // root A0 = R0 S0; alternate the rigid part and the per-axis scales.
            const Eigen::Matrix3d R0 = T[0].A * root_axis_scale.cwiseInverse().asDiagonal();
            for (int round = 0; round < 3; ++round) {
              // Points in the root's own axes (rest orientation): y_k = R0^T (x_k - t0).
              Eigen::Vector3d num = Eigen::Vector3d::Zero(), den = Eigen::Vector3d::Zero();
              Eigen::Vector3d my = Eigen::Vector3d::Zero(), mz = Eigen::Vector3d::Zero();
              double ws = 0;
              auto palm_row = [&](int k) { return bone_of_vertex[k < n ? samples[b][k] : rev[k - n].first] == 0; };
              for (int k = 0; k < n + nr; ++k)
                if (w(k) > 0 && palm_row(k)) {
                  my += R0.transpose() * (X.row(k).transpose() - T[0].t);
                  mz += R0.transpose() * R.transpose() * (C.row(k).transpose() - tr);
                  ws += 1;
                }
              my /= ws;
              mz /= ws;
              for (int k = 0; k < n + nr; ++k)
                if (w(k) > 0 && palm_row(k)) {
                  const Eigen::Vector3d y = R0.transpose() * (X.row(k).transpose() - T[0].t) - my;
                  const Eigen::Vector3d z = R0.transpose() * R.transpose() * (C.row(k).transpose() - tr) - mz;
                  num += y.cwiseProduct(z);
                  den += y.cwiseProduct(y);
                }
              Eigen::Vector3d sc = num.cwiseQuotient(den.cwiseMax(1e-9));
              if (!o.root_length_scale) sc.y() = 0.5 * (sc.x() + sc.z());
              for (int a = 0; a < 3; ++a)
                sc(a) = std::clamp(root_axis_scale(a) * sc(a), 1.0 / o.max_bone_scale, o.max_bone_scale) /
                        root_axis_scale(a);
              // The scale about the root's centroid, in world axes.
              S = R0 * sc.asDiagonal() * R0.transpose();
              const Eigen::Vector3d centroid = T[0].t + R0 * my;
              Vertices XS(n + nr, 3);
              for (int k = 0; k < n + nr; ++k)
                XS.row(k) = (S * (X.row(k).transpose() - centroid) + centroid).transpose();
              const Rigid3d d2 = FitRigid(XS, C, w);
              R = d2.rotation.toRotationMatrix();
              tr = d2.translation + R * (centroid - S * centroid);
              if (round == 2) root_axis_scale = root_axis_scale.cwiseProduct(sc);
            }
          }
          // The delta is x -> R S x + tr: apply as A = R S, below.
          R = R * S;
        } else {
          // Rotation (and scale) about the pivot p: Kabsch on vectors from p.
          const int from = kBones[b].from;
          Eigen::Vector3d p0 = J0.row(from).transpose();
          if (b == 1 && t.thumb_cmc) p0 = *t.thumb_cmc;
          const Eigen::Vector3d p = T[kBones[b].parent_bone] * p0;
          Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
          double xx = 0;
          for (int k = 0; k < n + nr; ++k)
            if (w(k) > 0) {
              H += (X.row(k).transpose() - p) * (C.row(k).transpose() - p).transpose();
              xx += (X.row(k).transpose() - p).squaredNorm();
            }
          Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
          Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
          D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
          R = svd.matrixV() * D * svd.matrixU().transpose();
          if (o.hinge_interphalangeal && IsInterphalangeal(b)) {
            R = TwistAbout(R, HingeAxis(b));
            sigma = 1.0;
          } else if (!o.twist) {
            const int to = kBones[b].to;
            const Eigen::Vector3d axis = T[b].A * Eigen::Vector3d((J0.row(to) - J0.row(from)).transpose());
            if (axis.norm() > 1e-9) R = WithoutTwist(R, axis.normalized());
          }
          if (o.bone_scale && xx > 0 && !(o.hinge_interphalangeal && IsInterphalangeal(b))) {
            sigma = (svd.singularValues().asDiagonal() * D).trace() / xx;
            const double lo = 1.0 / o.max_bone_scale, hi = o.max_bone_scale;
            sigma = std::clamp(relative_scale[b] * sigma, lo, hi) / relative_scale[b];
            relative_scale[b] *= sigma;
          }
          tr = p - sigma * (R * p);
          if (o.joint_slack_mm > 0 && !o.bone_scale) {
            // Free rigid fit of the subtree, then its joint kept within the slack of p.
            Eigen::Vector3d cx = Eigen::Vector3d::Zero(), cc = Eigen::Vector3d::Zero();
            double ws = 0;
            for (int k = 0; k < n + nr; ++k)
              if (w(k) > 0) {
                cx += X.row(k).transpose();
                cc += C.row(k).transpose();
                ws += 1;
              }
            cx /= ws;
            cc /= ws;
            Eigen::Matrix3d Hc = Eigen::Matrix3d::Zero();
            for (int k = 0; k < n + nr; ++k)
              if (w(k) > 0) Hc += (X.row(k).transpose() - cx) * (C.row(k).transpose() - cc).transpose();
            Eigen::JacobiSVD<Eigen::Matrix3d> svdc(Hc, Eigen::ComputeFullU | Eigen::ComputeFullV);
            Eigen::Matrix3d Dc = Eigen::Matrix3d::Identity();
            Dc(2, 2) = (svdc.matrixV() * svdc.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
            R = svdc.matrixV() * Dc * svdc.matrixU().transpose();
            if (!o.twist) {
              const Eigen::Vector3d axis = T[b].A * Eigen::Vector3d((J0.row(kBones[b].to) - J0.row(from)).transpose());
              if (axis.norm() > 1e-9) R = WithoutTwist(R, axis.normalized());
            }
            if (o.hinge_interphalangeal && IsInterphalangeal(b)) R = TwistAbout(R, HingeAxis(b));
            tr = cc - R * cx;
            const Eigen::Vector3d q = T[b] * p0;  // the joint as this bone carries it
            const Eigen::Vector3d moved = R * q + tr;
            const Eigen::Vector3d off = moved - p;
            if (off.norm() > o.joint_slack_mm) tr += p + off.normalized() * o.joint_slack_mm - moved;
          }
        }
        // Applied to every bone of the subtree: x = s_c R_c v + t_c becomes
        // sigma R x + tr = (sigma s_c)(R R_c) v + sigma R t_c + tr.
        for (int c : subtree[b]) {
          T[c].A = sigma * R * T[c].A;
          T[c].t = sigma * (R * T[c].t) + tr;
        }
      }
      if (b == 0 && sweep == 0 && o.search_finger_postures) {
        const auto search_start = std::chrono::steady_clock::now();
        SearchFingerPostures({t, J0, normals, bone_of_vertex, samples, *scan, face_normals, scan_vertices, cos_max}, T);
        finger_search_seconds = SecondsSince(search_start);
      }
    }
  }

  ArticulatedPose pose;
  pose.root_axis_scale = root_axis_scale;
  pose.bone_transforms.resize(kNumBones);
  for (int b = 0; b < kNumBones; ++b) {
    pose.bone_transforms[b].linear() = T[b].A;
    pose.bone_transforms[b].translation() = T[b].t;
  }
  pose.V.resize(nv, 3);
  for (int i = 0; i < nv; ++i) {
    const Eigen::Vector3d v = t.mesh.V.row(i).transpose();
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(weights.W, i); it; ++it)
      x += it.value() * (T[it.col()] * v);
    pose.V.row(i) = x.transpose();
  }
  pose.fitness = last_total > 0 ? static_cast<double>(last_inliers) / last_total : 0.0;
  pose.inlier_rmse = last_inliers > 0 ? std::sqrt(last_sq / last_inliers) : 0.0;
  pose.finger_search_seconds = finger_search_seconds;
  pose.seconds = SecondsSince(start);
  return pose;
}

}  // namespace hs::reg
