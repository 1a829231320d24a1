#include "capture/rig_preview.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/quality_gate.h"
#include "core/error.h"

namespace hs::capture {

void RigPreviewOptions::Check() const {
  if (camera_width < 0) throw InputError(Concat("preview camera_width must be >= 0 (got ", camera_width, ")"));
  if (tile_width < 16) throw InputError(Concat("preview tile_width must be >= 16 (got ", tile_width, ")"));
  if (columns < 1) throw InputError(Concat("preview columns must be >= 1 (got ", columns, ")"));
  if (jpeg_quality < 1 || jpeg_quality > 100)
    throw InputError(Concat("preview jpeg_quality must be in 1..100 (got ", jpeg_quality, ")"));
  if (small_jpeg_quality < 1 || small_jpeg_quality > 100)
    throw InputError(Concat("preview small_jpeg_quality must be in 1..100 (got ", small_jpeg_quality, ")"));
  if (grab_timeout.count() <= 0) throw InputError("preview grab_timeout must be > 0");
}

RigConfig PreviewRigConfig(RigConfig config, const RigPreviewOptions& options) {
  options.Check();
  if (options.camera_width > 0) {
    for (RigCameraConfig& c : config.cameras) {
      CameraSettings& s = c.settings;
      if (s.width > options.camera_width) {
        // Even sizes keep Bayer patterns and binned modes valid.
        s.height = std::max(2, (s.height * options.camera_width / s.width) & ~1);
        s.width = options.camera_width & ~1;
      }
    }
  }
  return config;
}

RigPreview::RigPreview(RigConfig config, RigPreviewOptions options, BackendRegistry& registry)
    : config_(PreviewRigConfig(std::move(config), options)), options_(options), registry_(registry) {
  if (config_.cameras.empty()) throw InputError(Concat("rig ", config_.id, ": no cameras to preview"));
}

RigPreview::~RigPreview() = default;

void RigPreview::Release() {
  std::lock_guard lock(mutex_);
  rig_.reset();
}

RigPreviewFrame RigPreview::Grab() {
  std::lock_guard lock(mutex_);
  const auto t0 = std::chrono::steady_clock::now();
  if (!rig_) rig_ = std::make_unique<Rig>(config_, registry_);
  RigCaptureOptions co;
  co.grab_timeout = options_.grab_timeout;
  co.max_attempts = 1;  // the next refresh is the retry
  const RigCaptureResult shot = rig_->Capture(co);
  const auto t1 = std::chrono::steady_clock::now();

  RigPreviewFrame f;
  const int n = static_cast<int>(shot.cameras.size());
  f.columns = std::min(options_.columns, n);
  f.rows = (n + f.columns - 1) / f.columns;
  f.tile_width = options_.tile_width;
  const RigCameraConfig& first = config_.cameras.front();
  const double aspect = first.settings.width > 0 && first.settings.height > 0
                            ? double(first.settings.height) / first.settings.width
                            : 0.75;
  f.tile_height = std::max(8, static_cast<int>(f.tile_width * aspect));
  cv::Mat mosaic(f.rows * f.tile_height, f.columns * f.tile_width, CV_8UC3, cv::Scalar(24, 24, 24));
  for (int i = 0; i < n; ++i) {
    const CameraCaptureResult& c = shot.cameras[i];
    RigPreviewCamera pc{c.camera_id, c.ok(), c.reason};
    const cv::Rect cell((i % f.columns) * f.tile_width, (i / f.columns) * f.tile_height, f.tile_width, f.tile_height);
    cv::Mat tile = mosaic(cell);
    if (c.ok() && !c.frame.image.empty()) {
      cv::Mat grey, small;
      grey = ToGrey8(c.frame.image, c.frame.pixel_format);
      cv::resize(grey, small, tile.size(), 0, 0, cv::INTER_AREA);
      cv::cvtColor(small, tile, cv::COLOR_GRAY2BGR);
    } else {
      pc.ok = false;
      if (pc.reason.empty()) pc.reason = ToString(c.status);
      tile.setTo(cv::Scalar(30, 30, 120));
      cv::putText(tile, "no image", {4, f.tile_height / 2 + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, {220, 220, 255}, 1, cv::LINE_AA);
    }
    cv::rectangle(tile, {0, 0}, {tile.cols - 1, tile.rows - 1}, cv::Scalar(60, 60, 60));
    cv::putText(tile, c.camera_id, {3, 12}, cv::FONT_HERSHEY_SIMPLEX, 0.38, {0, 0, 0}, 3, cv::LINE_AA);
    cv::putText(tile, c.camera_id, {3, 12}, cv::FONT_HERSHEY_SIMPLEX, 0.38, {120, 255, 255}, 1, cv::LINE_AA);
    f.cameras.push_back(std::move(pc));
  }
  cv::Mat half;
  cv::resize(mosaic, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  if (!cv::imencode(".jpg", mosaic, f.jpeg, {cv::IMWRITE_JPEG_QUALITY, options_.jpeg_quality}) ||
      !cv::imencode(".jpg", half, f.jpeg_small, {cv::IMWRITE_JPEG_QUALITY, options_.small_jpeg_quality}))
    throw InputError(Concat("rig ", config_.id, ": preview JPEG encoding failed"));
  const auto t2 = std::chrono::steady_clock::now();
  f.grab_seconds = std::chrono::duration<double>(t1 - t0).count();
  f.encode_seconds = std::chrono::duration<double>(t2 - t1).count();
  return f;
}

std::vector<unsigned char> EncodeThumbnailJpeg(const cv::Mat& image, PixelFormat format, int max_px, int quality) {
  HS_CHECK(max_px >= 8 && quality >= 1 && quality <= 100, "max_px=", max_px, " quality=", quality);
  const cv::Mat grey = ToGrey8(image, format);
  const double scale = std::min(1.0, double(max_px) / std::max(grey.cols, grey.rows));
  cv::Mat small;
  if (scale < 1.0) cv::resize(grey, small, {}, scale, scale, cv::INTER_AREA);
  else small = grey;
  std::vector<unsigned char> jpeg;
  if (!cv::imencode(".jpg", small, jpeg, {cv::IMWRITE_JPEG_QUALITY, quality}))
    throw InputError("thumbnail JPEG encoding failed");
  return jpeg;
}

}  // namespace hs::capture
