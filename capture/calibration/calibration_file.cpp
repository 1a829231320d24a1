#include "capture/calibration/calibration_file.h"

#include <chrono>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <set>
#include <sstream>

#include "capture/capture_set.h"
#include "core/error.h"
#include "core/file_util.h"

namespace hs::capture {

namespace {

// Everything but id and created_utc, in a fixed layout.
nlohmann::json Content(const RigCalibration& c) {
  nlohmann::json cams = nlohmann::json::array();
  for (size_t i = 0; i < c.cameras.size(); ++i) {
    nlohmann::json cam = CameraToJson(c.cameras[i]);
    cam.erase("center_mm");
    if (i < c.stats.size()) cam["stats"] = c.stats[i].ToJson();
    cams.push_back(cam);
  }
  return {{"rig_id", c.rig_id}, {"board", c.board.ToJson()}, {"rms_px", c.rms_px},
          {"mean_px", c.mean_px}, {"views", c.num_views},    {"cameras", cams}};
}

template <typename T>
T Field(const nlohmann::json& j, const char* key, const std::string& what) {
  if (!j.is_object() || !j.contains(key)) throw InputError(Concat(what, ": field '", key, "' is missing"));
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception&) {
    throw InputError(Concat(what, ": field '", key, "' has the wrong type (", j.at(key).dump(), ")"));
  }
}

}  // namespace

const CalibratedCamera* RigCalibration::Find(const std::string& camera_id) const {
  for (const auto& c : cameras)
    if (c.id == camera_id) return &c;
  return nullptr;
}

std::string CalibrationContentId(const RigCalibration& calibration) {
  const std::string text = Content(calibration).dump();
  std::ostringstream out;
  out << "calib-" << std::hex << std::setw(16) << std::setfill('0')
      << Fnv1a64(reinterpret_cast<const unsigned char*>(text.data()), text.size());
  return out.str();
}

RigCalibration MakeRigCalibration(const RigCalibrationResult& result, const std::string& rig_id, const BoardSpec& board) {
  RigCalibration c;
  c.rig_id = rig_id;
  c.created_utc = UtcTimestamp();
  c.board = board;
  c.cameras = result.cameras;
  c.stats = result.camera_stats;
  c.rms_px = result.rms_px;
  c.mean_px = result.mean_px;
  c.num_views = result.num_views;
  c.id = CalibrationContentId(c);
  return c;
}

nlohmann::json CalibrationToJson(const RigCalibration& calibration) {
  nlohmann::json j = Content(calibration);
  nlohmann::json out = {{"format", kCalibrationFormat}, {"id", calibration.id}, {"created_utc", calibration.created_utc}};
  out.update(j);
  for (size_t i = 0; i < calibration.cameras.size(); ++i) {
    const Eigen::Vector3d centre = calibration.cameras[i].Center();
    out["cameras"][i]["center_mm"] = {centre.x(), centre.y(), centre.z()};
  }
  return out;
}

RigCalibration CalibrationFromJson(const nlohmann::json& j, const std::string& what) {
  if (!j.is_object()) throw InputError(Concat(what, ": not a JSON object"));
  const std::string format = Field<std::string>(j, "format", what);
  if (format != kCalibrationFormat)
    throw InputError(Concat(what, ": field 'format': '", format, "' is not ", kCalibrationFormat));
  RigCalibration c;
  c.id = Field<std::string>(j, "id", what);
  c.rig_id = Field<std::string>(j, "rig_id", what);
  c.created_utc = Field<std::string>(j, "created_utc", what);
  if (!j.contains("board")) throw InputError(Concat(what, ": field 'board' is missing"));
  c.board = BoardSpecFromJson(j.at("board"), what + ": board");
  c.rms_px = Field<double>(j, "rms_px", what);
  c.mean_px = Field<double>(j, "mean_px", what);
  c.num_views = Field<int>(j, "views", what);
  const auto cams = Field<nlohmann::json>(j, "cameras", what);
  if (!cams.is_array() || cams.empty()) throw InputError(Concat(what, ": field 'cameras' must be a non-empty array"));
  std::set<std::string> ids;
  for (size_t i = 0; i < cams.size(); ++i) {
    const nlohmann::json& cj = cams[i];
    const std::string where = Concat(what, ": cameras[", i, "]");
    const CalibratedCamera cam = CameraFromJson(cj, where);
    if (!ids.insert(cam.id).second) throw InputError(Concat(where, ": field 'id': '", cam.id, "' is not unique"));
    const std::string cw = Concat(what, ": camera '", cam.id, "'");
    if (cj.contains("stats")) {
      const nlohmann::json& s = cj.at("stats");
      CameraCalibrationStats st;
      st.camera_id = cam.id;
      st.num_views = Field<int>(s, "views", cw + ": stats");
      st.num_points = Field<int>(s, "points", cw + ": stats");
      st.rms_px = Field<double>(s, "rms_px", cw + ": stats");
      st.mean_px = Field<double>(s, "mean_px", cw + ": stats");
      st.max_px = Field<double>(s, "max_px", cw + ": stats");
      c.stats.push_back(st);
    }
    c.cameras.push_back(cam);
  }
  if (!c.stats.empty() && c.stats.size() != c.cameras.size())
    throw InputError(Concat(what, ": some cameras have 'stats' and some do not"));
  const std::string expected = CalibrationContentId(c);
  if (c.id != expected)
    throw InputError(Concat(what, ": field 'id': '", c.id, "' does not match the content (", expected,
                            "): the file was edited or is damaged"));
  return c;
}

void WriteCalibration(const std::filesystem::path& path, const RigCalibration& calibration) {
  WriteJson(path, CalibrationToJson(calibration));
}

RigCalibration ReadCalibration(const std::filesystem::path& path) {
  nlohmann::json j;
  try {
    j = ReadJson(path);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(Concat("calibration file ", path.string(), ": not valid JSON: ", e.what()));
  }
  return CalibrationFromJson(j, Concat("calibration file ", path.string()));
}

}  // namespace hs::capture
