#include "capture/rig.h"

#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <barrier>
#include <cmath>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "core/error.h"
#include "core/file_util.h"

namespace hs::capture {

namespace fs = std::filesystem;

namespace {

// Names the place of a value in the file: "<file>: camera 'cam03': field 'width'".
struct Where {
  std::string file;
  std::string camera;  // empty for rig-level fields

  std::string Field(const std::string& field) const {
    std::string s = file + ": ";
    if (!camera.empty()) s += "camera '" + camera + "': ";
    return s + "field '" + field + "'";
  }
  std::string Camera() const { return file + (camera.empty() ? "" : ": camera '" + camera + "'"); }
};

template <typename T>
T As(const YAML::Node& node, const Where& where, const std::string& field, const char* expected) {
  if (!node.IsScalar()) throw InputError(Concat(where.Field(field), ": expected ", expected));
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    throw InputError(Concat(where.Field(field), ": expected ", expected, ", got '", node.Scalar(), "'"));
  }
}

double Number(const YAML::Node& node, const Where& where, const std::string& field) {
  const double v = As<double>(node, where, field, "a number");
  if (!std::isfinite(v)) throw InputError(Concat(where.Field(field), ": not a finite number"));
  return v;
}

int Integer(const YAML::Node& node, const Where& where, const std::string& field) {
  return As<int>(node, where, field, "an integer");
}

std::string String(const YAML::Node& node, const Where& where, const std::string& field) {
  return As<std::string>(node, where, field, "a string");
}

Eigen::Vector3d Vec3(const YAML::Node& node, const Where& where, const std::string& field) {
  if (!node.IsSequence() || node.size() != 3)
    throw InputError(Concat(where.Field(field), ": expected a list of 3 numbers [x, y, z]"));
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) v[i] = Number(node[i], where, field);
  return v;
}

PinholeIntrinsics Intrinsics(const YAML::Node& node, const Where& where) {
  if (!node.IsMap()) throw InputError(Concat(where.Field("intrinsics"), ": expected a map {fx, fy, cx, cy, dist}"));
  PinholeIntrinsics k;
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    const std::string f = "intrinsics." + key;
    if (key == "fx") k.fx = Number(kv.second, where, f);
    else if (key == "fy") k.fy = Number(kv.second, where, f);
    else if (key == "cx") k.cx = Number(kv.second, where, f);
    else if (key == "cy") k.cy = Number(kv.second, where, f);
    else if (key == "model") {
      const std::string model = String(kv.second, where, f);
      if (model != "OPENCV" && model != "PINHOLE")
        throw InputError(Concat(where.Field(f), ": unknown camera model '", model, "' (OPENCV or PINHOLE)"));
    } else if (key == "dist") {
      if (!kv.second.IsSequence()) throw InputError(Concat(where.Field(f), ": expected a list of numbers"));
      for (size_t i = 0; i < kv.second.size(); ++i) k.dist.push_back(Number(kv.second[i], where, f));
      const size_t n = k.dist.size();
      if (n != 0 && n != 4 && n != 5 && n != 8)
        throw InputError(Concat(where.Field(f), ": ", n, " coefficients; OpenCV takes 4, 5 or 8"));
    } else {
      throw InputError(Concat(where.Field(f), ": unknown field (known: model, fx, fy, cx, cy, dist)"));
    }
  }
  if (!(k.fx > 0 && k.fy > 0)) throw InputError(Concat(where.Field("intrinsics"), ": fx and fy must be > 0"));
  return k;
}

// Applies one camera (or defaults) field; returns false if the key is not a camera field.
bool ApplyField(const std::string& key, const YAML::Node& value, const Where& where, RigCameraConfig& cam,
                std::optional<Eigen::Vector3d>& center, std::optional<Eigen::Vector3d>& look_at,
                std::optional<Eigen::Vector3d>& up) {
  CameraSettings& s = cam.settings;
  if (key == "backend") cam.backend = String(value, where, key);
  else if (key == "address") cam.address = String(value, where, key);
  else if (key == "serial") cam.serial = String(value, where, key);
  else if (key == "unit") cam.unit = String(value, where, key);
  else if (key == "width") s.width = Integer(value, where, key);
  else if (key == "height") s.height = Integer(value, where, key);
  else if (key == "pixel_format") s.pixel_format = PixelFormatFromString(String(value, where, key), where.Field(key));
  else if (key == "exposure_us") s.exposure_us = Number(value, where, key);
  else if (key == "gain_db") s.gain_db = Number(value, where, key);
  else if (key == "trigger") s.trigger_mode = TriggerModeFromString(String(value, where, key), where.Field(key));
  else if (key == "white_balance") {
    if (value.IsScalar() && value.Scalar() == "auto") {
      s.white_balance.automatic = true;
    } else if (value.IsSequence() && value.size() == 2) {
      s.white_balance.automatic = false;
      s.white_balance.red_gain = Number(value[0], where, key);
      s.white_balance.blue_gain = Number(value[1], where, key);
    } else {
      throw InputError(Concat(where.Field(key), ": expected 'auto' or [red_gain, blue_gain]"));
    }
  } else if (key == "intrinsics") cam.intrinsics = Intrinsics(value, where);
  else if (key == "calibration_ref") cam.calibration_ref = String(value, where, key);
  else if (key == "center_mm") center = Vec3(value, where, key);
  else if (key == "look_at_mm") look_at = Vec3(value, where, key);
  else if (key == "up") up = Vec3(value, where, key);
  else return false;
  return true;
}

const char* kCameraFields =
    "id, backend, address, serial, unit, width, height, pixel_format, exposure_us, gain_db, trigger, "
    "white_balance, intrinsics, calibration_ref, center_mm, look_at_mm, up";

}  // namespace

Rigid3d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& look_at, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (look_at - center).normalized();
  Eigen::Vector3d x = z.cross(up);
  HS_CHECK(x.norm() > 1e-9 && (look_at - center).norm() > 1e-9, "degenerate look-at");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.row(0) = x;
  R.row(1) = y;
  R.row(2) = z;
  return Rigid3d(R, -R * center);
}

std::vector<CalibratedCamera> NominalCameras(const RigConfig& rig, bool require_all) {
  std::vector<CalibratedCamera> cameras;
  for (const auto& c : rig.cameras) {
    if (!c.intrinsics || !c.cam_from_rig) {
      if (require_all)
        throw InputError(Concat(rig.source.string(), ": camera '", c.id, "' has no ",
                                c.intrinsics ? "pose (center_mm, look_at_mm)" : "intrinsics"));
      continue;
    }
    cameras.push_back({c.id, c.settings.width, c.settings.height, *c.intrinsics, *c.cam_from_rig});
  }
  return cameras;
}

const RigCameraConfig* RigConfig::Find(const std::string& camera_id) const {
  for (const auto& c : cameras)
    if (c.id == camera_id) return &c;
  return nullptr;
}

RigConfig ParseRigConfig(const std::string& yaml_text, const fs::path& source_name) {
  const std::string file = source_name.string();
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw InputError(Concat(file, ": not valid YAML: ", e.what()));
  }
  if (!root.IsMap()) throw InputError(Concat(file, ": expected a map with id, calibration_id, cameras"));
  RigConfig rig;
  rig.source = source_name;
  const Where top{file, ""};
  YAML::Node defaults, cameras;  // reset() below: YAML::Node assignment writes through
  bool has_defaults = false, has_cameras = false;
  for (const auto& kv : root) {
    const std::string key = kv.first.as<std::string>();
    if (key == "id") rig.id = String(kv.second, top, key);
    else if (key == "calibration_id") rig.calibration_id = String(kv.second, top, key);
    else if (key == "description") rig.description = String(kv.second, top, key);
    else if (key == "defaults") {
      defaults.reset(kv.second);
      has_defaults = true;
    } else if (key == "cameras") {
      cameras.reset(kv.second);
      has_cameras = true;
    }
    else throw InputError(Concat(top.Field(key), ": unknown field (known: id, calibration_id, description, defaults, cameras)"));
  }
  if (rig.id.empty()) throw InputError(Concat(top.Field("id"), ": missing or empty"));
  if (rig.calibration_id.empty()) throw InputError(Concat(top.Field("calibration_id"), ": missing or empty"));
  if (!has_cameras || !cameras.IsSequence() || cameras.size() == 0)
    throw InputError(Concat(top.Field("cameras"), ": missing or not a non-empty list"));

  RigCameraConfig base;
  std::optional<Eigen::Vector3d> base_center, base_look_at, base_up;
  if (has_defaults) {
    if (!defaults.IsMap()) throw InputError(Concat(top.Field("defaults"), ": expected a map"));
    const Where w{file, "defaults"};
    for (const auto& kv : defaults) {
      const std::string key = kv.first.as<std::string>();
      if (key == "id" || !ApplyField(key, kv.second, w, base, base_center, base_look_at, base_up))
        throw InputError(Concat(w.Field(key), ": not a default camera field (known: ", kCameraFields, ")"));
    }
  }

  std::set<std::string> ids;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const YAML::Node node = cameras[i];
    Where w{file, "#" + std::to_string(i)};
    if (!node.IsMap()) throw InputError(Concat(w.Camera(), ": expected a map"));
    if (!node["id"]) throw InputError(Concat(w.Field("id"), ": missing"));
    RigCameraConfig cam = base;
    cam.id = String(node["id"], w, "id");
    if (cam.id.empty() || cam.id.find_first_of("/\\ ?*") != std::string::npos || cam.id[0] == '.')
      throw InputError(Concat(w.Field("id"), ": '", cam.id, "' is not a usable camera id (no spaces, slashes, ?*)"));
    w.camera = cam.id;
    if (!ids.insert(cam.id).second) throw InputError(Concat(w.Field("id"), ": duplicate camera id"));
    auto center = base_center, look_at = base_look_at, up = base_up;
    for (const auto& kv : node) {
      const std::string key = kv.first.as<std::string>();
      if (key == "id") continue;
      if (!ApplyField(key, kv.second, w, cam, center, look_at, up))
        throw InputError(Concat(w.Field(key), ": unknown field (known: ", kCameraFields, ")"));
    }
    if (cam.backend.empty()) throw InputError(Concat(w.Field("backend"), ": missing (set it here or in defaults)"));
    if (cam.address.empty()) throw InputError(Concat(w.Field("address"), ": missing"));
    if (cam.settings.width <= 0 || cam.settings.height <= 0)
      throw InputError(Concat(w.Field("width"), ": width and height must be given and > 0"));
    try {
      cam.settings.Check(cam.id);
    } catch (const InputError& e) {
      throw InputError(Concat(file, ": ", e.what()));
    }
    if (cam.intrinsics) {
      const auto& k = *cam.intrinsics;
      if (k.cx < 0 || k.cx > cam.settings.width || k.cy < 0 || k.cy > cam.settings.height)
        throw InputError(Concat(w.Field("intrinsics"), ": principal point (", k.cx, ", ", k.cy,
                                ") lies outside the ", cam.settings.width, "x", cam.settings.height, " image"));
    }
    if (center || look_at) {
      if (!center || !look_at)
        throw InputError(Concat(w.Field(center ? "look_at_mm" : "center_mm"), ": a pose needs both center_mm and look_at_mm"));
      const Eigen::Vector3d u = up.value_or(Eigen::Vector3d(0, 0, 1));
      const Eigen::Vector3d dir = *look_at - *center;
      if (dir.norm() < 1e-6) throw InputError(Concat(w.Field("look_at_mm"), ": equals center_mm"));
      if (dir.normalized().cross(u.normalized()).norm() < 1e-6)
        throw InputError(Concat(w.Field("up"), ": parallel to the viewing direction"));
      cam.cam_from_rig = LookAt(*center, *look_at, u);
    }
    rig.cameras.push_back(std::move(cam));
  }
  return rig;
}

RigConfig LoadRigConfig(const fs::path& file) {
  if (!fs::is_regular_file(file)) throw InputError(Concat("rig file ", file, " does not exist"));
  return ParseRigConfig(ReadTextFile(file), file);
}

void RigCaptureOptions::Check() const {
  if (grab_timeout.count() <= 0) throw InputError(Concat("grab_timeout must be > 0 ms (got ", grab_timeout.count(), ")"));
  if (max_attempts < 1) throw InputError(Concat("max_attempts must be >= 1 (got ", max_attempts, ")"));
}

int RigCaptureResult::NumOk() const {
  return static_cast<int>(std::count_if(cameras.begin(), cameras.end(), [](const auto& c) { return c.ok(); }));
}

std::vector<std::string> RigCaptureResult::FailedIds() const {
  std::vector<std::string> ids;
  for (const auto& c : cameras)
    if (!c.ok()) ids.push_back(c.camera_id);
  return ids;
}

std::string RigCaptureResult::FailureSummary() const {
  std::string s;
  for (const auto& c : cameras)
    if (!c.ok()) s += c.camera_id + ": " + ToString(c.status) + ": " + c.reason + "\n";
  return s;
}

Rig::Rig(RigConfig config, BackendRegistry& registry) : config_(std::move(config)) {
  slots_.resize(config_.cameras.size());
  for (size_t i = 0; i < slots_.size(); ++i) {
    const RigCameraConfig& c = config_.cameras[i];
    try {
      CameraBackend& backend = registry.Get(c.backend);
      auto cam = backend.Open(c.address);
      cam->SetLabel(c.id);
      if (!c.serial.empty() && !cam->Info().serial.empty() && cam->Info().serial != c.serial)
        throw InputError(Concat("camera ", c.id, ": serial is ", cam->Info().serial, ", the rig file expects ", c.serial,
                                " (wrong camera at ", c.address, "?)"));
      cam->Configure(c.settings);
      cam->Start();
      if (cam->Settings().trigger_mode == TriggerMode::kHardware) slots_[i].line = backend.HardwareTriggerLine();
      slots_[i].camera = std::move(cam);
    } catch (const InputError& e) {
      slots_[i].open_error = Concat("camera ", c.id, " (", c.backend, " ", c.address, "): ", e.what());
    }
  }
}

Rig::~Rig() {
  for (auto& s : slots_)
    if (s.camera) {
      try {
        s.camera->Close();
      } catch (...) {  // closing must not throw out of a destructor
      }
    }
}

std::vector<std::pair<std::string, std::string>> Rig::OpenFailures() const {
  std::vector<std::pair<std::string, std::string>> out;
  for (size_t i = 0; i < slots_.size(); ++i)
    if (!slots_[i].camera) out.emplace_back(config_.cameras[i].id, slots_[i].open_error);
  return out;
}

RigCaptureResult Rig::Capture(const RigCaptureOptions& options) {
  options.Check();
  const int64_t t0 = HostClockNs();
  RigCaptureResult result;
  result.rig_id = config_.id;
  result.calibration_id = config_.calibration_id;
  result.cameras.resize(slots_.size());

  std::vector<size_t> live;
  std::vector<TriggerLine*> lines;  // each host-driven line once
  for (size_t i = 0; i < slots_.size(); ++i) {
    result.cameras[i].camera_id = config_.cameras[i].id;
    result.cameras[i].trigger_mode = config_.cameras[i].settings.trigger_mode;
    result.cameras[i].line_fired_by_rig = slots_[i].camera && slots_[i].line;
    if (slots_[i].camera) {
      live.push_back(i);
      TriggerLine* line = slots_[i].line.get();
      if (line && std::find(lines.begin(), lines.end(), line) == lines.end()) lines.push_back(line);
    } else {
      result.cameras[i].status = GrabStatus::kError;
      result.cameras[i].reason = slots_[i].open_error;
    }
  }

  // All threads meet at a barrier and send their triggers together; a second
  // barrier keeps any grab work (decoding, a simulator's rendering) from
  // delaying another camera's trigger. Software triggers: the trigger spread
  // is then the threads' wake-up jitter, measured below. Hardware triggers on
  // a host-driven line: the cameras are armed when the second barrier
  // completes, and its completion step fires every such line once, so their
  // exposures follow one edge whatever the threads' scheduling. Retries
  // re-trigger one camera alone (re-arm it and fire its line again).
  std::mutex edges_mutex;
  std::map<const TriggerLine*, std::string> line_errors;
  auto fire = [&](TriggerLine& line) {
    std::string error;
    try {
      const int64_t edge = line.Fire();
      std::lock_guard lock(edges_mutex);
      result.line_edges_ns.push_back(edge);
      line_errors.erase(&line);
      return;
    } catch (const std::exception& e) {
      error = e.what();
    } catch (...) {
      error = "unknown error";
    }
    std::lock_guard lock(edges_mutex);
    line_errors[&line] = Concat("the rig could not fire the hardware trigger line: ", error);
  };
  auto fire_lines = [&]() noexcept {
    for (TriggerLine* line : lines) fire(*line);
  };
  std::barrier start(static_cast<std::ptrdiff_t>(live.size()));
  std::barrier armed(static_cast<std::ptrdiff_t>(live.size()), fire_lines);
  auto run = [&](size_t i) {
    Camera& cam = *slots_[i].camera;
    CameraCaptureResult& r = result.cameras[i];
    for (int attempt = 1; attempt <= options.max_attempts; ++attempt) {
      r.attempts = attempt;
      GrabResult g;
      TriggerStamp t;
      std::string trigger_error;
      if (attempt == 1) start.arrive_and_wait();
      try {
        t = cam.Trigger();
      } catch (const std::exception& e) {
        trigger_error = e.what();
      }
      if (attempt == 1) armed.arrive_and_wait();
      else if (trigger_error.empty() && slots_[i].line) fire(*slots_[i].line);
      try {
        if (!trigger_error.empty()) throw InputError(trigger_error);
        if (slots_[i].line) {
          std::lock_guard lock(edges_mutex);
          const auto failed = line_errors.find(slots_[i].line.get());
          if (failed != line_errors.end()) throw InputError(failed->second);
        }
        g = cam.Grab(options.grab_timeout);
        if (g.ok() && g.frame.trigger_time_ns < 0) g.frame.trigger_time_ns = t.host_time_ns;
      } catch (const std::exception& e) {
        g = GrabResult::Fail(GrabStatus::kError, Concat("camera ", r.camera_id, ": ", e.what()));
      }
      r.status = g.status;
      if (g.ok()) {
        r.reason.clear();
        r.frame = std::move(g.frame);
        r.trigger_to_exposure_ns = r.frame.TriggerToExposureNs();
        return;
      }
      r.reason = g.reason;
      r.attempt_reasons.push_back(g.reason);
    }
  };
  std::vector<std::thread> threads;
  threads.reserve(live.size());
  for (size_t i : live) threads.emplace_back(run, i);
  for (auto& t : threads) t.join();

  int64_t tmin = INT64_MAX, tmax = INT64_MIN, emin = INT64_MAX, emax = INT64_MIN;
  for (const auto& c : result.cameras) {
    if (!c.ok()) continue;
    tmin = std::min(tmin, c.frame.trigger_time_ns);
    tmax = std::max(tmax, c.frame.trigger_time_ns);
    emin = std::min(emin, c.frame.exposure_start_ns);
    emax = std::max(emax, c.frame.exposure_start_ns);
  }
  if (result.NumOk() > 0) {
    result.trigger_spread_ns = tmax - tmin;
    result.sync_skew_ns = emax - emin;
  }
  result.seconds = (HostClockNs() - t0) * 1e-9;
  return result;
}

}  // namespace hs::capture
