#pragma once
// One camera interface for every backend (sim, Aravis/GenICam, V4L2, libcamera).
//
//   CameraBackend& backend = hs::capture::Backends().Get("aravis");
//   std::vector<CameraInfo> cams = backend.Enumerate();
//   std::unique_ptr<Camera> cam = backend.Open(cams[0].address);
//   cam->Configure(settings);          // InputError naming the camera if refused
//   cam->Start();
//   TriggerStamp t = cam->Trigger();   // software trigger (or "take the next frame")
//   // (hardware mode: Trigger() arms; backend.HardwareTriggerLine()->Fire() exposes)
//   GrabResult r = cam->Grab(std::chrono::milliseconds(500));
//   if (r.ok()) use(r.frame.image);    // else r.status / r.reason say why
//   cam->Stop(); cam->Close();
//
// Time: every *_ns timestamp below is on the host's CLOCK_MONOTONIC
// (HostClockNs()), so trigger and exposure times of different cameras and
// backends compare directly. The camera's own clock is kept separately in
// Frame::device_timestamp_ns.
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

namespace hs::capture {

// Nanoseconds on CLOCK_MONOTONIC.
int64_t HostClockNs();

// Pixel layouts a Frame image can hold. The cv::Mat type follows the format:
// kMono8/kBayer*8: CV_8UC1, kMono16: CV_16UC1, kBgr8: CV_8UC3 (OpenCV order).
// Backends convert packed/YUV sensor formats to one of these.
enum class PixelFormat { kMono8, kMono16, kBgr8, kBayerRG8, kBayerBG8, kBayerGB8, kBayerGR8 };

std::string ToString(PixelFormat format);
// Accepts the names ToString writes ("Mono8", "BayerRG8", "BGR8", ...), case-insensitive.
// Throws InputError naming `what` (e.g. "camera cam03: pixel_format") otherwise.
PixelFormat PixelFormatFromString(const std::string& name, const std::string& what);
int CvTypeOf(PixelFormat format);
int BytesPerPixel(PixelFormat format);

enum class TriggerMode {
  kFreeRun,   // the camera streams; Grab returns the next frame.
  kSoftware,  // each Trigger() exposes one frame (GenICam TriggerSoftware, or emulated).
  kHardware,  // a trigger line's edge exposes the frame; Trigger() only arms the camera
              // and records the host time (see TriggerLine).
};
std::string ToString(TriggerMode mode);
TriggerMode TriggerModeFromString(const std::string& name, const std::string& what);

struct WhiteBalance {
  bool automatic = false;
  double red_gain = 1.0;   // relative to green; used when !automatic
  double blue_gain = 1.0;
};

// What Configure() asks for. Zero width/height means "keep the camera's current size".
struct CameraSettings {
  int width = 0;
  int height = 0;
  PixelFormat pixel_format = PixelFormat::kMono8;
  double exposure_us = 10000.0;  // exposure time in microseconds, > 0
  double gain_db = 0.0;          // analogue gain in dB, >= 0
  WhiteBalance white_balance;
  TriggerMode trigger_mode = TriggerMode::kSoftware;

  // Throws InputError("camera <camera_id>: <field> ...") for an impossible value.
  void Check(const std::string& camera_id) const;
};

struct CameraInfo {
  std::string backend;  // "sim", "aravis", "v4l2", "libcamera"
  std::string id;       // stable id within the backend (GenICam device id, /dev path, libcamera id)
  std::string address;  // what Open() takes: IP address, device id, /dev/videoN, ...
  std::string vendor;
  std::string model;
  std::string serial;
};

struct Frame {
  std::string camera_id;  // the id the caller knows the camera by (rig id, or CameraInfo::id)
  std::string serial;
  cv::Mat image;  // see PixelFormat for the type; owns its pixels
  PixelFormat pixel_format = PixelFormat::kMono8;
  uint64_t sequence = 0;            // frame counter of the camera
  int64_t trigger_time_ns = -1;     // host clock when the trigger was sent (hardware mode on a host-driven
                                    // line: the line's edge); -1 if free running
  int64_t exposure_start_ns = -1;   // host clock, start of exposure (as well as the backend knows it)
  int64_t device_timestamp_ns = 0;  // the camera's own clock, as reported
  double exposure_us = 0.0;         // exposure actually used
  double gain_db = 0.0;             // gain actually used

  // Trigger-to-exposure latency in ns (-1 when either time is unknown).
  int64_t TriggerToExposureNs() const {
    return trigger_time_ns < 0 || exposure_start_ns < 0 ? -1 : exposure_start_ns - trigger_time_ns;
  }
};

enum class GrabStatus {
  kOk,
  kTimeout,   // no frame within the timeout (camera does not answer)
  kCorrupt,   // a frame came but is incomplete or malformed
  kError,     // the camera or transport reported an error
};
std::string ToString(GrabStatus status);

struct GrabResult {
  GrabStatus status = GrabStatus::kError;
  std::string reason;  // names the camera and what happened; empty when ok
  Frame frame;         // valid only when ok()

  bool ok() const { return status == GrabStatus::kOk; }
  static GrabResult Ok(Frame frame);
  static GrabResult Fail(GrabStatus status, std::string reason);
};

struct TriggerStamp {
  int64_t host_time_ns = -1;
};

// A hardware trigger line the host drives: one output wired to the trigger
// inputs of every camera in TriggerMode::kHardware on it, so that one edge
// exposes all of them (what a clinical rig's trigger box does). The sim
// backend models one (SimTriggerLine); a backend whose line is driven by an
// outside device has none (CameraBackend::HardwareTriggerLine() is null).
// Thread-safe: cameras wait on it while the rig fires it.
class TriggerLine {
 public:
  virtual ~TriggerLine() = default;
  // Raises one edge now; returns its host time (HostClockNs()). A camera's
  // frame is exposed by the first edge after its Trigger() armed it, and its
  // Frame::trigger_time_ns is that edge.
  virtual int64_t Fire() = 0;
};

// A camera opened by a backend. Not thread-safe: one thread drives one camera
// (the rig runs one thread per camera). Errors that are not a per-frame result
// (open, configure, start) throw hs::InputError naming the camera.
class Camera {
 public:
  virtual ~Camera() = default;
  virtual const CameraInfo& Info() const = 0;

  // Applies the settings (camera must not be started). Values the device
  // cannot take exactly are rounded by the device; Settings() reports them.
  virtual void Configure(const CameraSettings& settings) = 0;
  virtual CameraSettings Settings() const = 0;

  virtual void Start() = 0;  // starts streaming / acquisition
  virtual void Stop() = 0;   // idempotent
  // Sends a software trigger (or, for free-running/hardware modes, records
  // the time after which the next frame counts).
  virtual TriggerStamp Trigger() = 0;
  // Waits up to `timeout` for the frame of the last trigger.
  virtual GrabResult Grab(std::chrono::milliseconds timeout) = 0;
  virtual void Close() = 0;  // idempotent; the destructor closes too

  // The id frames are labelled with (defaults to Info().id; the rig sets its own id).
  const std::string& Label() const { return label_.empty() ? Info().id : label_; }
  void SetLabel(std::string label) { label_ = std::move(label); }

 private:
  std::string label_;
};

class CameraBackend {
 public:
  virtual ~CameraBackend() = default;
  virtual std::string Name() const = 0;
  // Lists the cameras the backend can reach now. Never throws for "no camera";
  // an unusable SDK/system gives an empty list.
  virtual std::vector<CameraInfo> Enumerate() = 0;
  // Opens by address (see CameraInfo::address). InputError naming the address if impossible.
  virtual std::unique_ptr<Camera> Open(const std::string& address) = 0;
  // The line its cameras in TriggerMode::kHardware expose from, when the host
  // fires it (the rig does, once per capture); null (the default) when their
  // hardware trigger comes from outside the host.
  virtual std::shared_ptr<TriggerLine> HardwareTriggerLine() { return nullptr; }
};

// Backends by name. Backends() holds "sim" always; the SDK backends register
// themselves through RegisterAvailableBackends() (capture/backends.h), so a
// binary without an SDK still links and reports the backend as missing.
class BackendRegistry {
 public:
  using Factory = std::function<std::unique_ptr<CameraBackend>()>;
  void Register(const std::string& name, Factory factory);
  bool Has(const std::string& name) const;
  // The backend instance (created on first use). InputError listing the
  // available names if `name` is unknown.
  CameraBackend& Get(const std::string& name);
  std::vector<std::string> Names() const;

 private:
  mutable std::mutex mutex_;
  std::map<std::string, Factory> factories_;
  std::map<std::string, std::unique_ptr<CameraBackend>> instances_;
};

BackendRegistry& Backends();

// Checks a grabbed image against the settings it was taken with: non-empty,
// size and type as configured. Returns an empty string when fine, else the reason.
std::string ValidateImage(const cv::Mat& image, const CameraSettings& settings);

}  // namespace hs::capture
