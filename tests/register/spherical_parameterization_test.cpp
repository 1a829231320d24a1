#include "register/spherical_parameterization.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <numbers>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "model/laplacian.h"
#include "spherical_fixture.h"
#include "tests/core/test_meshes.h"

namespace hs::registration {
namespace {

double MaxRadiusError(const Vertices& X) { return (X.rowwise().norm().array() - 1.0).abs().maxCoeff(); }

// |centre of mass of the surface's area carried to the sphere|, measured here independently.
double AreaCentroidNorm(const TriangleMesh& mesh, const Vertices& sphere) {
  const Eigen::VectorXd m = model::LumpedMass(mesh.V, mesh.F, model::MassType::kBarycentric);
  return ((m.transpose() * sphere) / m.sum()).norm();
}

std::string ErrorOf(const TriangleMesh& mesh) {
  try {
    ComputeSphericalParameterization(mesh, {}, "scan 7");
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(SphericalParameterization, SphereMapsToItselfUpToRotation) {
  const TriangleMesh sphere = test::Icosphere(40.0, 4, Eigen::Vector3d(3, -2, 5));
  const SphericalParameterization p = ComputeSphericalParameterization(sphere);
  EXPECT_LT(MaxRadiusError(p.sphere), 1e-12);
  EXPECT_EQ(p.flipped_faces, 0);
  EXPECT_LT(p.conformal_centroid_norm, 1e-6);
  EXPECT_LT(AreaCentroidNorm(sphere, p.sphere), 1e-3);
  EXPECT_LT(p.distortion.mean_abs_log2, 0.02);
  // The flow of a round sphere does not move it: sphere point = direction from the centre.
  const Vertices directions = (sphere.V.rowwise() - Eigen::RowVector3d(3, -2, 5)) / 40.0;
  EXPECT_LT((p.sphere - directions).rowwise().norm().maxCoeff(), 1e-3);
  ASSERT_EQ(p.signals.cols(), 3);
  EXPECT_TRUE(p.signals.allFinite());
}

TEST(SphericalParameterization, EllipsoidIsCentredAndTheAuthalicStepReducesAreaDistortion) {
  TriangleMesh ellipsoid = test::Icosphere(1.0, 4);
  ellipsoid.V.col(0) *= 60.0;
  ellipsoid.V.col(1) *= 25.0;
  ellipsoid.V.col(2) *= 12.0;
  // Off-centre: the bulge at +x makes the conformal map uneven before centring.
  for (int i = 0; i < ellipsoid.NumVertices(); ++i)
    if (ellipsoid.V(i, 0) > 0) ellipsoid.V(i, 0) *= 1.6;
  const SphericalParameterization p = ComputeSphericalParameterization(ellipsoid);
  std::printf("ellipsoid: mean |log2| %.3f -> %.3f, centroid %.4f\n", p.conformal_distortion.mean_abs_log2,
              p.distortion.mean_abs_log2, p.centroid_norm);
  EXPECT_LT(MaxRadiusError(p.sphere), 1e-12);
  EXPECT_EQ(p.conformal_flipped_faces, 0);
  EXPECT_EQ(p.flipped_faces, 0);
  EXPECT_LT(p.conformal_centroid_norm, 1e-6);
  // Re-centred after the authalic flow (measured below 1e-4).
  EXPECT_LT(AreaCentroidNorm(ellipsoid, p.sphere), 1e-3);
  EXPECT_NEAR(AreaCentroidNorm(ellipsoid, p.sphere), p.centroid_norm, 1e-9);
  EXPECT_GT(p.conformal_distortion.mean_abs_log2, 1.0);  // an elongated shape is far from authalic when conformal
  // Measured: mean |log2 area ratio| 2.95 -> 0.30 (1.70 with the earlier capped-step flow).
  EXPECT_LT(p.distortion.mean_abs_log2, 0.5);
  EXPECT_GT(p.distortion.fraction_within_2x, p.conformal_distortion.fraction_within_2x);
}

TEST(SphericalParameterization, TemplateHand) {
  const TriangleMesh& mesh = sim::testing::SharedTemplate().mesh;
  const SphericalParameterization& p = testing::TemplateSphere();
  ASSERT_EQ(p.sphere.rows(), mesh.NumVertices());
  EXPECT_LT(MaxRadiusError(p.sphere), 1e-12);
  EXPECT_LT(p.flow_radial_deviation, SphericalParameterizationOptions().flow_tolerance);
  EXPECT_LT(p.conformal_centroid_norm, 1e-6);
  EXPECT_NEAR(AreaCentroidNorm(mesh, p.sphere), p.centroid_norm, 1e-9);
  // Re-centred after the authalic flow (measured 4e-7; the untangling of the few triangles
  // the Moebius map inverts moves it off 1e-7).
  EXPECT_LT(p.centroid_norm, 1e-4);
  // Measured: 1 inverted face after the flow, none after the authalic evolution.
  EXPECT_LE(p.conformal_flipped_faces, 5);
  EXPECT_EQ(p.flipped_faces, 0);
  EXPECT_EQ(p.flipped_faces, CountFlippedFaces(p.sphere, mesh.F));
  // The conformal map shrinks the fingertips by many orders of magnitude (p95 |log2| 21); the
  // authalic evolution brings the mean |log2| well under 1 (measured 6.15 -> 0.82, p95 2.89).
  EXPECT_GT(p.conformal_distortion.p95_abs_log2, 10.0);
  EXPECT_LT(p.distortion.mean_abs_log2, 1.0);
  EXPECT_LT(p.distortion.p95_abs_log2, 3.5);
  EXPECT_GT(p.distortion.fraction_within_2x, 0.7);
  EXPECT_NEAR(p.distortion.mean_abs_log2, MeasureAreaDistortion(mesh.V, p.sphere, mesh.F).mean_abs_log2, 1e-9);
  ASSERT_EQ(p.signals.rows(), mesh.NumVertices());
  EXPECT_TRUE(p.signals.allFinite());
}

TEST(SphericalParameterization, MoebiusTranslationIsInvertedByTheOpposite) {
  const Vertices X = test::Icosphere(1.0, 2).V;
  const Eigen::Vector3d c(0.3, -0.2, 0.4);
  const Vertices Y = MoebiusTranslate(X, c);
  EXPECT_LT(MaxRadiusError(Y), 1e-12);
  EXPECT_GT((Y - X).rowwise().norm().maxCoeff(), 0.1);
  EXPECT_LT((MoebiusTranslate(Y, -c) - X).rowwise().norm().maxCoeff(), 1e-12);
}

TEST(SphericalParameterization, BadInputIsAnInputErrorNamingTheProblem) {
  EXPECT_NE(ErrorOf(TriangleMesh{}).find("scan 7: empty mesh"), std::string::npos) << ErrorOf(TriangleMesh{});

  TriangleMesh open = test::Icosphere(10, 2);
  open.F.conservativeResize(open.F.rows() - 1, 3);
  EXPECT_NE(ErrorOf(open).find("scan 7: not watertight"), std::string::npos) << ErrorOf(open);

  const TriangleMesh torus = test::Torus(20, 6, 24, 12);  // a handle, like fused fingers
  EXPECT_NE(ErrorOf(torus).find("scan 7: genus 1"), std::string::npos) << ErrorOf(torus);

  const TriangleMesh two = test::Join(test::Icosphere(10, 1), test::Icosphere(10, 1, Eigen::Vector3d(50, 0, 0)));
  EXPECT_NE(ErrorOf(two).find("scan 7: 2 connected components"), std::string::npos) << ErrorOf(two);

  TriangleMesh stray = test::Icosphere(10, 2);
  stray.V.conservativeResize(stray.V.rows() + 1, 3);
  stray.V.row(stray.V.rows() - 1) << 0, 0, 100;
  EXPECT_NE(ErrorOf(stray).find("belong to no face"), std::string::npos) << ErrorOf(stray);

  TriangleMesh nan = test::Icosphere(10, 2);
  nan.V(3, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(ErrorOf(nan).find("non-finite"), std::string::npos) << ErrorOf(nan);

  TriangleMesh bad_index = test::Icosphere(10, 2);
  bad_index.F(0, 0) = 100000;
  EXPECT_NE(ErrorOf(bad_index).find("names vertex 100000"), std::string::npos) << ErrorOf(bad_index);
}

}  // namespace
}  // namespace hs::registration
