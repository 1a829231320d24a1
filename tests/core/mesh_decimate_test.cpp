#include "core/mesh_decimate.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/surface_distance.h"
#include "tests/core/test_meshes.h"

namespace hs {
namespace {

// A heat map along z: red at the top, blue at the bottom of a sphere of radius 50 at the origin.
Eigen::Vector3d HeatColour(const Eigen::Vector3d& p) {
  const double t = std::clamp((p.z() + 50.0) / 100.0, 0.0, 1.0);
  return {255.0 * t, 0.0, 255.0 * (1.0 - t)};
}

TEST(MeshDecimate, ASphereKeepsItsShapeAndItsColoursNearTheFaceCountAsked) {
  TriangleMesh sphere = test::Icosphere(50, 5);  // 20 480 faces
  sphere.colors.resize(sphere.NumVertices(), 3);
  for (int v = 0; v < sphere.NumVertices(); ++v)
    sphere.colors.row(v) = HeatColour(sphere.V.row(v).transpose()).array().round().cast<std::uint8_t>().transpose();
  const DecimateResult r = DecimateMesh(sphere, {.target_faces = 2000});
  EXPECT_TRUE(r.decimated);
  EXPECT_EQ(r.original_faces, 20480);
  EXPECT_LE(r.mesh.NumFaces(), 2000);
  EXPECT_GE(r.mesh.NumFaces(), 1990);
  const SurfaceDistanceReport d = CompareSurfaces(r.mesh, sphere);
  EXPECT_LT(d.hausdorff, 0.5) << "mm";  // the sagitta of 6 mm edges on a 50 mm sphere is 0.09 mm
  ASSERT_TRUE(r.mesh.HasColors());
  double worst = 0;
  for (int v = 0; v < r.mesh.NumVertices(); ++v)
    worst = std::max(worst, (r.mesh.colors.row(v).cast<double>().transpose() - HeatColour(r.mesh.V.row(v).transpose()))
                                .cwiseAbs().maxCoeff());
  EXPECT_LE(worst, 4.0) << "colour levels off the heat map at a vertex's place";
}

// Mean over the original's vertices of the largest channel difference between the
// original's colour and the colour shown at the closest point of `decimated`.
double MeanColourError(const TriangleMesh& decimated, const TriangleMesh& original) {
  const SurfaceQuery q(decimated);
  double sum = 0;
  for (int v = 0; v < original.NumVertices(); ++v) {
    const SurfaceQuery::Hit hit = q.Closest(original.V.row(v).transpose());
    Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) rgb += hit.barycentric[k] * decimated.colors.row(decimated.F(hit.face, k)).cast<double>().transpose();
    sum += (rgb - original.colors.row(v).cast<double>().transpose()).cwiseAbs().maxCoeff();
  }
  return sum / original.NumVertices();
}

TEST(MeshDecimate, TrianglesStaySmallWhereTheColourChanges) {
  // A flat 60 x 60 mm sheet, red up to x = 26 mm, blue from x = 34 mm, a ramp between: geometry
  // alone gives no reason to keep triangles small there, and big ones across it show purple.
  TriangleMesh sheet = test::Grid(60, 60, 1.0);
  sheet.colors.resize(sheet.NumVertices(), 3);
  for (int v = 0; v < sheet.NumVertices(); ++v) {
    const double t = std::clamp((sheet.V(v, 0) - 26.0) / 8.0, 0.0, 1.0);
    sheet.colors.row(v) << static_cast<std::uint8_t>(std::lround(255 * (1 - t))), 0, static_cast<std::uint8_t>(std::lround(255 * t));
  }
  const DecimateResult geometry_only = DecimateMesh(sheet, {.target_faces = 600, .colour_weight = 0});
  const DecimateResult colour_aware = DecimateMesh(sheet, {.target_faces = 600});
  EXPECT_LE(colour_aware.mesh.NumFaces(), 600);
  EXPECT_GE(colour_aware.mesh.NumFaces(), 590);
  EXPECT_LT(CompareSurfaces(colour_aware.mesh, sheet).hausdorff, 0.01) << "mm: the sheet stays flat";
  const double aware = MeanColourError(colour_aware.mesh, sheet), blind = MeanColourError(geometry_only.mesh, sheet);
  EXPECT_LT(aware, 0.5 * blind) << "colour-aware " << aware << ", geometry alone " << blind << " levels";
  EXPECT_THROW(DecimateMesh(sheet, {.target_faces = 600, .colour_weight = -1}), InputError);
}

TEST(MeshDecimate, AnOpenSurfaceStaysCloseAndSmallMeshesComeBackUnchanged) {
  // A torus cut open along one ring: a surface with two border loops.
  TriangleMesh torus = test::Torus(40, 10, 120, 40);
  TriangleMesh open = torus;
  open.F = torus.F.bottomRows(torus.NumFaces() - 2 * 40);
  const DecimateResult r = DecimateMesh(open, {.target_faces = 1500});
  EXPECT_LE(r.mesh.NumFaces(), 1500);
  EXPECT_GE(r.mesh.NumFaces(), 1400);
  EXPECT_LT(CompareSurfaces(r.mesh, open).hausdorff, 1.5) << "mm";
  EXPECT_FALSE(r.mesh.HasColors());

  const TriangleMesh cube = test::Cube(10);
  const DecimateResult same = DecimateMesh(cube, {.target_faces = 12});
  EXPECT_FALSE(same.decimated);
  EXPECT_EQ(same.mesh.NumFaces(), 12);
  EXPECT_TRUE(same.mesh.V.isApprox(cube.V));

  EXPECT_THROW(DecimateMesh(cube, {.target_faces = 3}), InputError);
  EXPECT_THROW(DecimateMesh(TriangleMesh{}, {.target_faces = 100}), InputError);
}

}  // namespace
}  // namespace hs
