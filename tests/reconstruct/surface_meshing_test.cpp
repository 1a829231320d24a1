// PCL meshing of noisy oriented points with outliers and a gap.
#include "reconstruct/surface_meshing.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "reconstruct/mesh_repair.h"

namespace hs::reconstruct {
namespace {

// Points on a sphere (radius 40 mm) every ~0.4 mm, noise 0.05 mm, 0.5 % outliers,
// and no points in a cap of `gap_degrees` around +z.
PointCloud NoisySphere(double gap_degrees, unsigned seed = 5) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  const int n = 120000;
  PointCloud cloud;
  cloud.positions.resize(n, 3);
  cloud.normals.resize(n, 3);
  int k = 0;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d d(g(rng), g(rng), g(rng));
    d.normalize();
    if (std::acos(d.z()) < gap_degrees * M_PI / 180) continue;
    double r = 40 + 0.05 * g(rng);
    if (i % 200 == 0) r += 3 + 3 * std::abs(u(rng));  // outliers
    cloud.positions.row(k) = (r * d).transpose();
    cloud.normals.row(k) = d.transpose();
    ++k;
  }
  cloud.positions.conservativeResize(k, 3);
  cloud.normals.conservativeResize(k, 3);
  return cloud;
}

double MeanRadialError(const TriangleMesh& mesh) {
  double sum = 0;
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) sum += std::abs(mesh.V.row(i).norm() - 40);
  return sum / mesh.V.rows();
}

TEST(SurfaceMeshing, NoisySphereBecomesAWatertightGenusZeroMesh) {
  SurfaceMeshingReport report;
  const TriangleMesh mesh = MeshPointCloud(NoisySphere(0), {}, &report);
  std::cout << report.ToJson().dump() << "\n";
  EXPECT_TRUE(report.watertight);
  EXPECT_EQ(report.genus, 0);
  EXPECT_LT(report.after_radius, report.points_in);  // outliers went
  EXPECT_LT(MeanRadialError(mesh), 0.05);
  const Eigen::VectorXd edges = EdgeLengths(mesh);
  EXPECT_NEAR(edges.mean(), 1.0, 0.15);
}

TEST(SurfaceMeshing, GapIsClosedAndCutIsCapped) {
  SurfaceMeshingOptions options;
  options.cut = CutPlane{Eigen::Vector3d(0, -1, 0), 20};  // keep y >= -20
  SurfaceMeshingReport report;
  const TriangleMesh mesh = MeshPointCloud(NoisySphere(25), options, &report);
  std::cout << report.ToJson().dump() << "\n";
  EXPECT_TRUE(report.watertight);
  EXPECT_EQ(report.genus, 0);
  EXPECT_GT(report.cap_points, 1000);
  EXPECT_GT(mesh.V.col(1).minCoeff(), -20.3);
  EXPECT_LT(mesh.V.col(1).minCoeff(), -19.5);
  // The cap is flat: many vertices lie on the cut plane (Poisson's surface passes through the disc of points).
  int on_plane = 0;
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) on_plane += std::abs(mesh.V(i, 1) + 20) < 0.15;
  EXPECT_GT(on_plane, 500);
}

TEST(SurfaceMeshing, RejectsUnusableInput) {
  PointCloud few;
  few.positions = Vertices::Random(50, 3);
  few.normals = Vertices::Random(50, 3);
  EXPECT_THROW(MeshPointCloud(few), InputError);
  PointCloud no_normals = NoisySphere(0);
  no_normals.normals.resize(0, 3);
  EXPECT_THROW(MeshPointCloud(no_normals), InputError);
  SurfaceMeshingOptions bad;
  bad.max_poisson_depth = 20;
  EXPECT_THROW(MeshPointCloud(NoisySphere(0), bad), InputError);
}

TEST(MeshRepair, SpikesAreFlattened) {
  SurfaceMeshingOptions coarse;
  coarse.poisson_cell_mm = 1.0;
  coarse.target_edge_length = 2.0;
  TriangleMesh mesh = MeshPointCloud(NoisySphere(0), coarse);
  mesh.V.row(10) *= 1.2;  // an 8 mm spike
  EXPECT_GE(RemoveSpikes(mesh), 1);
  EXPECT_LT(std::abs(mesh.V.row(10).norm() - 40), 0.5);
}

}  // namespace
}  // namespace hs::reconstruct
