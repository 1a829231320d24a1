#include "register/spherical_correspondence.h"
#include "register/spherical_flow.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <numbers>
#include <numeric>
#include <random>

#include "core/error.h"
#include "core/surface_distance.h"
#include "model/hand_topology.h"
#include "sim/subject_generator.h"
#include "spherical_fixture.h"
#include "spherical_test_meshes.h"
#include "tests/core/test_meshes.h"

namespace hs::registration {
namespace {

double AngleDegrees(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return std::acos(std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / std::numbers::pi;
}

TEST(SuperFibonacciRotations, CoverSO3) {
  const auto q = SuperFibonacciRotations(5000);
  ASSERT_EQ(q.size(), 5000u);
  for (const auto& r : q) EXPECT_NEAR(r.norm(), 1.0, 1e-12);
  // Every rotation of a random set has a grid rotation within the grid's spacing (about 15 degrees).
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g;
  double worst = 0;
  for (int k = 0; k < 50; ++k) {
    const Eigen::Quaterniond probe = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
    double nearest = 180;
    for (const auto& r : q) nearest = std::min(nearest, AngleDegrees(r.toRotationMatrix(), probe.toRotationMatrix()));
    worst = std::max(worst, nearest);
  }
  EXPECT_LT(worst, 15.0);
}

// Optical flow on the sphere on its own: the scan's sphere is an icosphere with smooth signals;
// the template's points are the same points moved by a smooth warp (a rotation growing with
// height), carrying the signals of where they belong. The flow must bring them back.
TEST(SphericalFlow, UndoesASmoothWarpWithoutInvertingTriangles) {
  const TriangleMesh mesh = test::Icosphere(1.0, 4);
  const Vertices& truth = mesh.V;
  Eigen::MatrixXd signals(truth.rows(), 3);
  for (int i = 0; i < truth.rows(); ++i) {
    const Eigen::Vector3d x = truth.row(i).transpose();
    signals.row(i) << std::sin(2 * x.x()) + x.z(), std::cos(3 * x.y()) * x.x(), x.x() * x.y() + 0.5 * x.z() * x.z();
  }
  Vertices warped(truth.rows(), 3);
  for (int i = 0; i < truth.rows(); ++i) {
    const Eigen::Vector3d x = truth.row(i).transpose();
    warped.row(i) = (Eigen::AngleAxisd(0.12 * (1 + x.z()), Eigen::Vector3d::UnitZ()) * x).transpose();
  }
  auto mean_angle = [&](const Vertices& Q) {
    double sum = 0;
    for (int i = 0; i < Q.rows(); ++i) sum += std::acos(std::clamp(Q.row(i).dot(truth.row(i)), -1.0, 1.0));
    return sum / Q.rows();
  };
  const SphericalFlowResult r = RefineBySphericalFlow(warped, mesh.F, signals, mesh.V, mesh.F, signals);
  std::printf("flow: mean angle %.4f -> %.4f rad, misfit %.5f -> %.5f, %d steps\n", mean_angle(warped),
              mean_angle(r.sphere), r.initial_misfit, r.final_misfit, r.iterations);
  EXPECT_LT(r.final_misfit, 0.2 * r.initial_misfit);
  EXPECT_LT(mean_angle(r.sphere), 0.25 * mean_angle(warped));
  EXPECT_EQ(r.flipped_faces_before, 0);
  EXPECT_EQ(r.flipped_faces, 0);
  EXPECT_EQ(CountFlippedFaces(r.sphere, mesh.F), 0);
  EXPECT_LT((r.sphere.rowwise().norm().array() - 1.0).abs().maxCoeff(), 1e-12);
}

TEST(SphericalCorrespondence, RotatedTemplateRecoversTheRotation) {
  const TriangleMesh& tpl = sim::testing::SharedTemplate().mesh;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  TriangleMesh scan = tpl;
  scan.V = (tpl.V * R.transpose()).rowwise() + Eigen::RowVector3d(10, -20, 30);
  const SphericalCorrespondenceResult r = ComputeSphericalCorrespondence(tpl, testing::TemplateSphere(), scan);
  // Every stage is rotation-equivariant, so the sphere rotation is the rigid one; the search
  // finds it to within the signal raster's resolution (measured 0.25 degrees).
  EXPECT_LT(AngleDegrees(r.scan_sphere_from_template_sphere, R), 2.0);
  EXPECT_GT(r.correlation, 0.95);
  const Eigen::VectorXd err = VertexErrors(r.vertices, scan.V);
  const DistanceStats e = Summarize(err);
  std::printf("rotated template: rotation error %.2f deg, mean %.2f mm, p95 %.2f mm\n",
              AngleDegrees(r.scan_sphere_from_template_sphere, R), e.mean, e.p95);
  // With the fingers holding their share of the sphere and the optical flow after the
  // rotation, the copy is matched to within a fraction of a millimetre (measured mean 0.02 mm,
  // p95 0.07 mm; 4.2 / 24.4 mm before, when fingertips held 1e-6 of the sphere).
  EXPECT_LT(e.mean, 0.3) << "p95 " << e.p95 << " max " << e.max;
  EXPECT_LT(e.p95, 1.0);
  EXPECT_EQ(r.confidence.size(), tpl.NumVertices());
  EXPECT_GE(r.confidence.minCoeff(), 0.0);
  EXPECT_LE(r.confidence.maxCoeff(), 1.0);
}

// The spherical map of a scan-like mesh of a simulated hand (own topology, noise) on its own,
// without NICP: millimetres off everywhere (palm 2.37, all 2.62 mm measured)
// (docs/REGISTRATION_SPHERICAL.md).
TEST(SphericalCorrespondence, SimulatedSubjectStandardPreset) {
  const model::HandTemplate& tpl = sim::testing::SharedTemplate();
  const sim::SubjectGenerator generator(tpl, testing::ScanlessSubjectOptions());
  const sim::Subject subject = generator.Generate(7, 0);
  const TriangleMesh scan = testing::ScanLikeMesh(subject);
  ASSERT_TRUE(IsWatertight(scan));
  const SphericalCorrespondenceResult r = ComputeSphericalCorrespondence(tpl.mesh, testing::TemplateSphere(), scan);
  ASSERT_EQ(r.vertices.rows(), tpl.mesh.NumVertices());
  const Eigen::VectorXd err = VertexErrors(r.vertices, subject.posed.V);
  const DistanceStats all = Summarize(err);
  std::vector<double> palm;
  for (int i = 0; i < tpl.mesh.NumVertices(); ++i)
    if (tpl.mesh.labels[i] == model::kPalm) palm.push_back(err(i));
  const DistanceStats palm_stats = Summarize(Eigen::Map<Eigen::VectorXd>(palm.data(), palm.size()));
  std::printf("standard subject: palm mean %.2f mm, all mean %.2f mm, p95 %.2f mm\n", palm_stats.mean, all.mean,
              all.p95);
  RecordProperty("mean_mm", std::to_string(all.mean));
  RecordProperty("p95_mm", std::to_string(all.p95));
  // The map of the rotation alone (before the optical flow), for comparison.
  const SurfaceQuery scan_sphere(TriangleMesh{r.scan_parameterization.sphere, scan.F, {}, {}, {}});
  Vertices rotation_only(tpl.mesh.NumVertices(), 3);
  for (int i = 0; i < tpl.mesh.NumVertices(); ++i) {
    const SurfaceQuery::Hit h =
        scan_sphere.Closest(r.scan_sphere_from_template_sphere * testing::TemplateSphere().sphere.row(i).transpose());
    rotation_only.row(i).setZero();
    for (int k = 0; k < 3; ++k) rotation_only.row(i) += h.barycentric(k) * scan.V.row(scan.F(h.face, k));
  }
  const DistanceStats before_flow = Summarize(VertexErrors(rotation_only, subject.posed.V));
  std::printf("standard subject: rotation only mean %.2f mm, p95 %.2f mm\n", before_flow.mean, before_flow.p95);
  RecordProperty("rotation_only_mean_mm", std::to_string(before_flow.mean));
  // Measured (subject 0): rotation only mean 3.66 mm, p95 8.06 mm; after the flow palm 2.37 mm,
  // all 2.62 mm, p95 4.77 mm (before the log-density authalic flow and the optical flow: palm
  // 5.3, all 13.0, p95 45). Regression bounds, still above the target (mean < 1 mm,
  // p95 < 2.5 mm).
  EXPECT_LT(before_flow.mean, 5.0) << "p95 " << before_flow.p95;
  EXPECT_LT(palm_stats.mean, 3.0) << "all: mean " << all.mean << " p95 " << all.p95;
  EXPECT_LT(all.mean, 3.5) << "p95 " << all.p95;
  EXPECT_LT(all.p95, 6.5);
  // The optical flow reduces the signal misfit and the error, and keeps the map bijective.
  EXPECT_LT(r.flow.final_misfit, 0.5 * r.flow.initial_misfit);
  EXPECT_LT(all.mean, 0.85 * before_flow.mean);
  EXPECT_LT(all.p95, 0.8 * before_flow.p95);
  EXPECT_EQ(r.flow.flipped_faces, 0);
  // The scan's authalic map: no inverted face, mean |log2| under 1 (measured 0.76).
  EXPECT_EQ(r.scan_parameterization.flipped_faces, 0);
  EXPECT_LT(r.scan_parameterization.distortion.mean_abs_log2, 1.0);
  // Every output point lies on the scan.
  EXPECT_LT(SurfaceQuery(scan).Distances(r.vertices).maxCoeff(), 1e-6);
  // The confidence (signal agreement times stretch) ranked the errors of the rotation alone
  // (the more confident half had 4.5 to 6 times lower mean error); after the optical flow the
  // signals agree nearly everywhere and it no longer does (measured 2.64 vs 2.60 mm; the
  // disagreement before the flow, the stretch alone or the signals' gradient conditioning did
  // not rank them either). Only its range is checked.
  EXPECT_TRUE(r.confidence.allFinite());
  EXPECT_GE(r.confidence.minCoeff(), 0.0);
  EXPECT_LE(r.confidence.maxCoeff(), 1.0);
  EXPECT_GT(r.rotation_seconds, 0.0);
  EXPECT_GT(r.flow_seconds, 0.0);
  EXPECT_GT(r.scan_parameterization.flow_seconds, 0.0);
}

TEST(SphericalCorrespondence, BadScanIsAnInputErrorNamingTheScan) {
  const TriangleMesh& tpl = sim::testing::SharedTemplate().mesh;
  const TriangleMesh torus = test::Torus(40, 10, 32, 16);
  try {
    ComputeSphericalCorrespondence(tpl, testing::TemplateSphere(), torus);
    ADD_FAILURE() << "no error for a genus-1 scan";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("scan: genus 1"), std::string::npos) << e.what();
  }
  TriangleMesh open = tpl;
  open.F.conservativeResize(open.F.rows() - 3, 3);
  try {
    ComputeSphericalCorrespondence(tpl, testing::TemplateSphere(), open);
    ADD_FAILURE() << "no error for an open scan";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("scan: not watertight"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ComputeSphericalCorrespondence(tpl, testing::TemplateSphere(), TriangleMesh{}), InputError);
}

}  // namespace
}  // namespace hs::registration
