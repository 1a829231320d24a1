#pragma once
// Where to cut the forearm off a reconstructed hand. The rig knows from which
// side the arm enters; along that direction the cross-section narrows from the
// forearm to the wrist and widens again at the palm. The cut is placed
// `forearm_keep_mm` proximal of the narrowest section (the registration trims
// the rest against the template's own wrist plane).
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "core/mesh.h"
#include "reconstruct/surface_meshing.h"

namespace hs::reconstruct {

struct WristCutOptions {
  Eigen::Vector3d arm_direction = -Eigen::Vector3d::UnitY();  // rig frame: from the hand towards the elbow
  double slice_mm = 3.0;          // thickness of the cross-sections
  double forearm_keep_mm = 15.0;  // forearm kept proximal of the wrist
  double min_widening = 1.15;     // the palm must be this much wider than the wrist for a wrist to be found
  void Check() const;
};

struct WristCutResult {
  CutPlane plane;                     // cut: points with n . x > offset go (n along the arm)
  Eigen::Vector3d axis;               // hand axis (fingers direction), unit
  double wrist_position = 0;          // along the axis, from the points' centroid, mm
  double wrist_width = 0, palm_width = 0;  // mm
  std::vector<std::pair<double, double>> profile;  // (position along the axis, width)
  nlohmann::json ToJson() const;
};

// nullopt when no narrowing is found (e.g. the forearm is not in the cloud).
std::optional<WristCutResult> EstimateWristCut(const PointCloud& points, const WristCutOptions& options = {});

}  // namespace hs::reconstruct
