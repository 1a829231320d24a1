#pragma once
// Drift check: does the stored calibration still fit the rig? Run on each
// scan session with a few images of the board (or with fiducials of known
// position): a camera that was knocked reprojects them badly.
//
//   DriftReport r = CheckDriftWithBoard(calibration.cameras, board, detections);
//   if (!r.Ok()) std::cerr << r.Summary();   // "cameras moved since calibration: cam07 (2.31 px)"
//
// With the board, its pose in each view is unknown: it is estimated from the
// other cameras that see it (leave-one-out), so a moved camera cannot pull the
// pose towards itself, and robustly (corners far from a first estimate are
// dropped and the pose solved again), so a bad detection in another camera
// does not pull it either. A camera is judged by its views together: a view
// whose RMS is far above the camera's median view (a bad detection, not a
// move: a moved camera is off in every view) is left out, and the camera has
// moved when the rest exceed the threshold. Cameras found moved are then left
// out of the pose estimates and the rest re-checked, until no camera exceeds it.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "capture/calibration/board.h"
#include "capture/calibration/detection.h"
#include "core/camera_model.h"

namespace hs::capture {

struct DriftCheckOptions {
  double max_rms_px = 0.5;  // a camera reprojecting worse than this (RMS over its corners) has moved (> 0)
  int min_corners = 8;      // detections with fewer corners are not used (>= 4)
  // Board pose: corners of the other cameras farther than this from the first
  // estimate are dropped before the second (> 0).
  double outlier_corner_px = 2.0;
  // A view with an RMS above this many times the camera's median view RMS
  // (and above max_rms_px) is an outlier, left out of the camera's RMS (> 1).
  double outlier_view_factor = 3.0;
  void Check() const;
};

struct CameraDrift {
  std::string camera_id;
  bool checked = false;  // false: no usable view shared with another camera (see note)
  bool moved = false;
  int num_views = 0, num_points = 0;  // views and corners the RMS is over (outlier views excluded)
  int num_outlier_views = 0;
  double rms_px = 0, max_px = 0;
  double median_view_rms_px = 0;
  std::string note;
};

struct DriftReport {
  std::vector<CameraDrift> cameras;  // in the order of the calibration's cameras
  std::vector<std::string> moved;    // ids of the cameras that moved, worst first
  int NumChecked() const;
  bool Ok() const { return moved.empty(); }
  std::string Summary() const;
  nlohmann::json ToJson() const;
};

// detections: one or more board poses (view_id), each seen by several cameras.
// InputError for a detection naming a camera the calibration lacks.
DriftReport CheckDriftWithBoard(const std::vector<CalibratedCamera>& cameras, const BoardSpec& board,
                                const std::vector<BoardDetection>& detections, const DriftCheckOptions& options = {});

struct PointObservation {
  std::string camera_id;
  int point = 0;  // index into points_world
  Eigen::Vector2d pixel;
};

// Known 3D points (world frame, mm: fiducials fixed to the rig) against their
// observed pixels. InputError for unknown cameras or point indices.
DriftReport CheckDriftWithPoints(const std::vector<CalibratedCamera>& cameras,
                                 const std::vector<Eigen::Vector3d>& points_world,
                                 const std::vector<PointObservation>& observations,
                                 const DriftCheckOptions& options = {});

}  // namespace hs::capture
