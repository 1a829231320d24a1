#pragma once
// Removes the rig's forearm rest from the fused dense points, before the wrist
// estimate and the meshing, so that the scan is the hand (and forearm) only.
//
//   RestRemovalReport why;
//   PointCloud hand = RemoveHandRest(dense.points, RestRemovalOptions{}, &why);
//
// The rest is a padded block under the forearm, axis-aligned in the rig frame,
// with a flat top facing up (-down; the rig's "down" is part of its
// configuration, like the arm direction). Where it is:
//  - kFit (default): the rest's shape as the rig knows it (shape_half_extents,
//    shape_corner_radius), its position found from the points: RANSAC over one
//    point per axis whose normal says which face of the block it lies on (that
//    fixes the block's centre along that axis), scored by the points on the
//    block's surface with agreeing normals less those deep inside it, refined by
//    medians. Needs no per-scan configuration: the rest's height and position
//    follow the patient's arm. Across the arm its place is fixed only by its side
//    faces, often outside the working volume, so the removal zone spans across
//    the arm between its distal and proximal faces, from its top down.
//  - kPlane: a RANSAC plane among the proximal points facing up (the top) that is
//    shaped like the rest's top (wider than an arm, most of the cloud above it:
//    the back of a hand is level too), the top's footprint from its inliers, and
//    below the top within that footprint. Needs the top to be seen; on sim-50 it
//    is mostly hidden by the forearm or outside the working volume.
//  - kKnown: the rest's geometry given (a box with rounded edges), as for a
//    fixed rest, or the simulator's truth.
// Either way a point goes when it lies inside the rest or within margin_mm of
// its surface, unless it faces the rest from just above it: skin touching the
// rest (the forearm's underside at the contact) stays.
#include <Eigen/Core>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/mesh.h"

namespace hs::reconstruct {

// A block with rounded edges, axis-aligned in the rig frame, millimetres.
struct RestBox {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  // including the rounding
  double corner_radius = 0;
  double SignedDistance(const Eigen::Vector3d& p) const;  // < 0 inside
  Eigen::Vector3d Outward(const Eigen::Vector3d& p) const;  // unit gradient of SignedDistance
  // InputError naming `what` and the field (half_extents_mm, corner_radius_mm, ...).
  void Check(const std::string& what) const;
  // From {"centre_mm": [x, y, z], "half_extents_mm": [x, y, z], "corner_radius_mm": r}
  // (the simulator's truth.json "hand_rest"); InputError naming `what` and the field.
  static RestBox FromJson(const nlohmann::json& j, const std::string& what);
  nlohmann::json ToJson() const;
};

enum class RestRemovalMethod { kOff, kFit, kPlane, kKnown };
const char* ToString(RestRemovalMethod method);
// "off", "fit", "plane", "known"; InputError naming the value otherwise.
RestRemovalMethod ParseRestRemovalMethod(const std::string& name);

struct RestRemovalOptions {
  RestRemovalMethod method = RestRemovalMethod::kFit;
  std::optional<RestBox> known;                           // kKnown: the rest's geometry (rig frame)
  // kFit: the rest's shape as the rig knows it (its position is found from the points)
  Eigen::Vector3d shape_half_extents = Eigen::Vector3d(55, 25, 20);
  double shape_corner_radius = 5;
  double max_inside_fraction = 0.02;   // fit: seen points deep inside the fitted block, at most this fraction of its inliers
  Eigen::Vector3d down = Eigen::Vector3d::UnitZ();        // rig frame: from the arm onto its rest
  Eigen::Vector3d arm_direction = -Eigen::Vector3d::UnitY();  // rig frame: from the hand towards the elbow
  // kFit, kPlane
  double proximal_fraction = 0.4;      // the top is sought among the points of this proximal part of the cloud (along the arm)
  double max_tilt_degrees = 10;        // the top's normal within this of -down
  double inlier_mm = 0.3;              // plane distance of the top's inliers
  double normal_tolerance_degrees = 25;  // an inlier's normal within this of the plane's
  int iterations = 400;                // RANSAC samples
  int min_inliers = 1500;              // fewer: no rest found (nothing is removed)
  double min_top_width_mm = 80;        // the top's inliers span this across the arm (2-98 %): the rest is wider than an arm
  double min_fraction_above = 0.5;     // this fraction of all points lies above the top: the arm and hand rest on it
  double footprint_margin_mm = 8;      // the top's footprint (its inliers' extent) grown by this: rounded edges, sides
  std::uint64_t seed = 1;
  // Both
  double margin_mm = 1.0;              // points this close above the rest's surface go too (stereo noise on it)...
  double contact_depth_mm = 3.0;       // ...unless within this of its surface and facing it: skin touching the rest
  void Check() const;                  // InputError naming the field ("hand_rest.<field>")
};

struct RestRemovalReport {
  std::string method;                  // off, fit, known
  bool found = false;                  // a rest was found (fit) or given (known)
  int points_in = 0, removed = 0;
  RestBox box;                         // found or given: the rest's geometry
  int top_inliers = 0;                 // fit: the block's inliers; plane: the top's RANSAC inliers
  int inside = 0;                      // fit: points deep inside the fitted block
  Eigen::Vector3d top_normal = Eigen::Vector3d::Zero();  // fit: up, away from the rest
  double top_offset = 0;               // fit: normal . x of the top, mm
  double footprint[4] = {0, 0, 0, 0};  // fit: along the arm min, max; across min, max (mm, grown by the margin)
  // fit, no rest found: the level plane with most inliers that was tried as the top, and why it was not
  int best_plane_inliers = 0;
  double best_plane_width = 0, best_plane_fraction_above = 0;
  int kept_touching = 0;               // points in the removal zone kept because they face the rest (skin on it)
  double seconds = 0;
  nlohmann::json ToJson() const;
};

// The points without the rest's; normals (when present) and colours are kept
// for the points that stay. Without a rest found nothing is removed.
PointCloud RemoveHandRest(const PointCloud& points, const RestRemovalOptions& options, RestRemovalReport* report = nullptr);

}  // namespace hs::reconstruct
