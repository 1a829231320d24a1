#pragma once
// Point-to-surface distances between meshes: the measures every stage reports.
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/mesh.h"

namespace hs {

// Nearest points on a fixed triangle mesh (CGAL's AABB tree over its faces), for
// repeated queries (build once, query many). Queries are const and thread-safe.
// A surface without faces is an InputError; face indices out of range or non-finite
// coordinates (here or in query points) are HS_CHECK failures. Degenerate faces are fine.
class SurfaceQuery {
 public:
  explicit SurfaceQuery(const TriangleMesh& surface);
  ~SurfaceQuery();
  SurfaceQuery(SurfaceQuery&&) noexcept;
  SurfaceQuery& operator=(SurfaceQuery&&) noexcept;

  struct Hit {
    Eigen::Vector3d point;   // closest point on the surface
    int face = -1;           // index of the face it lies on
    double distance = 0.0;   // unsigned, mm
    // Weights of the face's corners F(face, 0..2) that give `point` (sum 1, each in [0, 1]
    // up to rounding): for carrying per-vertex data (labels, skinning weights) across.
    Eigen::Vector3d barycentric = Eigen::Vector3d(1, 0, 0);
  };
  Hit Closest(const Eigen::Vector3d& p) const;
  // Unsigned distances of every row of P (#P x 3); uses all cores.
  Eigen::VectorXd Distances(const Vertices& P) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct DistanceStats {
  double mean = 0, rms = 0, max = 0, p95 = 0;  // mm
  int count = 0;                               // how many distances; all zero when 0
};
// p95 is interpolated linearly between order statistics (numpy's default percentile).
DistanceStats Summarize(const Eigen::VectorXd& distances);
// The order statistic nearest the q-quantile of `values` (0 <= q <= 1); 0 when there are none.
double Quantile(std::vector<double> values, double q);

struct SurfaceDistanceReport {
  DistanceStats a_to_b;  // vertices of a to the surface of b
  DistanceStats b_to_a;
  double hausdorff = 0;  // max of both maxima, mm
  Eigen::VectorXd a_to_b_per_vertex;  // #V(a)
  Eigen::VectorXd b_to_a_per_vertex;  // #V(b)
};
// Every vertex counts, including unreferenced ones. Both meshes need faces.
SurfaceDistanceReport CompareSurfaces(const TriangleMesh& a, const TriangleMesh& b);

// For stage reports: the statistics only, not the per-vertex maps (mm).
nlohmann::json ToJson(const DistanceStats& stats);
nlohmann::json ToJson(const SurfaceDistanceReport& report);

// Per-vertex Euclidean error between two meshes of the same topology (#V rows each).
Eigen::VectorXd VertexErrors(const Vertices& a, const Vertices& b);

}  // namespace hs
