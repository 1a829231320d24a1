#include "register/spherical_correspondence.h"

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
  // Even here fingertips are off: they hold about 1e-6 of the sphere, so a rotation error of
  // a quarter of a degree moves them by centimetres (measured mean 4.2 mm, p95 24.4 mm).
  // Regression bound.
  EXPECT_LT(e.mean, 12.0) << "p95 " << e.p95 << " max " << e.max;
  EXPECT_EQ(r.confidence.size(), tpl.NumVertices());
  EXPECT_GE(r.confidence.minCoeff(), 0.0);
  EXPECT_LE(r.confidence.maxCoeff(), 1.0);
}

// The spherical map of a scan-like mesh of a simulated hand (own topology, noise) on its own,
// without refinement: right on the palm, wrong on many finger vertices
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
  // A wrong rotation puts the palm tens of millimetres off (measured: palm 5.3 mm, all 13.0 mm,
  // p95 45 mm). Regression bounds, far from the target (mean < 1 mm, p95 < 2.5 mm).
  EXPECT_LT(palm_stats.mean, 8.0) << "all: mean " << all.mean << " p95 " << all.p95;
  EXPECT_LT(all.mean, 20.0) << "p95 " << all.p95;
  // Every output point lies on the scan.
  EXPECT_LT(SurfaceQuery(scan).Distances(r.vertices).maxCoeff(), 1e-6);
  // Confidence ranks errors: the more confident half is the more accurate.
  std::vector<int> order(err.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return r.confidence(a) > r.confidence(b); });
  double top = 0, bottom = 0;
  const size_t half = order.size() / 2;
  for (size_t i = 0; i < order.size(); ++i) (i < half ? top : bottom) += err(order[i]);
  EXPECT_LT(top / half, 0.5 * bottom / (order.size() - half));
  EXPECT_GT(r.rotation_seconds, 0.0);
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
