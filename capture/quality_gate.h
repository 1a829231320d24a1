#pragma once
// The capture quality gate, run before the patient leaves: is this set good
// enough to reconstruct, or must it be retaken?
//
//   QualityReport report = CheckCaptureSet(ReadCaptureSet(dir), QualityGateOptions{});
//   if (report.verdict == Verdict::kRetake) show(report.reasons);
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "capture/capture_set.h"

namespace hs::capture {

// Image measures on an 8-bit grey version of the image (Bayer demosaiced,
// 16-bit scaled by 1/256, colour converted to grey).
struct ImageQuality {
  double sharpness = 0.0;            // variance of the 3x3 Laplacian
  double clipped_high_fraction = 0;  // pixels >= QualityGateOptions::high_level
  double clipped_low_fraction = 0;   // pixels <= QualityGateOptions::low_level
  double mean = 0.0;                 // mean grey level
};

struct QualityGateOptions {
  double min_sharpness = 50.0;         // variance of Laplacian below this: blurred (motion, focus)
  int high_level = 254;                // grey level counted as saturated (8-bit scale)
  int low_level = 1;                   // grey level counted as black
  double max_clipped_fraction = 0.02;  // per side, per image
  int max_missing = 0;                 // cameras allowed to be missing
  double max_sync_skew_ms = 5.0;       // spread of exposure starts over the rig
  double max_trigger_latency_ms = 100.0;  // trigger-to-exposure above this: the camera is late
  int max_late = 0;                    // late cameras allowed

  // Hook for hand coverage (needs the calibration; plugged in by reconstruct/
  // or sim/): fraction 0..1 of the hand this camera sees. Empty: not checked.
  std::function<double(const CaptureSetCamera&, const cv::Mat&)> hand_coverage;
  double min_hand_coverage = 0.05;

  void Check() const;
};

enum class Verdict { kAccept, kRetake };
std::string ToString(Verdict verdict);

struct CameraQuality {
  std::string id;
  ImageQuality image;
  double trigger_latency_ms = -1;
  double hand_coverage = -1;     // -1: not measured
  std::vector<std::string> problems;  // empty: this camera is fine
};

struct QualityReport {
  Verdict verdict = Verdict::kRetake;
  std::vector<std::string> reasons;  // empty when accepted
  std::vector<CameraQuality> cameras;
  std::vector<std::string> missing;
  std::vector<std::string> late;
  double sync_skew_ms = 0;

  nlohmann::json ToJson() const;
};

// The 8-bit grey version the measures use (also what previews and thumbnails show).
cv::Mat ToGrey8(const cv::Mat& image, PixelFormat format);
ImageQuality MeasureImage(const cv::Mat& image, PixelFormat format, const QualityGateOptions& options = {});

QualityReport CheckCaptureSet(const CaptureSet& set, const QualityGateOptions& options = {});

}  // namespace hs::capture
