// PCL meshing of noisy oriented points with outliers and a gap.
#include "reconstruct/surface_meshing.h"

#include <gtest/gtest.h>

#include <chrono>
#include <random>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "reconstruct/mesh_repair.h"
#include "sim/isosurface.h"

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

double Capsule(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius) {
  const Eigen::Vector3d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - a - t * ab).norm() - radius;
}

// Two fingers (capsules, radius 8 mm, 24 mm apart) on a palm, joined by
// `bridges` thin bridges of radius 1.5 mm (tissue between touching fingers):
// genus = bridges.
TriangleMesh BridgedFingers(int bridges) {
  const auto field = [bridges](const Eigen::Vector3d& p) {
    double d = Capsule(p, {-12, 0, 0}, {-12, 60, 0}, 8);
    d = std::min(d, Capsule(p, {12, 0, 0}, {12, 60, 0}, 8));
    d = std::min(d, Capsule(p, {-14, -8, 0}, {14, -8, 0}, 12));  // the palm
    for (int i = 0; i < bridges; ++i) {
      const double y = 25 + 20 * i;
      d = std::min(d, Capsule(p, {-12, y, 0}, {12, y, 0}, 1.5));
    }
    return d;
  };
  return sim::ExtractIsosurface(field, sim::IsoGrid::Uniform(Eigen::AlignedBox3d(Eigen::Vector3d(-32, -25, -15),
                                                                                 Eigen::Vector3d(32, 72, 15)), 0.7));
}

TEST(MeshRepair, TorusIsCutAcrossItsTube) {
  const auto torus = [](const Eigen::Vector3d& p) {
    return Eigen::Vector2d(Eigen::Vector2d(p.x(), p.y()).norm() - 30, p.z()).norm() - 10;
  };
  TriangleMesh mesh = sim::ExtractIsosurface(
      torus, sim::IsoGrid::Uniform(Eigen::AlignedBox3d(Eigen::Vector3d(-42, -42, -12), Eigen::Vector3d(42, 42, 12)), 1.0));
  ASSERT_EQ(AnalyzeTopology(mesh).genus, 1);
  const HandleRemovalReport report = RemoveHandles(mesh);
  EXPECT_EQ(report.genus_before, 1);
  EXPECT_EQ(report.genus_after, 0);
  EXPECT_TRUE(IsWatertight(mesh));
  ASSERT_EQ(report.loop_lengths_mm.size(), 1u);
  // The shortest non-separating loop goes round the tube (2 pi 10 mm); the other
  // generator goes round the hole (at least 2 pi 20 mm).
  EXPECT_NEAR(report.loop_lengths_mm[0], 2 * M_PI * 10, 0.1 * 2 * M_PI * 10);
}

TEST(MeshRepair, BridgesBetweenFingersAreCutAndNothingElseChanges) {
  const TriangleMesh original = BridgedFingers(2);
  ASSERT_EQ(AnalyzeTopology(original).genus, 2);
  TriangleMesh mesh = original;
  const auto start = std::chrono::steady_clock::now();
  const HandleRemovalReport report = RemoveHandles(mesh);
  std::cout << original.V.rows() << " vertices, handles cut in "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() << " s, loops (mm):";
  for (double length : report.loop_lengths_mm) std::cout << " " << length;
  std::cout << "\n";
  EXPECT_EQ(report.genus_after, 0);
  EXPECT_TRUE(IsWatertight(mesh));
  ASSERT_EQ(report.loop_lengths_mm.size(), 2u);
  for (double length : report.loop_lengths_mm) EXPECT_LT(length, 2 * M_PI * 1.5 * 1.5) << "not the bridge's girth";
  // Every vertex that moved or is new lies on a bridge (|x| < 12 mm: between the fingers' axes).
  int far_changes = 0;
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) {
    const bool old = i < original.V.rows() && (mesh.V.row(i) - original.V.row(i)).norm() < 1e-9;
    if (!old && std::abs(mesh.V(i, 0)) > 12) ++far_changes;
  }
  EXPECT_EQ(far_changes, 0);
  EXPECT_NEAR(SurfaceArea(mesh), SurfaceArea(original), 0.02 * SurfaceArea(original));
}

TEST(MeshRepair, HandlesAreLeftAloneOnAnOpenMesh) {
  TriangleMesh mesh = BridgedFingers(1);
  mesh.F.conservativeResize(mesh.F.rows() - 1, 3);  // a hole
  const Faces before = mesh.F;
  const HandleRemovalReport report = RemoveHandles(mesh);
  EXPECT_EQ(report.genus_before, -1);
  EXPECT_FALSE(report.ok());
  EXPECT_TRUE(mesh.F == before);
}

TEST(SurfaceMeshing, TouchingFingersGiveAGenusZeroScanThatSaysSo) {
  const TriangleMesh truth = BridgedFingers(1);
  PointCloud points;
  points.positions = truth.V;
  points.normals = VertexNormals(truth);
  SurfaceMeshingReport report;
  const TriangleMesh mesh = MeshPointCloud(points, {}, &report);
  std::cout << report.ToJson().dump() << "\n";
  EXPECT_TRUE(report.watertight);
  EXPECT_EQ(report.genus, 0);
  ASSERT_EQ(report.handle_loops_mm.size(), 1u);
  EXPECT_LT(report.handle_loops_mm[0], 15.0);
  const std::string warnings = nlohmann::json(report.warnings).dump();
  EXPECT_NE(warnings.find("cut 1 handle(s)"), std::string::npos) << warnings;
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
