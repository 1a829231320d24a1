#include "register/shape_prior.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <optional>

#include "core/error.h"
#include "core/timing.h"
#include "core/mesh_measures.h"
#include "core/transform.h"
#include "model/hand_topology.h"
#include "model/skeleton.h"
#include "register/nonrigid_icp.h"

namespace hs::reg {

using model::kBones;
using model::kNumBones;

namespace {

Vertices RestVertices(const ShapePrior& prior, const Eigen::VectorXd& b) {
  const Eigen::VectorXd x = prior.mean + prior.components * b;
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(x.data(), prior.NumVertices(), 3);
}

Vertices FaceNormalsOf(const Vertices& V, const Faces& F) {
  Vertices N(F.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const Eigen::Vector3d n = (b - a).cross(c - a);
    N.row(f) = n.norm() > 0 ? Eigen::RowVector3d(n.normalized().transpose()) : Eigen::RowVector3d::Zero();
  }
  return N;
}

// A data term: a combination of template vertices (one for a template -> scan match, a
// face's corners for a scan -> template match) that should lie on `target`.
struct Match {
  std::array<int, 3> vertex{-1, -1, -1};
  Eigen::Vector3d weight = Eigen::Vector3d::Zero();
  Eigen::Vector3d target;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // the scan's unit normal at the target
};

// What the matching keeps from one iteration to the next: the posed template's tree
// (refitted, not rebuilt) and, per sample, the face of its last closest point (the next
// search's hint). Reset when the scan changes (bridges cut: other faces, other samples).
struct MatchState {
  std::optional<TriangleTree> template_tree;
  std::vector<int> scan_hint, template_hint;
  std::vector<int> forward_order, reverse_order;  // the samples in SpatialOrder (triangle_tree.h)
  void Reset() {
    scan_hint.clear();
    template_hint.clear();
    reverse_order.clear();
  }
};

// A hand's frame from its key vertex sets: the wrist ring's centroid, the axis to the palm
// centre and the breadth direction (little -> index MCP) perpendicular to it.
struct HandAxes {
  Eigen::Vector3d wrist, axis, across;
};
HandAxes HandAxesOf(const model::HandTemplate& t, const Vertices& V) {
  const auto centroid = [&](int joint) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int v : t.joint_vertices[joint]) c += V.row(v).transpose();
    return Eigen::Vector3d(c / std::max<size_t>(1, t.joint_vertices[joint].size()));
  };
  HandAxes h;
  h.wrist = centroid(model::kWrist);
  h.axis = (centroid(model::kPalmCentre) - h.wrist).normalized();
  const Eigen::Vector3d radial = centroid(model::kIndexMcp) - centroid(model::kLittleMcp);
  h.across = (radial - radial.dot(h.axis) * h.axis).normalized();
  return h;
}

// Matches of the posed hand V (hand frame) with the scan.
std::vector<Match> FindMatches(const model::HandTemplate& t, const Vertices& V, const TriangleTree& scan_query,
                               const Vertices& scan_face_normals, const TriangleMesh& scan,
                               const Vertices& scan_vertex_normals, const BoundaryTest& boundary,
                               const std::vector<bool>& wrist_cap, double max_distance_mm,
                               const ShapePriorOptions& o, MatchState& state) {
  const int nv = static_cast<int>(V.rows());
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);
  TriangleMesh current;
  current.V = V;
  current.F = t.mesh.F;
  const Vertices normals = VertexNormals(current);
  const int nf = (nv + o.vertex_stride - 1) / o.vertex_stride;
  std::vector<Match> forward(nf);
  std::vector<char> ok(nf, 0);
  state.scan_hint.resize(nf, -1);
  if (static_cast<int>(state.forward_order.size()) != nf) state.forward_order = SpatialSampleOrder(t.mesh.V, nf, o.vertex_stride);
#pragma omp parallel for schedule(static)
  for (int kk = 0; kk < nf; ++kk) {
    const int k = state.forward_order[kk];
    const int i = k * o.vertex_stride;
    if (wrist_cap[i] || t.mesh.V(i, 1) < o.proximal_band_mm) continue;
    const TriangleTree::Hit h = scan_query.Closest(V.row(i).transpose(), state.scan_hint[k], max_distance_mm);
    if (h.face < 0) continue;
    state.scan_hint[k] = h.face;
    if (h.distance > max_distance_mm) continue;
    if (normals.row(i).dot(scan_face_normals.row(h.face)) < cos_max) continue;
    if (boundary.OnBoundary(h.face, h.barycentric)) continue;
    forward[k].vertex = {i, i, i};
    forward[k].weight = Eigen::Vector3d(1, 0, 0);
    forward[k].target = h.point;
    forward[k].normal = scan_face_normals.row(h.face).transpose();
    ok[k] = 1;
  }
  std::vector<Match> matches;
  for (int k = 0; k < nf; ++k)
    if (ok[k]) matches.push_back(forward[k]);
  if (o.reverse_samples <= 0) return matches;

  // Scan -> template: scan vertices distal of the current wrist plane.
  const HandAxes hand = HandAxesOf(t, V);
  const Eigen::Vector3d &wrist = hand.wrist, &axis = hand.axis;
  if (state.template_tree) {
    state.template_tree->Refit(V);
  } else {
    state.template_tree.emplace(V, t.mesh.F);
  }
  const TriangleTree& template_query = *state.template_tree;
  const Vertices template_face_normals = FaceNormalsOf(V, t.mesh.F);
  const int ns = scan.NumVertices();
  const int stride = std::max(1, ns / o.reverse_samples);
  const int nr = (ns + stride - 1) / stride;
  std::vector<Match> reverse(nr);
  ok.assign(nr, 0);
  state.template_hint.resize(nr, -1);
  if (static_cast<int>(state.reverse_order.size()) != nr) state.reverse_order = SpatialSampleOrder(scan.V, nr, stride);
#pragma omp parallel for schedule(static)
  for (int kk = 0; kk < nr; ++kk) {
    const int k = state.reverse_order[kk];
    const int s = k * stride;
    const Eigen::Vector3d p = scan.V.row(s).transpose();
    if ((p - wrist).dot(axis) < o.proximal_band_mm) continue;
    const double reach = std::min(max_distance_mm, o.max_reverse_distance_mm);
    const TriangleTree::Hit h = template_query.Closest(p, state.template_hint[k], reach);
    if (h.face < 0) continue;
    state.template_hint[k] = h.face;
    if (h.distance > reach) continue;
    if (scan_vertex_normals.row(s).dot(template_face_normals.row(h.face)) < cos_max) continue;
    bool on_cap = false;
    for (int c = 0; c < 3; ++c) on_cap = on_cap || wrist_cap[t.mesh.F(h.face, c)];
    if (on_cap) continue;
    for (int c = 0; c < 3; ++c) reverse[k].vertex[c] = t.mesh.F(h.face, c);
    reverse[k].weight = h.barycentric;
    reverse[k].target = p;
    reverse[k].normal = scan_vertex_normals.row(s).transpose().normalized();
    ok[k] = 1;
  }
  for (int k = 0; k < nr; ++k)
    if (ok[k]) matches.push_back(reverse[k]);
  return matches;
}

// The wrist ring's place along the hand axis: axis . (mean of the ring's posed vertices)
// should be `target`, within sd_mm (forearm_knee.h).
struct WristAnchor {
  const std::vector<int>* ring = nullptr;  // null: no anchor
  Eigen::Vector3d axis = Eigen::Vector3d::UnitY();
  double target = 0, sd_mm = 1;
};

// The anchor for the posed hand V (hand frame): the scan's forearm knee along the hand's
// current axis, the wrist ring distal of it by the offset for its forearm's breadth. No
// anchor when the scan shows too little forearm or the wrist is turned too far.
// The knee options with the template's straight wrist as neutral: its forearm is the rest
// frame's +y, its palm axis not quite.
ForearmKneeOptions KneeOptionsFor(const model::HandTemplate& t, const ForearmKneeOptions& options) {
  const HandAxes rest = HandAxesOf(t, t.mesh.V);
  ForearmKneeOptions ko = options;
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY();
  ko.neutral_deviation_deg = std::atan2(y.dot(rest.across), y.dot(rest.axis)) * 180 / M_PI;
  ko.neutral_flexion_deg = std::atan2(y.dot(rest.axis.cross(rest.across)), y.dot(rest.axis)) * 180 / M_PI;
  return ko;
}

// ko: KneeOptionsFor(t, ...).
WristAnchor WristAnchorOf(const model::HandTemplate& t, const Vertices& V, const Vertices& scan, const Vertices& scan_normals,
                          const ShapePriorOptions& o, const ForearmKneeOptions& ko, std::optional<ForearmKnee>* knee) {
  const HandAxes h = HandAxesOf(t, V);
  *knee = FindForearmKnee(scan, scan_normals, h.wrist, h.axis, h.across, ko);
  WristAnchor anchor;
  if (!*knee) return anchor;
  anchor.ring = &t.joint_vertices[model::kWrist];
  anchor.axis = (*knee)->axis;
  anchor.target = anchor.axis.dot(h.wrist) + (*knee)->position + o.wrist_knee_offset_mm +
                  o.wrist_knee_offset_per_mm * ((*knee)->reference_breadth - 50.0);
  anchor.sd_mm = o.wrist_anchor_sd_mm;
  return anchor;
}

// Per vertex, the skinned map x = M v + c of the bone transforms.
struct SkinnedMaps {
  std::vector<Eigen::Matrix3d> M;
  std::vector<Eigen::Vector3d> c;
};

SkinnedMaps Skin(const model::SkinningWeights& w, const std::vector<Eigen::Affine3d>& T) {
  const int nv = w.NumVertices();
  SkinnedMaps s;
  s.M.assign(nv, Eigen::Matrix3d::Zero());
  s.c.assign(nv, Eigen::Vector3d::Zero());
  for (int i = 0; i < nv; ++i)
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(w.W, i); it; ++it) {
      s.M[i] += it.value() * T[it.col()].linear();
      s.c[i] += it.value() * T[it.col()].translation();
    }
  return s;
}

// The shape step: coefficients b and a translation t minimising the matches' squared
// misfit / noise^2 plus sum (b_k / sd_k)^2 (plus the wrist anchor's), with the bone
// transforms fixed.
Eigen::VectorXd SolveShape(const ShapePrior& prior, const SkinnedMaps& skin, const std::vector<Match>& matches,
                           double noise_mm, double tangential_weight, const WristAnchor& anchor,
                           Eigen::Vector3d* translation) {
  const int K = prior.NumComponents();
  const int n = K + 3;
  const int nm = static_cast<int>(matches.size());
  // All matches' Jacobians (transposed: 3 columns per match, contiguous) and residuals,
  // then one blocked rank update A = J^T J (a 3-column update per match spends its time in
  // tiny blocks).
  Eigen::MatrixXd Jt(n, 3 * nm);
  Eigen::VectorXd y(3 * nm);
#pragma omp parallel for schedule(static)
  for (int k = 0; k < nm; ++k) {
    const Match& m = matches[k];
    auto Jk = Jt.middleCols(3 * k, 3);
    Jk.setZero();
    Eigen::Vector3d r = m.target;
    for (int c = 0; c < 3; ++c) {
      const double w = m.weight(c);
      if (w == 0) continue;
      const int v = m.vertex[c];
      Jk.topRows(K).noalias() += w * prior.components.middleRows(3 * v, 3).transpose() * skin.M[v].transpose();
      r -= w * (skin.M[v] * prior.mean.segment<3>(3 * v) + skin.c[v]);
    }
    Jk.bottomRows(3).setIdentity();
    if (tangential_weight < 1) {
      // The misfit's metric n n^T + w (I - n n^T): its square root scales the three rows.
      const double s = std::sqrt(tangential_weight);
      const Eigen::Matrix3d root = s * Eigen::Matrix3d::Identity() + (1 - s) * m.normal * m.normal.transpose();
      Jk = Jk * root;
      r = root * r;
    }
    y.segment<3>(3 * k) = r;
  }
  const double inv_noise2 = 1.0 / (noise_mm * noise_mm);
  // Eigen's rank update runs on one thread: the matches are cut into a fixed number of
  // chunks (so the sums do not depend on the thread count), each chunk's update runs on
  // its own, and the chunks are added in order.
  constexpr int kChunks = 8;
  std::array<Eigen::MatrixXd, kChunks> chunk_A;
  std::array<Eigen::VectorXd, kChunks> chunk_rhs;
#pragma omp parallel for schedule(dynamic, 1)
  for (int c = 0; c < kChunks; ++c) {
    const int begin = static_cast<int>(static_cast<long>(nm) * c / kChunks);
    const int end = static_cast<int>(static_cast<long>(nm) * (c + 1) / kChunks);
    chunk_A[c] = Eigen::MatrixXd::Zero(n, n);
    const auto J = Jt.middleCols(3 * begin, 3 * (end - begin));
    chunk_A[c].selfadjointView<Eigen::Lower>().rankUpdate(J);  // lower triangle: LDLT reads only it
    chunk_rhs[c] = J * y.segment(3 * begin, 3 * (end - begin));
  }
  Eigen::MatrixXd A = chunk_A[0];
  Eigen::VectorXd rhs = chunk_rhs[0];
  for (int c = 1; c < kChunks; ++c) {
    A += chunk_A[c];
    rhs += chunk_rhs[c];
  }
  A *= inv_noise2;
  rhs *= inv_noise2;
  for (int k = 0; k < K; ++k) A(k, k) += 1.0 / (prior.sd(k) * prior.sd(k));
  if (anchor.ring && !anchor.ring->empty()) {
    Eigen::VectorXd j = Eigen::VectorXd::Zero(n);
    double r = anchor.target;
    const double share = 1.0 / anchor.ring->size();
    for (int v : *anchor.ring) {
      const Eigen::RowVector3d a = share * anchor.axis.transpose() * skin.M[v];
      j.head(K).noalias() += (a * prior.components.middleRows(3 * v, 3)).transpose();
      r -= a * prior.mean.segment<3>(3 * v) + share * anchor.axis.dot(skin.c[v]);
    }
    j.tail(3) = anchor.axis;
    const double w = 1.0 / (anchor.sd_mm * anchor.sd_mm);
    A.selfadjointView<Eigen::Lower>().rankUpdate(j, w);
    rhs.noalias() += w * r * j;
  }
  A.diagonal().tail(3).array() += 1e-9;
  const Eigen::VectorXd x = A.ldlt().solve(rhs);
  *translation = x.tail(3);
  return x.head(K);
}

// Bone transforms moved onto new rest joints: every bone keeps its rotation and is
// re-attached at its pivot where its parent carries that pivot (forward kinematics).
std::vector<Eigen::Affine3d> Repivot(const std::vector<Eigen::Affine3d>& T, const model::HandTemplate& rest) {
  const model::KeyPoints J = model::EstimateKeyPoints(rest, rest.mesh.V);
  std::vector<Eigen::Affine3d> out = T;
  for (int b = 1; b < kNumBones; ++b) {
    Eigen::Vector3d p = J.row(kBones[b].from).transpose();
    if (b == 1 && rest.thumb_cmc) p = *rest.thumb_cmc;
    out[b].translation() = out[kBones[b].parent_bone] * p - out[b].linear() * p;
  }
  return out;
}

// Scan faces with a vertex on tissue bridging two neighbouring digits of the posed hand V.
std::vector<bool> BridgeFaces(const model::HandTemplate& t, const Vertices& V, const TriangleMesh& scan,
                              const ShapePriorOptions& o) {
  TriangleMesh hand;
  hand.V = V;
  hand.F = t.mesh.F;
  const TriangleTree hand_query(hand);
  std::array<std::unique_ptr<TriangleTree>, model::kNumDigits> digit;
  for (int d = 1; d < model::kNumDigits; ++d) {  // fingers only: the thumb is never bridged
    std::vector<int> faces;
    for (int f = 0; f < hand.NumFaces(); ++f) {
      bool all = true;
      for (int k = 0; k < 3; ++k) all = all && t.mesh.labels[hand.F(f, k)] > 0 && (t.mesh.labels[hand.F(f, k)] - 1) / 3 == d;
      if (all) faces.push_back(f);
    }
    TriangleMesh m;
    m.V = V;
    m.F.resize(static_cast<int>(faces.size()), 3);
    for (size_t k = 0; k < faces.size(); ++k) m.F.row(static_cast<int>(k)) = hand.F.row(faces[k]);
    if (!faces.empty()) digit[d] = std::make_unique<TriangleTree>(m);
  }
  const int ns = scan.NumVertices();
  std::vector<char> bridge(ns, 0);
#pragma omp parallel for schedule(static)
  for (int s = 0; s < ns; ++s) {
    const Eigen::Vector3d p = scan.V.row(s).transpose();
    if (p.y() < 0 || hand_query.Within(p, o.bridge_unexplained_mm)) continue;
    for (int d = 1; d + 1 < model::kNumDigits; ++d)
      if (digit[d] && digit[d + 1] && digit[d]->Within(p, o.bridge_mm) && digit[d + 1]->Within(p, o.bridge_mm))
        bridge[s] = 1;
  }
  std::vector<bool> faces(scan.NumFaces(), false);
  for (int f = 0; f < scan.NumFaces(); ++f)
    faces[f] = bridge[scan.F(f, 0)] || bridge[scan.F(f, 1)] || bridge[scan.F(f, 2)];
  return faces;
}

// The mesh without the marked faces and without the vertices no face uses any more.
TriangleMesh WithoutFaces(const TriangleMesh& m, const std::vector<bool>& remove) {
  std::vector<int> remap(m.NumVertices(), -1);
  int nv = 0, nf = 0;
  for (int f = 0; f < m.NumFaces(); ++f)
    if (!remove[f]) {
      ++nf;
      for (int k = 0; k < 3; ++k)
        if (remap[m.F(f, k)] < 0) remap[m.F(f, k)] = nv++;
    }
  TriangleMesh out;
  out.V.resize(nv, 3);
  for (int i = 0; i < m.NumVertices(); ++i)
    if (remap[i] >= 0) out.V.row(remap[i]) = m.V.row(i);
  out.F.resize(nf, 3);
  for (int f = 0, r = 0; f < m.NumFaces(); ++f)
    if (!remove[f]) {
      for (int k = 0; k < 3; ++k) out.F(r, k) = remap[m.F(f, k)];
      ++r;
    }
  return out;
}

}  // namespace

ShapePrior ShapePriorFromModel(const model::ShapeModel& model, const model::HandTemplate& t, int max_components) {
  if (!model.sub.IsLinear())
    throw InputError(Concat("shape prior: the model's method is ", model::SsmMethodName(model.method()),
                            "; the registration prior needs a linear one (pca or ica)"));
  const int nv = t.mesh.NumVertices();
  if (model.NumVertices() != nv)
    throw InputError(Concat("shape prior: the model has ", model.NumVertices(), " vertices, the template ", nv,
                            ": built on another template"));
  if (model.NumComponents() < 1) throw InputError("shape prior: the model has no components");
  HS_CHECK(max_components >= 0, "max_components ", max_components);
  const int K = max_components > 0 ? std::min(max_components, model.NumComponents()) : model.NumComponents();
  const Eigen::MatrixXd C = model.Components().leftCols(K);
  const Vertices mean = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(
      model.mean.data(), nv, 3);
  // The model's frame onto the template's hand frame.
  const Rigid3d hand_from_model = FitRigid(mean, t.mesh.V);
  const Eigen::Matrix3d R = hand_from_model.rotation.toRotationMatrix();
  ShapePrior p;
  p.mean.resize(3 * nv);
  p.components.resize(3 * nv, K);
  const Vertices moved = Transform(hand_from_model, mean);
  for (int i = 0; i < nv; ++i) {
    p.mean.segment<3>(3 * i) = moved.row(i).transpose();
    p.components.middleRows(3 * i, 3) = R * C.middleRows(3 * i, 3);
  }
  p.sd = model.variances().head(K).cwiseMax(1e-12).cwiseSqrt();
  return p;
}

ShapePriorOptions::ShapePriorOptions() {
  first_pose.bone_scale = false;
  first_pose.root_scale = false;
  first_pose.joint_slack_mm = 3.0;
  first_pose.hinge_interphalangeal = true;
  repose = first_pose;
  repose.search_finger_postures = false;  // it starts from the fitted pose
  repose.sweeps = 3;
  repose.start_distance_mm = 8.0;
  repose.end_distance_mm = 4.0;
}

void ShapePriorOptions::Check() const {
  HS_CHECK(rounds >= 0 && shape_iterations >= 1, "rounds ", rounds, " shape_iterations ", shape_iterations);
  HS_CHECK(shape_tolerance_mm >= 0 && anderson_depth >= 0, "shape_tolerance_mm ", shape_tolerance_mm,
           " anderson_depth ", anderson_depth);
  HS_CHECK(noise_mm > 0 && max_distance_mm > 0, "noise_mm ", noise_mm, " max_distance_mm ", max_distance_mm);
  HS_CHECK(tangential_weight > 0 && tangential_weight <= 1, "tangential_weight ", tangential_weight);
  HS_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180, "max_normal_angle_deg ", max_normal_angle_deg);
  HS_CHECK(bridge_unexplained_mm > 0 && bridge_mm > 0, "bridge distances ", bridge_unexplained_mm, " ", bridge_mm);
  HS_CHECK(bridge_round >= 0, "bridge_round ", bridge_round);
  HS_CHECK(vertex_stride >= 1 && reverse_samples >= 0, "vertex_stride ", vertex_stride, " reverse_samples ",
           reverse_samples);
  HS_CHECK(wrist_anchor_sd_mm >= 0 && std::isfinite(wrist_knee_offset_mm) && std::isfinite(wrist_knee_offset_per_mm),
           "wrist_anchor_sd_mm ", wrist_anchor_sd_mm, " wrist_knee_offset_mm ", wrist_knee_offset_mm,
           " wrist_knee_offset_per_mm ", wrist_knee_offset_per_mm);
  if (wrist_anchor_sd_mm > 0) forearm_knee.Check();
  first_pose.Check();
  repose.Check();
}

nlohmann::json ShapePriorFit::ToJson() const {
  return {{"num_components", coefficients.size()},
          {"coefficients", std::vector<double>(coefficients.data(), coefficients.data() + coefficients.size())},
          {"pose", pose.ToJson()},
          {"bridge_faces_cut", bridge_faces},
          {"forearm_knee", forearm_knee ? nlohmann::json{{"position_mm", forearm_knee->position},
                                                         {"forearm_breadth_mm", forearm_knee->reference_breadth},
                                                         {"forearm_length_mm", forearm_knee->forearm_length},
                                                         {"wrist_deviation_deg", forearm_knee->deviation_deg},
                                                         {"wrist_flexion_deg", forearm_knee->flexion_deg}}
                                        : nlohmann::json(nullptr)},
          {"shape_iterations", step_moves_mm.size()},
          {"first_pose_seconds", first_pose_seconds},
          {"finger_search_seconds", finger_search_seconds},
          {"match_seconds", match_seconds},
          {"solve_seconds", solve_seconds},
          {"repose_seconds", repose_seconds},
          {"seconds", seconds}};
}

model::HandTemplate WithRestShape(const model::HandTemplate& t, const Vertices& rest) {
  HS_CHECK(rest.rows() == t.mesh.NumVertices(), "rest shape rows ", rest.rows());
  model::HandTemplate out = t;
  out.mesh.V = rest;
  if (t.mesh.HasNormals()) out.mesh.normals = VertexNormals(out.mesh);
  if (t.thumb_cmc) {
    // The pivot moves with the 100 template vertices nearest to it.
    const int nv = t.mesh.NumVertices();
    std::vector<std::pair<double, int>> d(nv);
    for (int i = 0; i < nv; ++i) d[i] = {(t.mesh.V.row(i).transpose() - *t.thumb_cmc).squaredNorm(), i};
    const int k = std::min(100, nv);
    std::partial_sort(d.begin(), d.begin() + k, d.end());
    Eigen::Vector3d shift = Eigen::Vector3d::Zero();
    for (int j = 0; j < k; ++j) shift += (rest.row(d[j].second) - t.mesh.V.row(d[j].second)).transpose();
    out.thumb_cmc = *t.thumb_cmc + shift / k;
  }
  return out;
}

ShapePriorFit FitShapePrior(const model::HandTemplate& t, const model::SkinningWeights& weights,
                            const ShapePrior& prior, const TriangleTree& scan_query, const Vertices& scan_face_normals,
                            const TriangleMesh& scan, const Vertices& scan_vertex_normals,
                            const std::vector<bool>& wrist_cap, const ShapePriorOptions& o) {
  o.Check();
  const auto start = std::chrono::steady_clock::now();
  const int nv = t.mesh.NumVertices();
  if (prior.NumVertices() != nv)
    throw InputError(Concat("shape prior has ", prior.NumVertices(), " vertices, the template ", nv));
  // The scan as the rounds see it; replaced when bridges are cut out.
  struct ScanView {
    const TriangleMesh* mesh;
    const TriangleTree* query;
    const Vertices* face_normals;
    const Vertices* vertex_normals;
  };
  ScanView view{&scan, &scan_query, &scan_face_normals, &scan_vertex_normals};
  std::unique_ptr<TriangleTree> cut_query;
  MatchState match_state;
  Vertices cut_face_normals, cut_vertex_normals;
  ShapePriorFit fit;
  fit.scan = scan;
  auto boundary = std::make_unique<BoundaryTest>(scan);

  fit.coefficients = Eigen::VectorXd::Zero(prior.NumComponents());
  if (o.initial_coefficients.size() > 0) {
    HS_CHECK(o.initial_coefficients.size() == prior.NumComponents(), "initial coefficients ",
             o.initial_coefficients.size());
    fit.coefficients = o.initial_coefficients;
  }
  fit.rest = RestVertices(prior, fit.coefficients);
  WristAnchor anchor;  // each round's (none before the first)
  const ForearmKneeOptions knee_options = KneeOptionsFor(t, o.forearm_knee);
  // One shape step: coefficients and a translation for the bone transforms T (updated),
  // fit.rest and the posed vertices.
  // Returns the posed vertices' mean displacement (mm), -1 when too few matches.
  auto ShapeStep = [&](std::vector<Eigen::Affine3d>& T, Vertices& posed) {
    const std::vector<Match> matches = FindMatches(t, posed, *view.query, *view.face_normals, *view.mesh,
                                                   *view.vertex_normals, *boundary, wrist_cap, o.max_distance_mm, o,
                                                   match_state);
    if (matches.size() < 100) return -1.0;
    const SkinnedMaps skin = Skin(weights, T);
    Eigen::Vector3d shift;
    fit.coefficients = SolveShape(prior, skin, matches, o.noise_mm, o.tangential_weight, anchor, &shift);
    for (Eigen::Affine3d& Tb : T) Tb.pretranslate(shift);
    fit.rest = RestVertices(prior, fit.coefficients);
    double moved = 0;
    for (int i = 0; i < nv; ++i) {
      const Eigen::RowVector3d x = (skin.M[i] * fit.rest.row(i).transpose() + skin.c[i] + shift).transpose();
      moved += (x - posed.row(i)).norm();
      posed.row(i) = x;
    }
    return moved / nv;
  };
  // The shape steps of one round with Anderson acceleration: the state x = (b, tau), the
  // coefficients and a translation of the round's bone transforms T; one match-and-solve
  // is the fixed-point map G(x). Closest-point matches hardly constrain sliding along the
  // near-cylindrical digits, so plain iteration creeps there by a few hundredths of a mm
  // per step; the accelerated step extrapolates from the last anderson_depth residuals
  // G(x) - x (reset when the residual grows).
  auto AcceleratedShapeSteps = [&](std::vector<Eigen::Affine3d>& T, Vertices& posed) {
    const int K = prior.NumComponents();
    const SkinnedMaps skin = Skin(weights, T);
    auto PosedOf = [&](const Eigen::VectorXd& x) {
      const Vertices r = RestVertices(prior, x.head(K));
      const Eigen::Vector3d tau = x.tail<3>();
      Vertices P(nv, 3);
      for (int i = 0; i < nv; ++i) P.row(i) = (skin.M[i] * r.row(i).transpose() + skin.c[i] + tau).transpose();
      return P;
    };
    Eigen::VectorXd x(K + 3);
    x << fit.coefficients, Eigen::Vector3d::Zero();
    std::vector<Eigen::VectorXd> xs, gs;  // history: states and their images
    Eigen::VectorXd last_f;
    SkinnedMaps moved_skin = skin;
    for (int it = 0; it < o.shape_iterations; ++it) {
      auto t0 = std::chrono::steady_clock::now();
      const std::vector<Match> matches = FindMatches(t, posed, *view.query, *view.face_normals, *view.mesh,
                                                     *view.vertex_normals, *boundary, wrist_cap, o.max_distance_mm, o,
                                                     match_state);
      fit.match_seconds += SecondsSince(t0);
      if (matches.size() < 100) break;
      t0 = std::chrono::steady_clock::now();
      const Eigen::Vector3d tau = x.tail<3>();
      for (int i = 0; i < nv; ++i) moved_skin.c[i] = skin.c[i] + tau;
      Eigen::Vector3d shift;
      Eigen::VectorXd g(K + 3);
      g.head(K) = SolveShape(prior, moved_skin, matches, o.noise_mm, o.tangential_weight, anchor, &shift);
      g.tail<3>() = tau + shift;
      const Eigen::VectorXd f = g - x;
      const Vertices posed_g = PosedOf(g);
      fit.solve_seconds += SecondsSince(t0);
      const double moved = (posed_g - posed).rowwise().norm().mean();
      fit.step_moves_mm.push_back(moved);
      if (last_f.size() > 0 && f.norm() > last_f.norm()) {
        xs.clear();
        gs.clear();
      }
      xs.push_back(x);
      gs.push_back(g);
      last_f = f;
      if (static_cast<int>(xs.size()) > o.anderson_depth + 1) {
        xs.erase(xs.begin());
        gs.erase(gs.begin());
      }
      Eigen::VectorXd next = g;
      const int m = static_cast<int>(xs.size()) - 1;
      if (m > 0 && moved >= o.shape_tolerance_mm) {
        Eigen::MatrixXd dF(K + 3, m), dG(K + 3, m);
        for (int j = 0; j < m; ++j) {
          dF.col(j) = (gs[j + 1] - xs[j + 1]) - (gs[j] - xs[j]);
          dG.col(j) = gs[j + 1] - gs[j];
        }
        Eigen::MatrixXd A = dF.transpose() * dF;
        A.diagonal().array() += 1e-10 * std::max(1.0, A.diagonal().maxCoeff());
        const Eigen::VectorXd gamma = A.ldlt().solve(dF.transpose() * f);
        next = g - dG * gamma;
      }
      x = next;
      posed = next.isApprox(g) ? posed_g : PosedOf(x);
      if (moved < o.shape_tolerance_mm) break;
    }
    fit.coefficients = x.head(K);
    fit.rest = RestVertices(prior, fit.coefficients);
    for (Eigen::Affine3d& Tb : T) Tb.pretranslate(Eigen::Vector3d(x.tail<3>()));
  };
  model::HandTemplate rest = WithRestShape(t, fit.rest);
  fit.pose = FitArticulatedPose(rest, weights, scan_query, scan_face_normals, scan.V, scan_vertex_normals, wrist_cap,
                                o.first_pose);
  fit.first_pose_seconds = fit.pose.seconds;
  fit.finger_search_seconds = fit.pose.finger_search_seconds;
  for (int round = 0; round < o.rounds; ++round) {
    if (round == o.bridge_round && o.remove_bridges) {
      const std::vector<bool> cut = BridgeFaces(t, fit.pose.V, scan, o);
      fit.bridge_faces = static_cast<int>(std::count(cut.begin(), cut.end(), true));
      if (fit.bridge_faces > 0) {
        fit.scan = WithoutFaces(scan, cut);
        cut_query = std::make_unique<TriangleTree>(fit.scan);
        cut_face_normals = FaceNormalsOf(fit.scan.V, fit.scan.F);
        cut_vertex_normals = VertexNormals(fit.scan);
        boundary = std::make_unique<BoundaryTest>(fit.scan);
        view = {&fit.scan, cut_query.get(), &cut_face_normals, &cut_vertex_normals};
        match_state.Reset();
      }
    }
    std::vector<Eigen::Affine3d> T = fit.pose.bone_transforms;
    Vertices posed = fit.pose.V;
    if (o.wrist_anchor_sd_mm > 0)
      anchor = WristAnchorOf(t, posed, view.mesh->V, *view.vertex_normals, o, knee_options, &fit.forearm_knee);
    if (o.anderson_depth > 0) {
      AcceleratedShapeSteps(T, posed);
    } else {
      for (int it = 0; it < o.shape_iterations; ++it) {
        const double moved = ShapeStep(T, posed);
        if (moved < 0) break;
        fit.step_moves_mm.push_back(moved);
        if (moved < o.shape_tolerance_mm) break;
      }
    }
    rest = WithRestShape(t, fit.rest);
    const std::vector<Eigen::Affine3d> start_pose = Repivot(T, rest);
    const auto repose_start = std::chrono::steady_clock::now();
    fit.pose = FitArticulatedPose(rest, weights, *view.query, *view.face_normals, view.mesh->V, *view.vertex_normals,
                                  wrist_cap, o.repose, &start_pose);
    fit.repose_seconds += SecondsSince(repose_start);
  }
  fit.seconds = SecondsSince(start);
  return fit;
}

}  // namespace hs::reg
