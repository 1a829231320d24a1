// Stage-by-stage figures (disabled, slow: run with --gtest_also_run_disabled_tests; SEED=n,
// WIDE=1, NOPOSE=1 pick the subject and the path). Checks that every stage improves on the last.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/bbw.h"
#include "register/forearm_knee.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "tests/register/shape_prior_fixture.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

// RINGS=1: the template with the paper's ring-centroid joints (before the centres of rotation).
const model::HandTemplate& DevTemplate() {
  if (!std::getenv("RINGS")) return sim::testing::SharedTemplate();
  static const model::HandTemplate t = [] {
    sim::TemplateOptions o;
    o.joint_landmark_radii = 0;
    return sim::BuildTemplate(o);
  }();
  return t;
}

// SEEDS="11,12,13,14" (the default): the subjects of the per-seed dev tests.
std::vector<int> EnvSeeds() {
  const std::string list = std::getenv("SEEDS") ? std::getenv("SEEDS") : "11,12,13,14";
  std::vector<int> seeds;
  for (size_t pos = 0; pos < list.size();) {
    const size_t end = std::min(list.find(',', pos), list.size());
    seeds.push_back(std::atoi(list.substr(pos, end - pos).c_str()));
    pos = end + 1;
  }
  return seeds;
}

// The simulator's true rigid motion of every template bone, standard -> posed
// posture, in the hand frame: each bone follows the simulator segment it lies on.
std::vector<Eigen::Affine3d> TrueBoneMotions(const sim::Subject& s) {
  const sim::HandBody posed(s.shape, s.posture), standard(s.shape, sim::HandPosture{});
  const auto segment_of = [](int part) {
    if (part == model::kPalm) return int(sim::kSegPalm);
    if (part <= model::kThumbDistal) return sim::kSegThumbMetacarpal + (part - model::kThumbMetacarpal);
    return sim::FingerSegment(1 + (part - model::kIndexProximal) / 3, (part - model::kIndexProximal) % 3);
  };
  std::vector<Eigen::Affine3d> T(model::kNumBones);
  for (int b = 0; b < model::kNumBones; ++b) {
    const int seg = segment_of(model::kBones[b].part);
    const sim::SegmentFrame& a = standard.segment(seg);
    const sim::SegmentFrame& c = posed.segment(seg);
    const Eigen::Matrix3d R = c.axes * a.axes.transpose();
    T[b].linear() = R;
    T[b].translation() = c.origin - R * a.origin;
  }
  return T;
}

TEST(RegistrationDev, DISABLED_Stages) {
  const auto& t = DevTemplate();
  static const model::SkinningWeights w = model::ComputeSkinningWeights(t);
  sim::SubjectOptions so;
  so.preset = std::getenv("WIDE") ? sim::PosturePreset::kWide : sim::PosturePreset::kStandard;
  // STUB=<mm>: the scan's forearm stub (the simulator draws 15 to 60 mm).
  if (std::getenv("STUB")) so.artefacts.forearm_min = so.artefacts.forearm_max = std::atof(std::getenv("STUB"));
  const int seed = std::getenv("SEED") ? std::atoi(std::getenv("SEED")) : 12;
  const sim::Subject s = sim::SubjectGenerator(t, so).Generate(seed, 0);
  RegistrationOptions o = RegistrationOptionsForPreset(std::getenv("WIDE") ? "wide" : "standard");
  if (std::getenv("NOPOSE")) o.skeleton_pose = false;
  if (std::getenv("PRIOR")) o.shape_prior = &testing::SharedShapePrior(std::atoi(std::getenv("PRIOR")),
                                                                           std::getenv("KPRIOR") ? std::atoi(std::getenv("KPRIOR")) : 0);
  if (std::getenv("NOTWIST")) o.pose.twist = o.shape_prior_fit.first_pose.twist = o.shape_prior_fit.repose.twist = false;
  if (std::getenv("TWIST")) o.pose.twist = o.shape_prior_fit.first_pose.twist = o.shape_prior_fit.repose.twist = true;
  if (std::getenv("ROUNDS")) o.shape_prior_fit.rounds = std::atoi(std::getenv("ROUNDS"));
  if (std::getenv("SHAPEIT")) o.shape_prior_fit.shape_iterations = std::atoi(std::getenv("SHAPEIT"));
  if (std::getenv("REVALIGN")) o.alignment.reverse_samples = std::atoi(std::getenv("REVALIGN"));
  if (std::getenv("BAND")) {
    const double b = std::atof(std::getenv("BAND"));
    o.shape_prior_fit.proximal_band_mm = o.shape_prior_fit.first_pose.root_proximal_band_mm =
        o.shape_prior_fit.repose.root_proximal_band_mm = b;
  }
  if (std::getenv("REVD")) {
    const double d = std::atof(std::getenv("REVD"));
    o.shape_prior_fit.max_reverse_distance_mm = o.shape_prior_fit.repose.max_reverse_distance_mm = d;
  }
  if (std::getenv("SLACK")) {
    const double d = std::atof(std::getenv("SLACK"));
    o.pose.joint_slack_mm = o.shape_prior_fit.first_pose.joint_slack_mm = o.shape_prior_fit.repose.joint_slack_mm = d;
  }
  if (std::getenv("HINGE"))
    o.pose.hinge_interphalangeal = o.shape_prior_fit.first_pose.hinge_interphalangeal =
        o.shape_prior_fit.repose.hinge_interphalangeal = true;
  if (std::getenv("ANCHOR")) o.shape_prior_fit.wrist_anchor_sd_mm = std::atof(std::getenv("ANCHOR"));
  if (std::getenv("KNEEOFF")) o.shape_prior_fit.wrist_knee_offset_mm = std::atof(std::getenv("KNEEOFF"));
  if (std::getenv("NOBRIDGE")) o.shape_prior_fit.remove_bridges = false;
  if (std::getenv("FPSWEEPS")) o.shape_prior_fit.first_pose.sweeps = std::atoi(std::getenv("FPSWEEPS"));
  if (std::getenv("RPSWEEPS")) o.shape_prior_fit.repose.sweeps = std::atoi(std::getenv("RPSWEEPS"));
  if (std::getenv("FPIT")) o.shape_prior_fit.first_pose.iterations_per_bone = o.shape_prior_fit.repose.iterations_per_bone = std::atoi(std::getenv("FPIT"));
  if (std::getenv("BRIDGEROUND")) o.shape_prior_fit.bridge_round = std::atoi(std::getenv("BRIDGEROUND"));
  if (std::getenv("BRIDGEMM")) o.shape_prior_fit.bridge_unexplained_mm = std::atof(std::getenv("BRIDGEMM"));
  if (std::getenv("WHOLE"))
    o.pose.root_whole_hand = o.shape_prior_fit.first_pose.root_whole_hand = o.shape_prior_fit.repose.root_whole_hand =
        std::atoi(std::getenv("WHOLE")) != 0;
  if (std::getenv("NOISE")) o.shape_prior_fit.noise_mm = std::atof(std::getenv("NOISE"));
  if (std::getenv("TANW")) o.shape_prior_fit.tangential_weight = std::atof(std::getenv("TANW"));
  if (o.shape_prior) {
    const ShapePrior& p = *o.shape_prior;
    const Eigen::VectorXd x = FlattenVertices(s.standard.V);
    const Eigen::VectorXd b = p.components.transpose() * (x - p.mean);
    const Eigen::VectorXd e = x - p.mean - p.components * b;
    double sum = 0;
    for (int i = 0; i < p.NumVertices(); ++i) sum += e.segment<3>(3 * i).norm();
    if (std::getenv("ORACLE")) o.shape_prior_fit.initial_coefficients = b;
    std::printf("prior: truth's standard shape outside the prior %.3f mm mean; template to truth standard %.3f\n",
                sum / p.NumVertices(), Summarize(VertexErrors(t.mesh.V, s.standard.V)).mean);
  }
  const RegistrationResult r = RegisterScan(t, w, std::getenv("TRUTHSCAN") ? s.posed : s.scan, o);
  if (r.shape_fit.forearm_knee)
    std::printf("forearm knee %.2f mm from the fitted wrist ring (forearm %.2f wide, %.1f long)\n",
                r.shape_fit.forearm_knee->position, r.shape_fit.forearm_knee->reference_breadth,
                r.shape_fit.forearm_knee->forearm_length);
  {
    // The knee seen from the final registration's and the truth's wrist rings (world frame).
    const auto centroid = [&](const Vertices& V, int joint) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (int v : t.joint_vertices[joint]) c += V.row(v).transpose();
      return Eigen::Vector3d(c / t.joint_vertices[joint].size());
    };
    for (const Vertices* V : {&r.registered.V, &s.posed.V}) {
      const Eigen::Vector3d wrist = centroid(*V, model::kWrist);
      const Eigen::Vector3d axis = (centroid(*V, model::kPalmCentre) - wrist).normalized();
      const Eigen::Vector3d radial = centroid(*V, model::kIndexMcp) - centroid(*V, model::kLittleMcp);
      const Eigen::Vector3d across = (radial - radial.dot(axis) * axis).normalized();
      const auto k = FindForearmKnee(s.scan.V, VertexNormals(s.scan), wrist, axis, across);
      const Eigen::Vector3d truth_wrist = centroid(s.posed.V, model::kWrist);
      std::printf("  %s: knee %.2f from its wrist ring; ring - truth ring along its axis %.2f\n",
                  V == &s.posed.V ? "truth" : "registered", k ? k->position : NAN,
                  axis.dot(wrist - truth_wrist));
    }
  }
  std::printf("bridge faces cut %d\n", r.shape_fit.bridge_faces);
  std::printf("seconds: align %.2f pose %.2f nicp %.2f total %.2f\n", r.seconds.align, r.seconds.pose,
              r.seconds.nicp, r.seconds.total);
  auto corr = [&](const Vertices& V_hand) {
    const DistanceStats c = Summarize(VertexErrors(FromHandFrame(r.alignment, V_hand), s.posed.V));
    return c;
  };
  const DistanceStats rigid = corr(t.mesh.V);
  std::printf("align: %s fitness %.3f rmse %.3f margin %.2f | corr mean %.3f p95 %.3f | %.2f s\n",
              ChiralityName(r.chirality), r.alignment.fitness, r.alignment.inlier_rmse, r.alignment.chirality_margin,
              rigid.mean, rigid.p95, r.seconds.align);
  if (r.pose.V.rows() > 0) {
    const DistanceStats p = corr(r.pose.V);
    std::printf("pose: scale %.3f fitness %.3f rmse %.3f | corr mean %.3f p95 %.3f | %.2f s\n", r.pose.root_axis_scale.y(),
                r.pose.fitness, r.pose.inlier_rmse, p.mean, p.p95, r.seconds.pose);
  }
  std::printf("root axis scale %.3f %.3f %.3f\n", r.pose.root_axis_scale.x(), r.pose.root_axis_scale.y(), r.pose.root_axis_scale.z());
  const DistanceStats n = Summarize(VertexErrors(r.registered.V, s.posed.V));
  std::printf("nicp: corr mean %.3f p95 %.3f | surface %.3f | %d solves, %.2f s (solve %.2f)\n", n.mean, n.p95,
              r.residual_matched.mean, r.nicp.iterations, r.seconds.nicp, r.nicp.solve_seconds);
  // Per part correspondence error.
  Eigen::VectorXd e = VertexErrors(r.registered.V, s.posed.V);
  std::array<double, 16> sum{};
  std::array<int, 16> cnt{};
  for (int i = 0; i < e.size(); ++i) {
    sum[t.mesh.labels[i]] += e(i);
    ++cnt[t.mesh.labels[i]];
  }
  {
    // Mean error vector per part (hand frame: x radial, y distal, z palmar): a shift shows
    // here, a twist about the digit averages out.
    TriangleMesh tm;
    tm.V = s.posed.V;
    tm.F = t.mesh.F;
    const Vertices truth_hand = ToHandFrame(r.alignment, tm).V;
    std::array<Eigen::Vector3d, 16> shift;
    shift.fill(Eigen::Vector3d::Zero());
    for (int i = 0; i < e.size(); ++i) shift[t.mesh.labels[i]] += (r.nicp.V.row(i) - truth_hand.row(i)).transpose();
    for (int p = 0; p < 16; ++p) {
      const Eigen::Vector3d m = shift[p] / std::max(1, cnt[p]);
      std::printf("  part %2d: %.2f  mean shift %.2f %.2f %.2f\n", p, sum[p] / std::max(1, cnt[p]), m.x(), m.y(), m.z());
    }
  }
  {
    const SurfaceQuery q(s.scan);
    std::printf("registered to scan (scan frame): %.3f\n", Summarize(q.Distances(r.registered.V)).mean);
    const Rigid3d fit = FitRigid(r.registered.V, s.posed.V);
    std::printf("after best rigid fit to truth: %.3f; posed-to-scan %.3f\n",
                Summarize(VertexErrors(Transform(fit, r.registered.V), s.posed.V)).mean,
                Summarize(q.Distances(s.posed.V)).mean);
  }
  {
    const Rigid3d best_rigid = FitRigid(t.mesh.V, s.posed.V);
    const Sim3d best_sim = FitSimilarity(t.mesh.V, s.posed.V);
    std::printf("template best rigid to truth %.3f, best similarity %.3f (scale %.3f)\n",
                Summarize(VertexErrors(Transform(best_rigid, t.mesh.V), s.posed.V)).mean,
                Summarize(VertexErrors(Transform(best_sim, t.mesh.V), s.posed.V)).mean, best_sim.scale);
    {
      const std::vector<bool> cap = WristCapVertices(t);
      std::vector<int> idx;
      for (int i = 0; i < t.mesh.NumVertices(); ++i)
        if (t.mesh.labels[i] == 0 && !cap[i]) idx.push_back(i);
      Vertices a(idx.size(), 3), b(idx.size(), 3);
      for (size_t k = 0; k < idx.size(); ++k) { a.row(k) = t.mesh.V.row(idx[k]); b.row(k) = s.posed.V.row(idx[k]); }
      std::printf("true palm-only similarity scale %.3f\n", FitSimilarity(a, b).scale);
    }
    const Eigen::RowVector3d d = r.registered.V.colwise().mean() - s.posed.V.colwise().mean();
    std::printf("centroid offset registered - truth: %.2f %.2f %.2f\n", d(0), d(1), d(2));
    // in hand frame
    TriangleMesh tm; tm.V = s.posed.V; tm.F = t.mesh.F;
    const Vertices truth_hand = ToHandFrame(r.alignment, tm).V;
    const Vertices reg_hand = r.nicp.V;
    const Eigen::RowVector3d dh = reg_hand.colwise().mean() - truth_hand.colwise().mean();
    std::printf("centroid offset in hand frame: %.2f %.2f %.2f\n", dh(0), dh(1), dh(2));
    for (int j : {0, 1, 4, 7, 16, 17, 18}) {
      const Eigen::RowVector3d a = model::EstimateKeyPoints(t, truth_hand).row(j), b = model::EstimateKeyPoints(t, reg_hand).row(j);
      std::printf("  joint %d truth %.1f %.1f %.1f reg %.1f %.1f %.1f\n", j, a(0), a(1), a(2), b(0), b(1), b(2));
    }
  }
  std::printf("joints %.3f\n", (r.joints - s.joints).rowwise().norm().mean());
  {
    std::printf("joint errors:");
    for (int j = 0; j < 21; ++j) std::printf(" %d:%.1f", j, (r.joints.row(j) - s.joints.row(j)).norm());
    std::printf("\n");
    if (r.pose.V.rows() > 0) {
      const Eigen::VectorXd ep = VertexErrors(FromHandFrame(r.alignment, r.pose.V), s.posed.V);
      std::array<double, 16> ps{};
      std::array<int, 16> pc{};
      for (int i = 0; i < ep.size(); ++i) {
        ps[t.mesh.labels[i]] += ep(i);
        ++pc[t.mesh.labels[i]];
      }
      std::printf("pose-stage parts:");
      for (int p = 0; p < 16; ++p) std::printf(" %d:%.2f", p, ps[p] / std::max(1, pc[p]));
      std::printf("\n");
    }
    std::printf("artefacts: %s\n", s.artefacts.ToJson().dump().c_str());
    std::printf("posture: %s\n", s.posture.ToJson().dump().c_str());
  }
  for (const auto& wmsg : r.warnings) std::printf("  warning: %s\n", wmsg.c_str());
  if (r.pose.V.rows() > 0) {
    EXPECT_LT(corr(r.pose.V).mean, rigid.mean);
  }
  EXPECT_LT(n.mean, r.pose.V.rows() > 0 ? corr(r.pose.V).mean : rigid.mean);
}

// Figures per seed (disabled: SEEDS="11,12,13,14" standard right hands, LEFT=1 left hands,
// PRIOR=60 with the shape prior): correspondence mean / p95, surface, joints, seconds.
TEST(RegistrationDev, DISABLED_Seeds) {
  const auto& t = DevTemplate();
  static const model::SkinningWeights w = model::ComputeSkinningWeights(t);
  sim::SubjectOptions so;
  so.preset = std::getenv("WIDE") ? sim::PosturePreset::kWide : sim::PosturePreset::kStandard;
  so.left_hand_fraction = std::getenv("LEFT") ? 1.0 : 0.0;
  // WIDEOPT: the wide preset's options (WIDE alone: wide subjects, standard options).
  RegistrationOptions o = RegistrationOptionsForPreset(std::getenv("WIDEOPT") ? "wide" : "standard");
  if (std::getenv("PRIOR")) o.shape_prior = &testing::SharedShapePrior(std::atoi(std::getenv("PRIOR")));
  if (std::getenv("ROUNDS")) o.shape_prior_fit.rounds = std::atoi(std::getenv("ROUNDS"));
  if (std::getenv("SHAPEIT")) o.shape_prior_fit.shape_iterations = std::atoi(std::getenv("SHAPEIT"));
  if (std::getenv("SHAPETOL")) o.shape_prior_fit.shape_tolerance_mm = std::atof(std::getenv("SHAPETOL"));
  if (std::getenv("ANDERSON")) o.shape_prior_fit.anderson_depth = std::atoi(std::getenv("ANDERSON"));
  if (std::getenv("STRIDE")) o.shape_prior_fit.vertex_stride = std::atoi(std::getenv("STRIDE"));
  if (std::getenv("BAND")) {
    const double b = std::atof(std::getenv("BAND"));
    o.shape_prior_fit.proximal_band_mm = o.shape_prior_fit.first_pose.root_proximal_band_mm =
        o.shape_prior_fit.repose.root_proximal_band_mm = b;
  }
  if (std::getenv("SBAND")) o.shape_prior_fit.proximal_band_mm = std::atof(std::getenv("SBAND"));
  if (std::getenv("REVS")) o.shape_prior_fit.reverse_samples = std::atoi(std::getenv("REVS"));
  if (std::getenv("ANCHOR")) o.shape_prior_fit.wrist_anchor_sd_mm = std::atof(std::getenv("ANCHOR"));
  if (std::getenv("KNEEOFF")) o.shape_prior_fit.wrist_knee_offset_mm = std::atof(std::getenv("KNEEOFF"));
  if (std::getenv("NOISE")) o.shape_prior_fit.noise_mm = std::atof(std::getenv("NOISE"));
  if (std::getenv("TANW")) o.shape_prior_fit.tangential_weight = std::atof(std::getenv("TANW"));
  if (std::getenv("NOBRIDGE")) o.shape_prior_fit.remove_bridges = false;
  if (std::getenv("FPSWEEPS")) o.shape_prior_fit.first_pose.sweeps = std::atoi(std::getenv("FPSWEEPS"));
  if (std::getenv("RPSWEEPS")) o.shape_prior_fit.repose.sweeps = std::atoi(std::getenv("RPSWEEPS"));
  if (std::getenv("FPIT")) o.shape_prior_fit.first_pose.iterations_per_bone = o.shape_prior_fit.repose.iterations_per_bone = std::atoi(std::getenv("FPIT"));
  if (std::getenv("BRIDGEROUND")) o.shape_prior_fit.bridge_round = std::atoi(std::getenv("BRIDGEROUND"));
  if (std::getenv("BRIDGEMM")) o.shape_prior_fit.bridge_unexplained_mm = std::atof(std::getenv("BRIDGEMM"));
  if (std::getenv("WHOLE"))
    o.pose.root_whole_hand = o.shape_prior_fit.first_pose.root_whole_hand = o.shape_prior_fit.repose.root_whole_hand =
        std::atoi(std::getenv("WHOLE")) != 0;
  if (std::getenv("SLACK")) {
    const double d = std::atof(std::getenv("SLACK"));
    o.pose.joint_slack_mm = o.shape_prior_fit.first_pose.joint_slack_mm = o.shape_prior_fit.repose.joint_slack_mm = d;
  }
  if (std::getenv("NOSEARCH")) o.pose.search_finger_postures = o.shape_prior_fit.first_pose.search_finger_postures = false;
  // NICPSTIFF="50,20,10": NICP's stiffness schedule; FINEIT: its fine iterations.
  if (std::getenv("NICPSTIFF")) {
    o.nicp.stiffness.clear();
    const std::string list = std::getenv("NICPSTIFF");
    for (size_t p = 0; p < list.size();) {
      const size_t e = std::min(list.find(',', p), list.size());
      o.nicp.stiffness.push_back(std::atof(list.substr(p, e - p).c_str()));
      p = e + 1;
    }
  }
  if (std::getenv("FINEIT")) o.nicp.fine_iterations = std::atoi(std::getenv("FINEIT"));
  // NREFINED: the alignment's refined candidates.
  if (std::getenv("NREFINED")) o.alignment.num_refined = std::atoi(std::getenv("NREFINED"));
  // ANCHOR: the wrist anchor's sd (0: off); KNEEOFF: the wrist ring's offset from the knee.
  if (std::getenv("ANCHOR")) o.shape_prior_fit.wrist_anchor_sd_mm = std::atof(std::getenv("ANCHOR"));
  if (std::getenv("KNEEOFF")) o.shape_prior_fit.wrist_knee_offset_mm = std::atof(std::getenv("KNEEOFF"));
  const std::string seeds = std::getenv("SEEDS") ? std::getenv("SEEDS") : "11,12,13,14";
  double sum_mean = 0;
  int count = 0;
  for (size_t pos = 0; pos < seeds.size();) {
    const size_t end = std::min(seeds.find(',', pos), seeds.size());
    const int seed = std::atoi(seeds.substr(pos, end - pos).c_str());
    pos = end + 1;
    const sim::Subject s = sim::SubjectGenerator(t, so).Generate(seed, 0);
    const RegistrationResult r = RegisterScan(t, w, s.scan, o);
    const DistanceStats c = Summarize(VertexErrors(r.registered.V, s.posed.V));
    const double joints = (r.joints - s.joints).rowwise().norm().mean();
    const double anatomical = (r.joints - s.anatomical_joints).topRows(model::kNumJoints).rowwise().norm().mean();
    std::printf("seed %d %s%s: corr mean %.3f p95 %.3f | surface matched %.3f all %.3f | joints %.3f (anatomical %.3f) | "
                "bridges %d fused %zu | %.2f s (align %.2f pose %.2f nicp %.2f)\n",
                seed, s.left ? "left" : "right", o.shape_prior ? " prior" : "", c.mean, c.p95, r.residual_matched.mean,
                r.residual_all.mean, joints, anatomical, r.shape_fit.bridge_faces, r.fused_pairs.size(), r.seconds.total,
                r.seconds.align, r.seconds.pose, r.seconds.nicp);
    if (std::getenv("MOVES")) {
      std::printf("  shape steps %zu:", r.shape_fit.step_moves_mm.size());
      for (double m : r.shape_fit.step_moves_mm) std::printf(" %.3f", m);
      std::printf("\n");
    }
    std::fflush(stdout);
    sum_mean += c.mean;
    ++count;
  }
  std::printf("mean over %d seeds: %.3f\n", count, sum_mean / std::max(1, count));
}

// The skinning model's own floor (disabled; SEEDS as above): the subject's true standard
// shape posed by linear blend skinning with the template's weights and the simulator's
// true segment motions, against the simulator's posed hand. No fitting involved.
TEST(RegistrationDev, DISABLED_SkinningFloor) {
  const auto& t = DevTemplate();
  static const model::SkinningWeights w = model::ComputeSkinningWeights(t);
  sim::SubjectOptions so;
  so.preset = std::getenv("WIDE") ? sim::PosturePreset::kWide : sim::PosturePreset::kStandard;
  so.write_scan = false;
  for (const int seed : EnvSeeds()) {
    const sim::Subject s = sim::SubjectGenerator(t, so).Generate(seed, 0);
    const std::vector<Eigen::Affine3d> T = TrueBoneMotions(s);
    Vertices lbs(t.mesh.NumVertices(), 3);
    for (int i = 0; i < t.mesh.NumVertices(); ++i) {
      const Eigen::Vector3d v = s.standard.V.row(i).transpose();
      Eigen::Vector3d x = Eigen::Vector3d::Zero();
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(w.W, i); it; ++it) x += it.value() * (T[it.col()] * v);
      lbs.row(i) = x.transpose();
    }
    const Vertices truth = Transform(s.world_from_hand.Inverse(), s.posed.V);
    const Eigen::VectorXd e = VertexErrors(lbs, truth);
    std::array<double, 16> sum{};
    std::array<Eigen::Vector3d, 16> shift;
    shift.fill(Eigen::Vector3d::Zero());
    std::array<int, 16> cnt{};
    for (int i = 0; i < e.size(); ++i) {
      sum[t.mesh.labels[i]] += e(i);
      shift[t.mesh.labels[i]] += (lbs.row(i) - truth.row(i)).transpose();
      ++cnt[t.mesh.labels[i]];
    }
    std::printf("seed %d: LBS of the true standard shape by the true motions: %.3f mean, p95 %.3f\n", seed,
                Summarize(e).mean, Summarize(e).p95);
    for (int p = 0; p < 16; ++p) {
      const Eigen::Vector3d m = shift[p] / std::max(1, cnt[p]);
      std::printf("  part %2d: %.2f  mean shift %.2f %.2f %.2f\n", p, sum[p] / std::max(1, cnt[p]), m.x(), m.y(), m.z());
    }
  }
}

// The articulated pose of the subject's true standard shape on its true posed hand (hand
// frame, no alignment step), started from the identity or (FROMTRUTH=1) from the true
// segment motions; REALSCAN=1 fits the artefact scan instead (its forearm stub included).
TEST(RegistrationDev, DISABLED_PoseOfTheTrueShape) {
  const auto& t = DevTemplate();
  static const model::SkinningWeights w = model::ComputeSkinningWeights(t);
  sim::SubjectOptions so;
  const int seed = std::getenv("SEED") ? std::atoi(std::getenv("SEED")) : 11;
  const sim::Subject s = sim::SubjectGenerator(t, so).Generate(seed, 0);
  const std::vector<Eigen::Affine3d> T = TrueBoneMotions(s);
  const Rigid3d hand_from_world = s.world_from_hand.Inverse();
  TriangleMesh scan;
  if (std::getenv("REALSCAN")) {
    scan = s.scan;
  } else {
    scan.V = s.posed.V;
    scan.F = t.mesh.F;
  }
  scan.V = Transform(hand_from_world, scan.V);
  const Vertices truth = Transform(hand_from_world, s.posed.V);
  const TriangleTree q(scan);
  Vertices fn(scan.NumFaces(), 3);
  for (int f = 0; f < scan.NumFaces(); ++f) {
    const Eigen::Vector3d a = scan.V.row(scan.F(f, 0)), b = scan.V.row(scan.F(f, 1)), c = scan.V.row(scan.F(f, 2));
    fn.row(f) = (b - a).cross(c - a).normalized().transpose();
  }
  const model::HandTemplate rest = WithRestShape(t, s.standard.V);
  ShapePriorOptions po;
  ArticulatedPoseOptions o = po.first_pose;
  if (std::getenv("SLACK")) o.joint_slack_mm = std::atof(std::getenv("SLACK"));
  if (std::getenv("NOHINGE")) o.hinge_interphalangeal = false;
  if (std::getenv("NOREV")) o.reverse_samples = 0;
  if (std::getenv("WHOLE")) o.root_whole_hand = true;
  if (std::getenv("SWEEPS")) o.sweeps = std::atoi(std::getenv("SWEEPS"));
  if (std::getenv("END")) o.end_distance_mm = std::atof(std::getenv("END"));
  if (std::getenv("FROMTRUTH")) o.start_distance_mm = o.end_distance_mm;
  const ArticulatedPose p = FitArticulatedPose(rest, w, q, fn, scan.V, VertexNormals(scan), WristCapVertices(t), o,
                                               std::getenv("FROMTRUTH") ? &T : nullptr);
  const Eigen::VectorXd e = VertexErrors(p.V, truth);
  std::printf("seed %d: pose of the true shape %.3f mean, p95 %.3f, rmse %.3f fitness %.3f\n", seed, Summarize(e).mean,
              Summarize(e).p95, p.inlier_rmse, p.fitness);
  std::array<double, 16> sum{};
  std::array<Eigen::Vector3d, 16> shift;
  shift.fill(Eigen::Vector3d::Zero());
  std::array<int, 16> cnt{};
  for (int i = 0; i < e.size(); ++i) {
    sum[t.mesh.labels[i]] += e(i);
    shift[t.mesh.labels[i]] += (p.V.row(i) - truth.row(i)).transpose();
    ++cnt[t.mesh.labels[i]];
  }
  for (int part = 0; part < 16; ++part) {
    const Eigen::Vector3d m = shift[part] / std::max(1, cnt[part]);
    std::printf("  part %2d: %.2f  mean shift %.2f %.2f %.2f\n", part, sum[part] / std::max(1, cnt[part]), m.x(), m.y(), m.z());
  }
}


// The forearm knee on the simulator's scans (disabled; SEEDS as above, WIDE=1 the wide
// preset): measured from each truth's own wrist ring and axis, as the shape fit measures it
// from its fitted hand. The wrist ring's offset from the knee against the model in
// ShapePriorOptions (wrist_knee_offset_mm, wrist_knee_offset_per_mm) and the wrist's turn;
// the figures in docs/REGISTRATION.md "The wrist anchor" (seeds 2000..2039 fitted it).
TEST(RegistrationDev, DISABLED_WidthProfile) {
  const auto& t = DevTemplate();
  sim::SubjectOptions so;
  so.preset = std::getenv("WIDE") ? sim::PosturePreset::kWide : sim::PosturePreset::kStandard;
  const ShapePriorOptions model;
  const auto centroid = [&](const Vertices& V, int joint) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int v : t.joint_vertices[joint]) c += V.row(v).transpose();
    return Eigen::Vector3d(c / t.joint_vertices[joint].size());
  };
  const auto axes = [&](const Vertices& V) {
    const Eigen::Vector3d wrist = centroid(V, model::kWrist);
    const Eigen::Vector3d axis = (centroid(V, model::kPalmCentre) - wrist).normalized();
    const Eigen::Vector3d radial = centroid(V, model::kIndexMcp) - centroid(V, model::kLittleMcp);
    return std::array<Eigen::Vector3d, 3>{wrist, axis, (radial - radial.dot(axis) * axis).normalized()};
  };
  // Every turn measured (the limits apply below), counted from the template's straight wrist.
  ForearmKneeOptions any_turn;
  any_turn.max_deviation_deg = any_turn.max_flexion_deg = 90;
  const auto rest = axes(t.mesh.V);
  any_turn.neutral_deviation_deg = std::atan2(rest[2].y(), rest[1].y()) * 180 / M_PI;
  any_turn.neutral_flexion_deg = std::atan2(rest[1].cross(rest[2]).y(), rest[1].y()) * 180 / M_PI;
  // SCAN=mesh TRUTH=mesh: a scan file (e.g. a session's reconstruct/scan.ply) and its hand in
  // template topology in the same frame, for the wrist ring (capture/set.truth/hand.ply is the
  // dense true surface, not template topology: a registration with a known small error will do).
  if (std::getenv("SCAN") && std::getenv("TRUTH")) {
    const TriangleMesh scan = ReadMesh(std::getenv("SCAN"));
    const auto h = axes(ReadMesh(std::getenv("TRUTH")).V);
    const auto k = FindForearmKnee(scan.V, VertexNormals(scan), h[0], h[1], h[2], any_turn);
    if (!k) {
      std::printf("no knee\n");
      return;
    }
    const double predicted = model.wrist_knee_offset_mm + model.wrist_knee_offset_per_mm * (k->reference_breadth - 50);
    std::printf("forearm breadth %.2f length %.1f, ring %.2f distal of the knee, model error %.2f | deviation %.1f "
                "flexion %.1f\n",
                k->reference_breadth, k->forearm_length, -k->position, -k->position - predicted, k->deviation_deg,
                k->flexion_deg);
    return;
  }
  for (const int seed : EnvSeeds()) {
    const sim::Subject s = sim::SubjectGenerator(t, so).Generate(seed, 0);
    const auto h = axes(s.posed.V);
    const auto k = FindForearmKnee(s.scan.V, VertexNormals(s.scan), h[0], h[1], h[2], any_turn);
    std::printf("seed %d stub %.1f wrist flex %.1f dev %.1f W %.1f", seed, s.artefacts.forearm_stub, s.posture.wrist_flexion,
                s.posture.wrist_deviation, s.shape.wrist_breadth);
    if (!k) {
      std::printf(" | no knee\n");
      continue;
    }
    const double offset = -k->position;  // the ring is at the origin
    const double predicted = model.wrist_knee_offset_mm + model.wrist_knee_offset_per_mm * (k->reference_breadth - 50);
    const bool kept = std::abs(k->deviation_deg) <= model.forearm_knee.max_deviation_deg &&
                      std::abs(k->flexion_deg) <= model.forearm_knee.max_flexion_deg;
    std::printf(" | forearm breadth %.2f, ring %.2f distal of the knee, model error %.2f | turn: deviation %.1f "
                "flexion %.1f -> %s\n",
                k->reference_breadth, offset, offset - predicted, k->deviation_deg, k->flexion_deg,
                kept ? "anchored" : "no anchor");
  }
}

}  // namespace
}  // namespace hs::reg
