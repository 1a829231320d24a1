#pragma once
// Intrinsic and extrinsic calibration of a whole rig from board detections.
//
//   std::vector<BoardDetection> detections = ...;     // every camera, every board pose (view_id)
//   RigCalibrationResult r = CalibrateRig(CalibrationCamerasFromRig(rig), board, detections);
//   for (size_t i = 0; i < r.cameras.size(); ++i) print(r.cameras[i].id, r.camera_stats[i].rms_px);
//
// Steps: per-camera initial intrinsics (the nominal rig model, or
// cv::calibrateCamera on that camera's own views); board pose per detection by
// solvePnP; camera and board poses chained over a maximum spanning tree of the
// bipartite camera-view graph (edge weight: corners seen); one joint bundle
// adjustment (Ceres, Huber loss) over every camera's fx, fy, cx, cy, k1, k2,
// p1, p2, k3, every camera pose and every board pose, with the first camera's
// pose held fixed; views that still reproject badly are reported and dropped
// with single outlier corners for a final adjustment; finally a rigid transform (the scale is the
// board's) maps the result onto the nominal camera centres when the rig has them.
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "capture/calibration/board.h"
#include "capture/calibration/detection.h"
#include "capture/rig.h"
#include "core/camera_model.h"

namespace hs::capture {

struct CalibrationCamera {
  std::string id;
  int width = 0, height = 0;
  std::optional<CameraIntrinsics> nominal_intrinsics;
  std::optional<Rigid3d> nominal_cam_from_world;
};

// Every camera of the rig with its configured size and nominal model (if any).
std::vector<CalibrationCamera> CalibrationCamerasFromRig(const RigConfig& rig);

struct RigCalibrationOptions {
  // Start from the rig's nominal intrinsics where it has them; otherwise (or
  // when false) from cv::calibrateCamera on the camera's own views.
  bool init_from_nominal_intrinsics = true;
  int min_corners_per_view = 8;   // a detection with fewer corners is not used (>= 4)
  int min_views_per_camera = 3;   // for cv::calibrateCamera initialisation (>= 1)
  double loss_scale_px = 1.0;     // Huber loss scale (> 0)
  int max_iterations = 200;       // per bundle adjustment (> 0)
  double outlier_view_rms_px = 1.0;  // a view reprojecting worse than this is an outlier (> 0)
  double outlier_corner_px = 1.5;    // a single corner reprojecting worse than this is an outlier (> 0)
  bool drop_outliers = true;         // remove outlier views and corners, then adjust again
  bool fix_aspect_ratio = false;     // fy / fx kept at its initial value (OpenCV CALIB_FIX_ASPECT_RATIO)
  bool fix_principal_point = false;
  bool zero_tangential = false;      // p1 = p2 = 0
  bool fix_k3 = false;               // k3 = 0
  bool align_to_nominal = true;      // rigid fit of the centres onto the nominal ones (>= 3 needed)
  int num_threads = 2;               // Ceres threads (>= 1)
  void Check() const;
};

struct CameraCalibrationStats {
  std::string camera_id;
  int num_views = 0, num_points = 0;
  double rms_px = 0, mean_px = 0, max_px = 0;  // reprojection error (Euclidean, per corner)
  nlohmann::json ToJson() const;
};

struct CalibrationViewStats {
  std::string camera_id, view_id;
  int num_points = 0;
  double rms_px = 0;        // after the first adjustment (what made it an outlier)
  double final_rms_px = 0;  // the same corners against the final model
};

struct RigCalibrationResult {
  std::vector<CalibratedCamera> cameras;              // calibrated cameras, in the input order
  std::vector<CameraCalibrationStats> camera_stats;   // same order
  std::vector<std::string> uncalibrated;              // "<camera>: <why>" for cameras left out
  std::map<std::string, Rigid3d> world_from_board;    // per view id
  std::vector<CalibrationViewStats> outlier_views;    // above outlier_view_rms_px after the first adjustment
  int num_outlier_corners = 0;                        // above outlier_corner_px (outside outlier views)
  int num_views = 0, num_observations = 0;            // views and corners in the final adjustment
  double initial_rms_px = 0;                          // before the adjustment (spanning-tree start)
  double rms_px = 0, mean_px = 0;                     // after, over every corner
  int iterations = 0;
  double solve_seconds = 0;
  std::string solver_report;                          // Ceres' one-line report of each adjustment
  bool aligned_to_nominal = false;
  double alignment_rms_mm = 0;                        // centres vs nominal after the rigid fit

  const CalibratedCamera* Find(const std::string& id) const;
  const CameraCalibrationStats* Stats(const std::string& id) const;
  nlohmann::json SummaryJson() const;
};

// InputError for an unknown camera id in a detection, no usable detection,
// or fewer than one camera that can be calibrated.
RigCalibrationResult CalibrateRig(const std::vector<CalibrationCamera>& cameras, const BoardSpec& board,
                                  const std::vector<BoardDetection>& detections,
                                  const RigCalibrationOptions& options = {});

}  // namespace hs::capture
