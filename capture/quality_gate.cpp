#include "capture/quality_gate.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace hs::capture {

void QualityGateOptions::Check() const {
  if (!(min_sharpness >= 0)) throw InputError(Concat("min_sharpness must be >= 0 (got ", min_sharpness, ")"));
  if (low_level < 0 || high_level > 255 || low_level >= high_level)
    throw InputError(Concat("clip levels low ", low_level, " / high ", high_level, " must satisfy 0 <= low < high <= 255"));
  if (!(max_clipped_fraction >= 0 && max_clipped_fraction <= 1))
    throw InputError(Concat("max_clipped_fraction must be in [0, 1] (got ", max_clipped_fraction, ")"));
  if (max_missing < 0 || max_late < 0) throw InputError("max_missing and max_late must be >= 0");
  if (!(max_sync_skew_ms >= 0) || !(max_trigger_latency_ms >= 0))
    throw InputError("max_sync_skew_ms and max_trigger_latency_ms must be >= 0");
  if (!(min_hand_coverage >= 0 && min_hand_coverage <= 1))
    throw InputError(Concat("min_hand_coverage must be in [0, 1] (got ", min_hand_coverage, ")"));
}

std::string ToString(Verdict verdict) { return verdict == Verdict::kAccept ? "accept" : "retake"; }

cv::Mat ToGrey8(const cv::Mat& image, PixelFormat format) {
  HS_CHECK(!image.empty());
  cv::Mat grey;
  switch (format) {
    // GenICam names the first two pixels of the first row; OpenCV names the
    // second and third of the second row, so GenICam RG is OpenCV BG.
    case PixelFormat::kBayerRG8: cv::cvtColor(image, grey, cv::COLOR_BayerBG2GRAY); break;
    case PixelFormat::kBayerBG8: cv::cvtColor(image, grey, cv::COLOR_BayerRG2GRAY); break;
    case PixelFormat::kBayerGB8: cv::cvtColor(image, grey, cv::COLOR_BayerGR2GRAY); break;
    case PixelFormat::kBayerGR8: cv::cvtColor(image, grey, cv::COLOR_BayerGB2GRAY); break;
    case PixelFormat::kBgr8: cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY); break;
    case PixelFormat::kMono16: image.convertTo(grey, CV_8U, 1.0 / 256.0); break;
    case PixelFormat::kMono8: grey = image; break;
  }
  return grey;
}

ImageQuality MeasureImage(const cv::Mat& image, PixelFormat format, const QualityGateOptions& options) {
  const cv::Mat grey = ToGrey8(image, format);
  HS_CHECK(grey.type() == CV_8UC1, "type ", grey.type());
  ImageQuality q;
  cv::Mat lap;
  cv::Laplacian(grey, lap, CV_32F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(lap, mean, stddev);
  q.sharpness = stddev[0] * stddev[0];
  const double n = static_cast<double>(grey.total());
  q.clipped_high_fraction = cv::countNonZero(grey >= options.high_level) / n;
  q.clipped_low_fraction = cv::countNonZero(grey <= options.low_level) / n;
  q.mean = cv::mean(grey)[0];
  return q;
}

QualityReport CheckCaptureSet(const CaptureSet& set, const QualityGateOptions& options) {
  options.Check();
  QualityReport report;
  report.sync_skew_ms = set.sync_skew_ns * 1e-6;
  for (const auto& m : set.missing) {
    report.missing.push_back(m.id);
  }
  if (static_cast<int>(report.missing.size()) > options.max_missing) {
    std::string ids;
    for (const auto& m : set.missing) ids += (ids.empty() ? "" : ", ") + m.id + " (" + m.status + ")";
    report.reasons.push_back(Concat(report.missing.size(), " camera(s) missing: ", ids));
  }
  if (report.sync_skew_ms > options.max_sync_skew_ms)
    report.reasons.push_back(Concat("sync skew ", report.sync_skew_ms, " ms exceeds ", options.max_sync_skew_ms, " ms"));

  for (const auto& cam : set.cameras) {
    CameraQuality cq;
    cq.id = cam.id;
    cv::Mat image;
    try {
      image = set.LoadImage(cam);
    } catch (const InputError& e) {
      cq.problems.push_back(e.what());
      report.cameras.push_back(std::move(cq));
      continue;
    }
    cq.image = MeasureImage(image, cam.pixel_format, options);
    if (cq.image.sharpness < options.min_sharpness)
      cq.problems.push_back(Concat("blurred: sharpness ", cq.image.sharpness, " < ", options.min_sharpness));
    if (cq.image.clipped_high_fraction > options.max_clipped_fraction)
      cq.problems.push_back(Concat("over-exposed: ", 100 * cq.image.clipped_high_fraction, "% pixels saturated"));
    if (cq.image.clipped_low_fraction > options.max_clipped_fraction)
      cq.problems.push_back(Concat("under-exposed: ", 100 * cq.image.clipped_low_fraction, "% pixels black"));
    if (cam.trigger_to_exposure_ns >= 0) {
      cq.trigger_latency_ms = cam.trigger_to_exposure_ns * 1e-6;
      if (cq.trigger_latency_ms > options.max_trigger_latency_ms) report.late.push_back(cam.id);
    }
    if (options.hand_coverage) {
      cq.hand_coverage = options.hand_coverage(cam, image);
      if (cq.hand_coverage < options.min_hand_coverage)
        cq.problems.push_back(Concat("sees ", 100 * cq.hand_coverage, "% of the hand (< ", 100 * options.min_hand_coverage, "%)"));
    }
    report.cameras.push_back(std::move(cq));
  }
  if (static_cast<int>(report.late.size()) > options.max_late) {
    std::string ids;
    for (const auto& id : report.late) ids += (ids.empty() ? "" : ", ") + id;
    report.reasons.push_back(Concat(report.late.size(), " camera(s) late (trigger-to-exposure > ",
                                    options.max_trigger_latency_ms, " ms): ", ids));
  }
  for (const auto& cq : report.cameras)
    for (const auto& p : cq.problems) report.reasons.push_back(cq.id + ": " + p);
  if (set.cameras.empty()) report.reasons.push_back("no camera images in the set");
  report.verdict = report.reasons.empty() ? Verdict::kAccept : Verdict::kRetake;
  return report;
}

nlohmann::json QualityReport::ToJson() const {
  nlohmann::json j = {{"verdict", ToString(verdict)}, {"reasons", reasons},     {"missing", missing},
                      {"late", late},                 {"sync_skew_ms", sync_skew_ms}, {"cameras", nlohmann::json::array()}};
  for (const auto& c : cameras)
    j["cameras"].push_back({{"id", c.id},
                            {"sharpness", c.image.sharpness},
                            {"clipped_high_fraction", c.image.clipped_high_fraction},
                            {"clipped_low_fraction", c.image.clipped_low_fraction},
                            {"mean", c.image.mean},
                            {"trigger_latency_ms", c.trigger_latency_ms},
                            {"hand_coverage", c.hand_coverage},
                            {"problems", c.problems}});
  return j;
}

}  // namespace hs::capture
