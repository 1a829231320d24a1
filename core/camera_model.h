#pragma once
// The camera model shared by capture, the simulated rig, calibration and
// reconstruction: OpenCV's pinhole model with its distortion coefficients
// (k1, k2, p1, p2[, k3[, k4, k5, k6]]), pixel coordinates with integer values
// at pixel centres (OpenCV convention), cameras posed as cam_from_world with
// OpenCV axes (x right, y down, z forward), millimetres.
//
//   CalibratedCamera cam{"cam07", 1640, 1232, intrinsics, cam_from_world};
//   std::optional<Eigen::Vector2d> px = cam.Project(p_world);   // nullopt behind the camera
//   Eigen::Vector3d dir = cam.RayDirection(px);                 // world frame, unit length
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/transform.h"

namespace hs {

struct CameraIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<double> dist;  // 0, 4, 5 or 8 OpenCV coefficients

  // Normalized image coordinates (x/z, y/z) -> distorted normalized coordinates.
  Eigen::Vector2d Distort(const Eigen::Vector2d& normalized) const;
  // Inverse of Distort by fixed-point iteration (converges for the moderate
  // distortion of real lenses; |residual| < 1e-12 after at most 50 iterations).
  Eigen::Vector2d Undistort(const Eigen::Vector2d& distorted) const;
  // Point in camera coordinates -> pixel (no check of z > 0).
  Eigen::Vector2d Project(const Eigen::Vector3d& p_cam) const;
  // Pixel -> normalized undistorted coordinates (x/z, y/z).
  Eigen::Vector2d Normalize(const Eigen::Vector2d& pixel) const;
  bool HasDistortion() const;
  // Throws InputError unless fx, fy > 0 and dist has 0, 4, 5 or 8 entries.
  void Check(const std::string& what) const;
};

struct CalibratedCamera {
  std::string id;
  int width = 0, height = 0;
  CameraIntrinsics intrinsics;
  Rigid3d cam_from_world;

  Eigen::Vector3d Center() const;        // camera centre, world frame
  Eigen::Vector3d ViewDirection() const;  // optical axis (+z), world frame
  // Pixel of a world point; nullopt when it lies behind the camera (z <= 1e-9).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& p_world) const;
  // Unit viewing ray through a pixel, world frame.
  Eigen::Vector3d RayDirection(const Eigen::Vector2d& pixel) const;
  bool InImage(const Eigen::Vector2d& pixel, double margin = 0) const;
};

// One camera as JSON, the layout of the calibration file (capture/calibration/
// calibration_file.h) and of the simulator's truth.json: id, width, height, fx,
// fy, cx, cy, dist, cam_from_world {rotation_wxyz, translation_mm}, center_mm
// (informative, not read back).
nlohmann::json CameraToJson(const CalibratedCamera& camera);
// InputError "<what>: ..." naming the missing, mistyped or impossible field.
// Also reads the rotation as "quaternion_wxyz" (truth.json files written before
// this layout was shared). The quaternion is taken as written (not renormalised:
// the calibration file's content id depends on its exact bits), so it must be
// of unit length to 1e-6.
CalibratedCamera CameraFromJson(const nlohmann::json& j, const std::string& what);

}  // namespace hs
