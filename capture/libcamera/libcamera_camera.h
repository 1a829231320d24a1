#pragma once
// The "libcamera" backend: cameras managed by libcamera's CameraManager
// (Raspberry Pi camera modules, UVC, simple pipelines). Addresses are
// libcamera camera ids. One Request carries one frame: Trigger() queues a
// request with the configured exposure/gain controls, Grab() waits for it to
// complete. Formats: Mono8 (R8), BGR8 (RGB888, which libcamera stores B,G,R),
// Bayer 8-bit. exposure_start_ns is the request's SensorTimestamp
// (CLOCK_BOOTTIME-like host clock, start of exposure of the first line).
// Everything it asks of libcamera goes through LibcameraIo (libcamera_io.h).
#include <memory>
#include <string>

#include "capture/camera.h"

namespace hs::capture {

class LibcameraIo;

class LibcameraBackend : public CameraBackend {
 public:
  // `io` null: libcamera itself (SystemLibcameraIo()).
  explicit LibcameraBackend(std::shared_ptr<LibcameraIo> io = nullptr);
  std::string Name() const override { return "libcamera"; }
  // Empty when libcamera finds no camera or its manager cannot start.
  std::vector<CameraInfo> Enumerate() override;
  std::unique_ptr<Camera> Open(const std::string& address) override;

 private:
  std::shared_ptr<LibcameraIo> io_;
};

}  // namespace hs::capture
