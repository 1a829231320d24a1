#pragma once
// Live preview of a rig for the technician: one small grey mosaic of every
// camera, cheap enough to refresh a few times a second.
//
//   RigPreview preview(LoadRigConfig("config/rigs/sim-50.yaml"), RigPreviewOptions{});
//   RigPreviewFrame f = preview.Grab();   // f.jpeg: the mosaic, f.cameras: per-camera state
//   preview.Release();                    // closes the cameras (a capture needs them)
//
// The preview opens its own handles on the rig's cameras at a low resolution
// (camera_width), lazily on the first Grab(), and closes them on Release(), so
// a capture can take the cameras. A camera that fails shows as a dark tile with
// its reason; it never makes Grab() throw.
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "capture/rig.h"

namespace hs::capture {

struct RigPreviewOptions {
  int camera_width = 320;   // resolution asked from every camera (height keeps the rig's aspect); 0: the rig's own
  int tile_width = 128;     // >= 16: width of one camera in the mosaic
  int columns = 10;         // >= 1: tiles per mosaic row (fewer when the rig has fewer cameras)
  int jpeg_quality = 70;    // 1..100
  int small_jpeg_quality = 45;  // 1..100: the half-size mosaic for slow networks
  std::chrono::milliseconds grab_timeout{500};  // per camera; > 0
  void Check() const;       // InputError naming the field
};

struct RigPreviewCamera {
  std::string id;
  bool ok = false;
  std::string reason;  // why there is no picture (empty when ok)
};

struct RigPreviewFrame {
  std::vector<unsigned char> jpeg;  // the mosaic, tiles in rig order, row by row
  std::vector<unsigned char> jpeg_small;  // the same at half the width and height (a slow network's)
  int columns = 0, rows = 0, tile_width = 0, tile_height = 0;
  std::vector<RigPreviewCamera> cameras;
  double grab_seconds = 0;    // cameras
  double encode_seconds = 0;  // mosaic + JPEG
};

// The rig as the preview opens it: every camera asked for camera_width (when it is wider).
RigConfig PreviewRigConfig(RigConfig config, const RigPreviewOptions& options);

class RigPreview {
 public:
  RigPreview(RigConfig config, RigPreviewOptions options = {}, BackendRegistry& registry = Backends());
  ~RigPreview();
  RigPreview(const RigPreview&) = delete;
  RigPreview& operator=(const RigPreview&) = delete;

  RigPreviewFrame Grab();  // opens the cameras when they are closed
  void Release();          // closes them; the next Grab() opens them again
  const RigConfig& config() const { return config_; }

 private:
  RigConfig config_;   // the preview's copy: low resolution
  RigPreviewOptions options_;
  BackendRegistry& registry_;
  std::mutex mutex_;
  std::unique_ptr<Rig> rig_;
};

// A JPEG of `image` (any PixelFormat) shrunk to at most max_px wide and high, grey.
std::vector<unsigned char> EncodeThumbnailJpeg(const cv::Mat& image, PixelFormat format, int max_px, int quality = 80);

}  // namespace hs::capture
