#pragma once
// A rig calibration on disk (JSON, "format": "handstation.calibration/1"),
// stored with an id and reused across sessions (capture sets name the
// calibration they are to be used with by that id).
//
//   RigCalibration cal = MakeRigCalibration(result, rig.id, board);
//   WriteCalibration("calibration.json", cal);       // atomic
//   RigCalibration again = ReadCalibration("calibration.json");   // again.id == cal.id
//
// Fields: format, id ("calib-<16 hex digits>": FNV-1a of the content, so any
// edit of a number changes or invalidates it), rig_id, created_utc, board
// (BoardSpec::ToJson), rms_px, mean_px, views, cameras[]: id, width, height,
// fx, fy, cx, cy, dist[5], cam_from_world {rotation_wxyz, translation_mm},
// center_mm (informative), stats {views, points, rms_px, mean_px, max_px}.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "capture/calibration/board.h"
#include "capture/calibration/rig_calibration.h"
#include "core/camera_model.h"

namespace hs::capture {

inline constexpr const char* kCalibrationFormat = "handstation.calibration/1";

struct RigCalibration {
  std::string id;
  std::string rig_id;
  std::string created_utc;
  BoardSpec board;
  std::vector<CalibratedCamera> cameras;
  std::vector<CameraCalibrationStats> stats;  // same order as cameras
  double rms_px = 0, mean_px = 0;
  int num_views = 0;

  const CalibratedCamera* Find(const std::string& camera_id) const;
};

// Copies the result, stamps the time and computes the id.
RigCalibration MakeRigCalibration(const RigCalibrationResult& result, const std::string& rig_id, const BoardSpec& board);

// The content id: the same for the same numbers, whatever the date.
std::string CalibrationContentId(const RigCalibration& calibration);

nlohmann::json CalibrationToJson(const RigCalibration& calibration);
// InputError "<what>: <field>: <problem>" for a wrong format, missing or
// mistyped fields, impossible values, duplicate cameras, or an id that does
// not match the content.
RigCalibration CalibrationFromJson(const nlohmann::json& j, const std::string& what);

void WriteCalibration(const std::filesystem::path& path, const RigCalibration& calibration);
RigCalibration ReadCalibration(const std::filesystem::path& path);

}  // namespace hs::capture
