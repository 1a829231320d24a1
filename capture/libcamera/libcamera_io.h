#pragma once
// The system boundary of the libcamera backend: what it asks of libcamera's
// CameraManager and of one acquired camera. SystemLibcameraIo() is libcamera
// itself; tests substitute a fake camera with libcamera's request semantics
// (requests complete on another thread; stop() completes the ones still in
// flight as cancelled), so the backend's logic runs without hardware.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/camera.h"

namespace hs::capture {

struct LibcameraCameraInfo {
  std::string id;     // libcamera's camera id
  std::string model;  // properties::Model, empty when unknown
};

// One still-capture stream. `pixel_format` is empty when the camera settled
// on a format this project has no name for (`format_name` says which).
struct LibcameraStream {
  std::optional<PixelFormat> pixel_format;
  std::string format_name;  // libcamera's name of the format, e.g. "RGB888"
  int width = 0, height = 0;  // 0 x 0: the camera's default size
  unsigned stride = 0;        // bytes per row, as configured
  unsigned buffer_count = 0;
};

// Per-request controls (manual exposure and gain).
struct LibcameraControls {
  int32_t exposure_us = 0;
  float analogue_gain = 1.0f;
  bool auto_white_balance = false;
};

// What a completed request reports.
struct LibcameraCompletion {
  bool cancelled = false;     // Request::RequestCancelled
  bool frame_ok = false;      // FrameMetadata::FrameSuccess
  uint32_t sequence = 0;
  uint64_t timestamp_ns = 0;  // FrameMetadata::timestamp
  std::optional<size_t> bytes_used;  // of the first plane, when reported
  std::optional<int64_t> sensor_timestamp_ns;  // controls::SensorTimestamp (start of exposure)
  std::optional<int32_t> exposure_us;          // controls::ExposureTime applied
  std::optional<float> analogue_gain;          // controls::AnalogueGain applied
};

// One acquired camera. Every int return is libcamera's: 0 or more is success,
// negative an error code.
class LibcameraDevice {
 public:
  virtual ~LibcameraDevice() = default;
  // generateConfiguration(StillCapture), the wanted format and size, validate(),
  // configure(). Returns the stream as the camera settled on it (which may
  // differ from `wanted`: the caller decides), or nullopt with `why` when the
  // configuration cannot be generated, is invalid or configure() failed.
  virtual std::optional<LibcameraStream> Configure(const LibcameraStream& wanted, std::string* why) = 0;
  // Allocates the configured stream's buffers with one request per buffer;
  // returns how many (requests are numbered 0 .. n-1), negative on error.
  virtual int AllocateRequests() = 0;
  virtual void FreeRequests() = 0;
  // Called on libcamera's thread with the number of each completed request.
  virtual void OnRequestCompleted(std::function<void(int request)> handler) = 0;
  virtual int Start() = 0;
  virtual void Stop() = 0;  // blocks until every queued request has completed (as cancelled)
  virtual int Queue(int request, const LibcameraControls& controls) = 0;
  // Status and metadata of a completed request.
  virtual LibcameraCompletion Completion(int request) = 0;
  // Maps the request's first plane and calls `use` with its bytes; false when
  // it cannot be mapped.
  virtual bool ReadPlane(int request, const std::function<void(const uint8_t* data, size_t length)>& use) = 0;
  virtual void Release() = 0;  // idempotent
};

class LibcameraIo {
 public:
  virtual ~LibcameraIo() = default;
  // Empty with `why` set when the camera manager cannot start.
  virtual std::vector<LibcameraCameraInfo> ListCameras(std::string* why) = 0;
  // The camera acquired for this process, or null with `why` ("not found",
  // "in use by another process", ...).
  virtual std::unique_ptr<LibcameraDevice> Acquire(const std::string& id, std::string* why) = 0;
};

// libcamera's CameraManager (one per process, started on first use).
std::shared_ptr<LibcameraIo> SystemLibcameraIo();

}  // namespace hs::capture
