#pragma once
// Drift check on every scan, from the scan's own features: does each camera
// still agree with the others about where the hand's points are? Runs on
// COLMAP's triangulation with the calibrated poses and its verified matches,
// so it costs no extra images and needs no board in the rig.
//
// Evidence for camera i: each of its features matched (geometrically
// verified, so from the images alone) to a feature of another camera that
// COLMAP tracked. The tracked point is triangulated again from the track's
// cameras other than i (leave-one-out: i cannot pull the point towards
// itself) and projected into i with the calibration. A camera that moved
// since calibration projects those points away from its features: its median
// error over them exceeds both `max_median_px` and `rig_factor` times the
// rig's median camera (feature localisation noise, about 0.5 px on the
// simulated rig, sets what the cameras that did not move show). Because the evidence comes from the
// matches and not from COLMAP's tracks, a camera moved so far that COLMAP's
// triangulation filter dropped all its observations is judged too.
// A camera with fewer than `min_points` such points is unchecked, not fine.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera_model.h"
#include "reconstruct/colmap_database.h"
#include "reconstruct/colmap_model.h"

namespace hs::reconstruct {

struct RigDriftOptions {
  double max_median_px = 1.5;      // full-size px (> 0)
  double rig_factor = 3.0;         // ... and above this many times the rig's median camera (>= 1)
  int min_points = 20;             // points a camera needs to be judged (>= 1)
  double min_angle_degrees = 2.0;  // the other rays of a point must span at least this angle
  void Check() const;
};

struct CameraAgreement {
  std::string camera_id;
  int keypoints = 0, observations = 0;  // features in COLMAP's model, and those in tracks
  int points = 0;                       // leave-one-out points
  double median_px = 0, p90_px = 0;     // their reprojection error, full-size px
  bool checked = false, moved = false;
  std::string reason;                   // why moved, or why unchecked
};

struct RigDriftReport {
  std::vector<CameraAgreement> cameras;  // in the order of the cameras given
  std::vector<std::string> moved;        // ids, worst first
  double rig_median_px = 0;              // median over the checked cameras' medians
  double threshold_px = 0;               // what a camera had to exceed
  bool Ok() const { return moved.empty(); }
  std::string Summary() const;  // "no camera moved", or "cam07 (its 412 matched points reproject 9.8 px (median) ...)"
  nlohmann::json ToJson() const;
};

// `model`: COLMAP's triangulated model and `matches` its verified matches (by
// the model's image ids; keypoint indices are the images' 2D point indices).
// Camera i's image is named image_names[i] and may be downscaled: its 2D points
// are mapped back to full-size pixels by the COLMAP camera's width, pixel
// centres as COLMAP has them. A camera whose image is not in the model is unchecked.
RigDriftReport CheckRigDrift(const ColmapModel& model, const std::vector<VerifiedMatches>& matches,
                             const std::vector<CalibratedCamera>& cameras, const std::vector<std::string>& image_names,
                             const RigDriftOptions& options = {});

}  // namespace hs::reconstruct
