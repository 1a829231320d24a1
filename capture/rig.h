#pragma once
// A multi-camera rig: its YAML description (config/rigs/*.yaml) and the
// synchronised capture of one frame per camera.
//
//   RigConfig config = LoadRigConfig("config/rigs/sim-50.yaml");
//   Rig rig(config);                       // opens + configures every camera
//   RigCaptureResult shot = rig.Capture(); // one frame per camera, per-camera results
//
// Config file (units: millimetres, microseconds, dB):
//   id: sim-50                     # rig id, written into every capture set
//   calibration_id: nominal        # calibration the images are to be used with
//   description: ...               # optional
//   defaults: {backend: sim, width: 1640, height: 1232, pixel_format: Mono8,
//              exposure_us: 8000, gain_db: 0,
//              trigger: hardware,     # one trigger line exposes every camera (Capture fires it
//                                     # when the backend drives one); software: each camera's own
//                                     # trigger; free_run
//              intrinsics: {fx:, fy:, cx:, cy:, dist: [k1, k2, p1, p2, k3]}}
//   cameras:
//     - id: cam00                  # unique
//       address: cam00             # what the backend opens (IP, /dev path, sim name, libcamera id, ...);
//                                  # single-quote ids with backslashes (libcamera UVC ids)
//       serial: SIM-cam00          # optional: checked against the opened camera
//       center_mm: [x, y, z]       # optional nominal pose: centre, target, up
//       look_at_mm: [0, 0, 0]
//       up: [0, 0, 1]
//       calibration_ref: ...       # optional: where the calibrated model of this camera lives
//       ...any key of `defaults` to override it
#include <Eigen/Core>
#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/camera.h"
#include "core/camera_model.h"
#include "core/transform.h"

namespace hs::capture {

// Nominal pinhole + OpenCV distortion (k1, k2, p1, p2, k3), in pixels of the
// configured resolution. Calibration replaces these with measured ones.
using PinholeIntrinsics = CameraIntrinsics;

struct RigCameraConfig {
  std::string id;
  std::string backend;
  std::string address;
  std::string serial;  // empty: not checked
  std::string unit;    // optional grouping (e.g. a 3dMD unit holding several cameras)
  CameraSettings settings;
  std::optional<PinholeIntrinsics> intrinsics;
  std::optional<Rigid3d> cam_from_rig;  // OpenCV camera axes (x right, y down, z forward), mm
  std::string calibration_ref;
};

struct RigConfig {
  std::string id;
  std::string calibration_id;
  std::string description;
  std::filesystem::path source;  // the file it came from (for messages)
  std::vector<RigCameraConfig> cameras;

  const RigCameraConfig* Find(const std::string& camera_id) const;
};

// Parses and validates a rig file. InputError "<file>: camera '<id>': field '<name>': <problem>"
// for malformed YAML, missing or unknown fields, bad values, duplicate ids.
RigConfig LoadRigConfig(const std::filesystem::path& file);
RigConfig ParseRigConfig(const std::string& yaml_text, const std::filesystem::path& source_name);

// The nominal camera models of every camera with intrinsics and a pose in the
// rig file (rig frame = world frame); InputError naming the first camera that
// lacks either when `require_all`.
std::vector<CalibratedCamera> NominalCameras(const RigConfig& rig, bool require_all = true);

// cam_from_rig for a camera at `center` looking at `look_at` with `up` roughly up in the image.
Rigid3d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& look_at, const Eigen::Vector3d& up);

struct RigCaptureOptions {
  std::chrono::milliseconds grab_timeout{1000};  // per attempt; > 0
  int max_attempts = 3;                          // tries per camera, >= 1 (a retry re-triggers that camera)
  void Check() const;
};

struct CameraCaptureResult {
  std::string camera_id;
  GrabStatus status = GrabStatus::kError;
  std::string reason;                        // the last failure (empty when ok)
  std::vector<std::string> attempt_reasons;  // one per failed attempt
  int attempts = 0;
  Frame frame;                               // valid when ok()
  int64_t trigger_to_exposure_ns = -1;
  TriggerMode trigger_mode = TriggerMode::kSoftware;  // as configured
  bool line_fired_by_rig = false;  // hardware mode on the backend's host-driven line: frame.trigger_time_ns is its edge

  bool ok() const { return status == GrabStatus::kOk; }
};

struct RigCaptureResult {
  std::string rig_id;
  std::string calibration_id;
  std::vector<CameraCaptureResult> cameras;  // in rig order
  int64_t trigger_spread_ns = 0;  // max - min host trigger time over answering cameras
  int64_t sync_skew_ns = 0;       // max - min exposure start over answering cameras
  std::vector<int64_t> line_edges_ns;  // host times of the trigger-line edges the rig fired (the shot's, then retries')
  double seconds = 0.0;           // wall time of the capture

  int NumOk() const;
  bool Complete() const { return NumOk() == static_cast<int>(cameras.size()); }
  std::vector<std::string> FailedIds() const;
  // One line per failed camera: "cam07: timeout: ...".
  std::string FailureSummary() const;
};

class Rig {
 public:
  // Opens and configures every camera through `registry`. A camera that cannot
  // be opened or configured does not stop the rig: it is kept with its reason
  // and every capture reports it as failed (status kError).
  explicit Rig(RigConfig config, BackendRegistry& registry = Backends());
  ~Rig();
  Rig(const Rig&) = delete;
  Rig& operator=(const Rig&) = delete;

  const RigConfig& config() const { return config_; }
  // (camera id, reason) for cameras that could not be opened/configured.
  std::vector<std::pair<std::string, std::string>> OpenFailures() const;

  // One synchronised frame per camera: one thread per camera waits at a
  // barrier, then all send their trigger together (software mode: the trigger
  // itself; hardware mode: arming), the rig fires each host-driven trigger
  // line of the hardware-mode cameras once (CameraBackend::HardwareTriggerLine:
  // one edge that all of them expose from), and all grab. A retry re-triggers
  // that camera alone (hardware mode: re-arms it and fires its line again).
  RigCaptureResult Capture(const RigCaptureOptions& options = {});

 private:
  struct Slot {
    std::unique_ptr<Camera> camera;
    std::string open_error;
    std::shared_ptr<TriggerLine> line;  // hardware mode on a host-driven line; else null
  };
  RigConfig config_;
  std::vector<Slot> slots_;
};

}  // namespace hs::capture
