#pragma once
// Fused stereo points to a clean, closed surface, with PCL: outlier removal
// (statistical, then radius), an optional cut (the wrist: the points beyond it
// go and a flat disc of points closes the section), Poisson reconstruction,
// trimming of surface the points do not support, the largest component, hole
// filling, handle removal (genus zero), spike removal and isotropic remeshing to
// a uniform density. The result is checked to be watertight and of genus zero.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace hs::reconstruct {

// Points with n . x > offset are cut away (n unit, pointing away from what is kept).
struct CutPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitY();
  double offset = 0;
};

struct SurfaceMeshingOptions {
  int statistical_neighbours = 16;    // statistical outlier removal: k nearest...
  double statistical_std_ratio = 2.5; // ...points farther than mean + ratio * sd are dropped
  double radius_mm = 1.5;             // radius outlier removal: at least...
  int radius_min_neighbours = 5;      // ...this many points within radius_mm
  // Finest Poisson octree cell; sets the depth from the cloud's extent. 1 mm (depth 8 for a
  // hand with forearm) is as accurate as 0.5 mm (depth 9) and a third of the time (RECONSTRUCTION.md).
  double poisson_cell_mm = 1.0;
  int max_poisson_depth = 11;
  double trim_distance_mm = 1.5;      // faces with a vertex farther than this from every point are dropped
  std::optional<CutPlane> cut;        // e.g. the wrist plane; the cut is capped flat
  double spike_factor = 2.5;          // see RemoveSpikes
  double target_edge_length = 1.0;    // mm, isotropic remeshing (<= 0: no remeshing)
  void Check() const;
};

struct SurfaceMeshingReport {
  int points_in = 0, after_statistical = 0, after_radius = 0, cap_points = 0;
  int poisson_depth = 0, poisson_vertices = 0, trimmed_faces = 0, components_dropped_faces = 0, holes_filled = 0, spikes = 0;
  std::vector<double> handle_loops_mm;  // handles cut to make the surface genus zero (RemoveHandles)
  int vertices = 0, faces = 0;
  bool watertight = false;
  int genus = -1;
  std::vector<std::pair<std::string, double>> seconds;  // per stage
  std::vector<std::string> warnings;
  nlohmann::json ToJson() const;
};

// InputError when there are too few points (< 100) or no normals.
TriangleMesh MeshPointCloud(const PointCloud& points, const SurfaceMeshingOptions& options = {},
                            SurfaceMeshingReport* report = nullptr);

}  // namespace hs::reconstruct
