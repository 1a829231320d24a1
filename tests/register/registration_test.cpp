// Registration against the simulator's ground truth (scan-like meshes with artefacts).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <tuple>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/transform.h"
#include "core/surface_distance.h"
#include "model/bbw.h"
#include "model/ssm.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "tests/register/shape_prior_fixture.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

using sim::testing::SharedTemplate;

// What the method reaches today (measured, docs/REGISTRATION.md), tighter than the issue's
// acceptance (correspondence mean 1.0 / p95 2.5 mm, joints 2 mm, asserted below). Template
// digit joints at the centres of rotation.
// With the population shape prior, the wrist anchor and the shape steps' tangential weight
// 0.1, standard seeds 11, 12, 13: 0.343 / 0.775 / 0.103, 0.349 / 0.813 / 0.195 and
// 0.503 / 1.426 / 0.252 mm (mean / p95 / joints). The margin is wide on purpose: a change of
// summation order alone moved benchmark subject 1000 by 0.35 mm (docs/REGISTRATION.md).
constexpr double kPriorCorrMean = 0.65;    // mm
constexpr double kPriorCorrP95 = 1.8;      // mm
constexpr double kPriorJoints = 0.35;      // mm
// Without the prior (free per-bone scales): standard seed 12 1.27 / 2.81 / 0.80, the
// turned seed 31 1.64 / 4.36 / 1.30 (measured with the ring-centroid joints).
constexpr double kFreeCorrMean = 1.8;      // mm
constexpr double kFreeCorrP95 = 4.6;       // mm
constexpr double kFreeJoints = 1.4;        // mm
// The left hand (seed 21, without the prior): 1.69 / 3.74 / 1.64.
constexpr double kLeftCorrMean = 1.9;      // mm
constexpr double kLeftCorrP95 = 3.9;       // mm
constexpr double kLeftJoints = 1.8;        // mm
// Wide preset (fingers flexed up to 60 degrees per joint), with the prior: seed 5 (index
// and middle MCP flexed 45 and 49 degrees) 0.989 / 3.486 / 0.464 mm (1.060 / 3.309 / 0.588
// point to point; its wrist deviated 15 degrees: no wrist anchor); 1.21 / 3.39 / 0.73 mm when the fingers' grid search came
// (4.49 / 29.2 / 7.52 mm without it: fingers on their neighbours).
constexpr double kWideCorrMean = 1.5;      // mm
constexpr double kWideCorrP95 = 4.2;       // mm
constexpr double kWideJoints = 1.0;        // mm
// Met as specified by the issue on every scan measured.
constexpr double kSurfaceMatched = 0.2;    // mm
// Loose bound for the scans registered only to check another behaviour (scale, components).
constexpr double kAnyCorrMean = 6.0;       // mm

// Fewer sweeps and solves, for registrations that check plumbing (scale, components,
// low confidence), not accuracy.
RegistrationOptions QuickOptions() {
  RegistrationOptions o;
  o.alignment.refine_iterations = 15;
  o.pose.sweeps = 4;
  o.nicp.stiffness = {20, 5};
  o.nicp.fine_iterations = 1;
  return o;
}

const model::SkinningWeights& SharedWeights() {
  static const model::SkinningWeights w = model::ComputeSkinningWeights(SharedTemplate());
  return w;
}

RegistrationOptions WithPrior() {
  RegistrationOptions o;
  o.shape_prior = &testing::SharedShapePrior();
  return o;
}

sim::Subject MakeSubject(std::uint64_t seed, sim::PosturePreset preset = sim::PosturePreset::kStandard,
                         bool left = false) {
  sim::SubjectOptions o;
  o.preset = preset;
  o.left_hand_fraction = left ? 1.0 : 0.0;
  return sim::SubjectGenerator(SharedTemplate(), o).Generate(seed, 0);
}

struct Figures {
  double corr_mean = 0, corr_p95 = 0, surface_matched = 0, surface_all = 0, joints = 0;
};

Figures Measure(const RegistrationResult& r, const Vertices& posed, const sim::JointMatrix& joints) {
  Figures f;
  const DistanceStats c = Summarize(VertexErrors(r.registered.V, posed));
  f.corr_mean = c.mean;
  f.corr_p95 = c.p95;
  f.surface_matched = r.residual_matched.mean;
  f.surface_all = r.residual_all.mean;
  f.joints = (r.joints - joints).rowwise().norm().mean();
  std::printf("  corr mean %.3f p95 %.3f | surface matched %.3f all %.3f | joints %.3f | %.2f s (align %.2f pose %.2f nicp %.2f)\n",
              f.corr_mean, f.corr_p95, f.surface_matched, f.surface_all, f.joints, r.seconds.total, r.seconds.align,
              r.seconds.pose, r.seconds.nicp);
  return f;
}

struct Registered {
  sim::Subject subject;
  RegistrationResult result;
  Figures figures;
};

// One registration per standard-preset (seed, prior) case, shared by the tests that look
// at it (a registration is the expensive part of every test here).
const Registered& Standard(std::uint64_t seed, bool prior) {
  static std::map<std::pair<std::uint64_t, bool>, Registered> cache;
  auto it = cache.find({seed, prior});
  if (it != cache.end()) return it->second;
  Registered c;
  c.subject = MakeSubject(seed);
  c.result = RegisterScan(SharedTemplate(), SharedWeights(), c.subject.scan, prior ? WithPrior() : RegistrationOptions{});
  std::printf("seed %llu, %s:", static_cast<unsigned long long>(seed), prior ? "shape prior" : "free scales");
  c.figures = Measure(c.result, c.subject.posed.V, c.subject.joints);
  return cache.emplace(std::make_pair(seed, prior), std::move(c)).first->second;
}

// The acceptance figures on the standard preset, with the shape prior and the
// wrist anchor (docs/REGISTRATION.md "The wrist anchor").
TEST(Registration, StandardPresetMeetsAcceptance) {
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const Registered& c = Standard(seed, /*prior=*/true);
    EXPECT_EQ(c.result.chirality, Chirality::kRight);
    EXPECT_LT(c.figures.corr_mean, 1.0) << "seed " << seed;
    EXPECT_LT(c.figures.corr_p95, 2.5) << "seed " << seed;
    EXPECT_LT(c.figures.surface_matched, 0.2) << "seed " << seed;
    EXPECT_LT(c.figures.joints, 2.0) << "seed " << seed;
  }
}

TEST(Registration, StandardPresetWithShapePriorReachedLevel) {
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const Registered& c = Standard(seed, /*prior=*/true);
    EXPECT_EQ(c.result.chirality, Chirality::kRight);
    EXPECT_LT(c.figures.corr_mean, kPriorCorrMean) << "seed " << seed;
    EXPECT_LT(c.figures.corr_p95, kPriorCorrP95) << "seed " << seed;
    EXPECT_LT(c.figures.surface_matched, kSurfaceMatched) << "seed " << seed;
    EXPECT_LT(c.figures.joints, kPriorJoints) << "seed " << seed;
    const nlohmann::json j = c.result.ToJson();
    EXPECT_EQ(j.at("method"), "nicp");
    ASSERT_FALSE(j.at("shape_prior").is_null());
    EXPECT_EQ(j.at("shape_prior").at("num_components").get<int>(), testing::SharedShapePrior().NumComponents());
    // The wrist anchor found the forearm's knee (the standard preset's wrists turn little).
    const nlohmann::json& knee = j.at("shape_prior").at("forearm_knee");
    ASSERT_FALSE(knee.is_null()) << "seed " << seed;
    EXPECT_NEAR(knee.at("forearm_breadth_mm").get<double>(), 0.9 * c.subject.shape.wrist_breadth, 2.0) << "seed " << seed;
    EXPECT_GT(j.at("matched_vertices").get<int>(), SharedTemplate().mesh.NumVertices() / 2);
  }
}

TEST(Registration, StandardPresetWithoutPriorReachedLevel) {
  const Registered& c = Standard(12, /*prior=*/false);
  EXPECT_EQ(c.result.chirality, Chirality::kRight);
  EXPECT_LT(c.figures.corr_mean, kFreeCorrMean);
  EXPECT_LT(c.figures.corr_p95, kFreeCorrP95);
  EXPECT_LT(c.figures.surface_matched, kSurfaceMatched);
  EXPECT_LT(c.figures.joints, kFreeJoints);
  EXPECT_TRUE(c.result.ToJson().at("shape_prior").is_null());
  // The prior is what brings the palm and the digit proportions closer.
  EXPECT_LT(Standard(12, true).figures.corr_mean, c.figures.corr_mean);
}

TEST(Registration, LeftHandIsDetectedAndRegistered) {
  const sim::Subject s = MakeSubject(21, sim::PosturePreset::kStandard, /*left=*/true);
  ASSERT_TRUE(s.left);
  const RegistrationResult r = RegisterScan(SharedTemplate(), SharedWeights(), s.scan);
  std::printf("left hand (margin %.2f mm^2), free scales:", r.alignment.chirality_margin);
  const Figures f = Measure(r, s.posed.V, s.joints);
  EXPECT_EQ(r.chirality, Chirality::kLeft);
  EXPECT_GT(r.alignment.chirality_margin, 0.0);
  EXPECT_LT(f.corr_mean, kLeftCorrMean);
  EXPECT_LT(f.corr_p95, kLeftCorrP95);
  EXPECT_LT(f.joints, kLeftJoints);
  // Outward faces on the mirrored result too.
  EXPECT_GT(SignedVolume(r.registered), 0.0);
}

// Strongly flexed fingers: the first pose's finger search finds each finger's flexion
// from straight; the ICP alone put flexed fingers onto their neighbours.
TEST(Registration, FlexedFingersWithShapePrior) {
  const sim::Subject s = MakeSubject(5, sim::PosturePreset::kWide);
  ASSERT_GT(*std::max_element(s.posture.mcp_flexion.begin() + 1, s.posture.mcp_flexion.end()), 40.0);
  const RegistrationResult r = RegisterScan(SharedTemplate(), SharedWeights(), s.scan, WithPrior());
  std::printf("wide seed 5, shape prior:");
  const Figures f = Measure(r, s.posed.V, s.joints);
  EXPECT_LT(f.corr_mean, kWideCorrMean);
  EXPECT_LT(f.corr_p95, kWideCorrP95);
  EXPECT_LT(f.surface_matched, kSurfaceMatched);
  EXPECT_LT(f.joints, kWideJoints);
  EXPECT_GT(r.ToJson().at("shape_prior").at("finger_search_seconds").get<double>(), 0.0);
  // Its wrist is deviated 15 degrees: past the anchor's limit, so no anchor.
  EXPECT_TRUE(r.ToJson().at("shape_prior").at("forearm_knee").is_null());
}

TEST(Registration, ArbitraryOrientationIsHandled) {
  const sim::Subject s = MakeSubject(31);
  const Rigid3d turn(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d(1, 1, 0).normalized()) *
                                        Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ())),
                     Eigen::Vector3d(300, -120, 45));
  TriangleMesh scan = s.scan;
  scan.V = Transform(turn, scan.V);
  const RegistrationResult r = RegisterScan(SharedTemplate(), SharedWeights(), scan);
  std::printf("turned 180 deg, free scales:");
  const sim::JointMatrix joints = Transform(turn, Vertices(s.joints));
  const Figures f = Measure(r, Transform(turn, s.posed.V), joints);
  EXPECT_EQ(r.chirality, Chirality::kRight);
  EXPECT_LT(f.corr_mean, kFreeCorrMean);
  EXPECT_LT(f.corr_p95, kFreeCorrP95);
  EXPECT_LT(f.joints, kFreeJoints);
}

TEST(Registration, ShapePriorFromModelRejectsOtherModels) {
  Eigen::MatrixXd X = Eigen::MatrixXd::Random(30, 4);
  const model::ShapeModel small = model::FitShapeModel(X, {});
  try {
    ShapePriorFromModel(small, SharedTemplate());
    ADD_FAILURE() << "a 10-vertex model was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("vertices"), std::string::npos) << e.what();
  }
  model::SsmOptions kpca;
  kpca.method = model::SsmMethod::kKpcaRbf;
  try {
    ShapePriorFromModel(model::FitShapeModel(X, kpca), SharedTemplate());
    ADD_FAILURE() << "a kernel model was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("linear"), std::string::npos) << e.what();
  }
}

// A closed box of the given size (mm), 12 triangles, split finer so it has enough vertices.
TriangleMesh Box(const Eigen::Vector3d& size, int splits) {
  TriangleMesh m;
  std::vector<Eigen::Vector3d> V;
  std::vector<Eigen::Vector3i> F;
  // Six faces, each a (splits x splits) grid.
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      const int base = static_cast<int>(V.size());
      for (int i = 0; i <= splits; ++i)
        for (int j = 0; j <= splits; ++j) {
          Eigen::Vector3d p;
          p(axis) = side ? size(axis) / 2 : -size(axis) / 2;
          p(u) = (static_cast<double>(i) / splits - 0.5) * size(u);
          p(v) = (static_cast<double>(j) / splits - 0.5) * size(v);
          V.push_back(p);
        }
      for (int i = 0; i < splits; ++i)
        for (int j = 0; j < splits; ++j) {
          const int a = base + i * (splits + 1) + j, b = a + splits + 1, c = b + 1, d = a + 1;
          if (side) {
            F.emplace_back(a, b, c);
            F.emplace_back(a, c, d);
          } else {
            F.emplace_back(a, c, b);
            F.emplace_back(a, d, c);
          }
        }
    }
  // Weld the grids' shared edges into one closed surface.
  std::map<std::array<long long, 3>, int> index;
  std::vector<int> remap(V.size());
  std::vector<Eigen::Vector3d> unique;
  for (size_t i = 0; i < V.size(); ++i) {
    const std::array<long long, 3> key = {std::llround(V[i].x() * 1e6), std::llround(V[i].y() * 1e6),
                                          std::llround(V[i].z() * 1e6)};
    auto [it, inserted] = index.emplace(key, static_cast<int>(unique.size()));
    if (inserted) unique.push_back(V[i]);
    remap[i] = it->second;
  }
  m.V.resize(static_cast<int>(unique.size()), 3);
  for (size_t i = 0; i < unique.size(); ++i) m.V.row(static_cast<int>(i)) = unique[i].transpose();
  m.F.resize(static_cast<int>(F.size()), 3);
  for (size_t i = 0; i < F.size(); ++i)
    m.F.row(static_cast<int>(i)) = Eigen::RowVector3i(remap[F[i](0)], remap[F[i](1)], remap[F[i](2)]);
  return m;
}

// A sphere from a subdivided box, projected.
TriangleMesh Sphere(double radius) {
  TriangleMesh m = Box(Eigen::Vector3d(1, 1, 1), 30);
  for (int i = 0; i < m.NumVertices(); ++i) m.V.row(i) = radius * m.V.row(i).normalized();
  return m;
}

template <typename F>
std::string InputErrorMessage(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Registration, BadScansGiveClearErrors) {
  const auto& t = SharedTemplate();
  const auto& w = SharedWeights();
  EXPECT_NE(InputErrorMessage([&] { RegisterScan(t, w, TriangleMesh{}); }).find("empty"), std::string::npos);

  const sim::Subject s = MakeSubject(41);
  TriangleMesh metres = s.scan;
  metres.V /= 1000.0;
  const std::string m = InputErrorMessage([&] { RegisterScan(t, w, metres); });
  EXPECT_NE(m.find("metres"), std::string::npos) << m;
  EXPECT_NE(m.find("--scale 1000"), std::string::npos) << m;
  // ... and with the documented scale option it registers.
  RegistrationOptions scaled = QuickOptions();
  scaled.preparation.scale = 1000.0;
  const RegistrationResult r = RegisterScan(t, w, metres, scaled);
  EXPECT_LT(Summarize(VertexErrors(r.registered.V, s.posed.V)).mean, kAnyCorrMean);

  for (const auto& [factor, unit, option] : {std::tuple{100.0, "decimetres", "--scale 100"},
                                              std::tuple{10.0, "centimetres", "--scale 10"}}) {
    TriangleMesh other = s.scan;
    other.V /= factor;
    const std::string message = InputErrorMessage([&] { RegisterScan(t, w, other); });
    EXPECT_NE(message.find(unit), std::string::npos) << message;
    EXPECT_NE(message.find(option), std::string::npos) << message;
  }

  TriangleMesh huge = s.scan;
  huge.V *= 50.0;
  EXPECT_NE(InputErrorMessage([&] { RegisterScan(t, w, huge); }).find("outside"), std::string::npos);

  // Not a hand: a hand-sized sphere and box.
  const std::string sphere = InputErrorMessage([&] { RegisterScan(t, w, Sphere(80)); });
  EXPECT_NE(sphere.find("does not look like a hand"), std::string::npos) << sphere;
  const std::string box = InputErrorMessage([&] { RegisterScan(t, w, Box(Eigen::Vector3d(180, 90, 30), 40)); });
  EXPECT_NE(box.find("does not look like a hand"), std::string::npos) << box;
  // With allow_low_confidence the verdict is a flag instead of an error.
  RegistrationOptions lenient = QuickOptions();
  lenient.allow_low_confidence = true;
  EXPECT_TRUE(RegisterScan(t, w, Sphere(80), lenient).low_confidence);
}

TEST(Registration, SeveralComponents) {
  const auto& t = SharedTemplate();
  const auto& w = SharedWeights();
  const sim::Subject s = MakeSubject(51);
  auto with_blob = [&](const TriangleMesh& blob) {
    TriangleMesh m = s.scan;
    const int nv = m.NumVertices(), nf = m.NumFaces();
    m.V.conservativeResize(nv + blob.NumVertices(), 3);
    m.V.bottomRows(blob.NumVertices()) = blob.V.rowwise() + Eigen::RowVector3d(0, 0, 400);
    m.F.conservativeResize(nf + blob.NumFaces(), 3);
    m.F.bottomRows(blob.NumFaces()) = blob.F.array() + nv;
    return m;
  };
  // A small far blob (dust, a marker) is dropped with a warning; the hand registers.
  const RegistrationResult r = RegisterScan(t, w, with_blob(Sphere(5)), QuickOptions());
  EXPECT_EQ(r.scan_components, 2);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings[0].find("components"), std::string::npos);
  EXPECT_LT(Summarize(VertexErrors(r.registered.V, s.posed.V)).mean, kAnyCorrMean);
  // A second large object is ambiguous: an error naming it.
  TriangleMesh big = s.scan;
  const std::string m = InputErrorMessage([&] { RegisterScan(t, w, with_blob(big)); });
  EXPECT_NE(m.find("components"), std::string::npos) << m;
}

TEST(Registration, InitialMapHookIsRefinedByNicp) {
  const auto& t = SharedTemplate();
  const auto& w = SharedWeights();
  const sim::Subject s = MakeSubject(61);
  EXPECT_NE(InputErrorMessage([&] {
              RegistrationOptions o;
              o.method = RegistrationMethod::kSpherical;
              RegisterScan(t, w, s.scan, o);
            }).find("spherical"),
            std::string::npos);
  // A rough map: the ground truth displaced by a smooth 2 mm field along the surface.
  InitialCorrespondence initial;
  initial.V = s.posed.V;
  for (int i = 0; i < initial.V.rows(); ++i)
    initial.V.row(i) += 2.0 * Eigen::RowVector3d(std::sin(0.05 * s.posed.V(i, 1)), std::cos(0.05 * s.posed.V(i, 0)), 0);
  RegistrationOptions o;
  o.method = RegistrationMethod::kAuto;
  const RegistrationResult r = RegisterScan(t, w, s.scan, o, &initial);
  std::printf("from an initial map:");
  const Figures f = Measure(r, s.posed.V, s.joints);
  EXPECT_EQ(r.method, "spherical+nicp");
  EXPECT_LT(f.corr_mean, Summarize(VertexErrors(initial.V, s.posed.V)).mean);
  EXPECT_LT(f.surface_matched, kSurfaceMatched);
}

TEST(Registration, MethodNames) {
  EXPECT_EQ(ParseMethod("nicp"), RegistrationMethod::kNicp);
  EXPECT_EQ(ParseMethod("auto"), RegistrationMethod::kAuto);
  EXPECT_THROW(ParseMethod("wrap"), InputError);
  EXPECT_EQ(RegistrationOptionsForPreset("standard").pose.sweeps, RegistrationOptions{}.pose.sweeps);
  EXPECT_GT(RegistrationOptionsForPreset("wide").shape_prior_fit.first_pose.start_distance_mm,
            RegistrationOptions{}.shape_prior_fit.first_pose.start_distance_mm);
  EXPECT_THROW(RegistrationOptionsForPreset("flat"), InputError);
}

}  // namespace
}  // namespace hs::reg
