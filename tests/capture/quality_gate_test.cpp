#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgproc.hpp>

#include "capture/quality_gate.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "tests/capture/test_util.h"

namespace hs::capture {
namespace {

using testing::TempDir;

// Test pattern, but the camera named "blurry" is out of focus.
class BlurOne : public FrameSource {
 public:
  cv::Mat Render(const FrameRequest& r) override {
    cv::Mat img = pattern_.Render(r);
    if (r.name == "blurry") cv::GaussianBlur(img, img, cv::Size(0, 0), 4.0);
    return img;
  }

 private:
  TestPatternSource pattern_;
};

struct Shot {
  TempDir tmp;
  CaptureSet set;
};

// Captures a set with the given extra YAML camera lines through a registry whose sim uses BlurOne.
std::unique_ptr<Shot> Capture(const std::string& cameras, int max_attempts = 1) {
  BackendRegistry registry;
  registry.Register("sim", [] { return std::make_unique<SimBackend>(SimBackendOptions{}, std::make_shared<BlurOne>()); });
  RigConfig cfg = ParseRigConfig(
      "id: q\ncalibration_id: c\ndefaults: {backend: sim, width: 160, height: 120, exposure_us: 10000}\ncameras:\n" +
          cameras,
      "q.yaml");
  Rig rig(cfg, registry);
  RigCaptureOptions o;
  o.grab_timeout = std::chrono::milliseconds(60);
  o.max_attempts = max_attempts;
  auto shot = std::make_unique<Shot>();
  const auto w = WriteCaptureSet(rig.Capture(o), shot->tmp.path(), "s");
  EXPECT_TRUE(w.complete) << w.reason;
  shot->set = ReadCaptureSet(w.path);
  return shot;
}

bool HasReason(const QualityReport& r, const std::string& part) {
  for (const auto& s : r.reasons)
    if (s.find(part) != std::string::npos) return true;
  return false;
}

TEST(QualityGate, SharpWellExposedSynchronisedSetIsAccepted) {
  auto shot = Capture("  - {id: a, address: a}\n  - {id: b, address: b, pixel_format: BGR8}\n"
                      "  - {id: c, address: c, pixel_format: Mono16}\n  - {id: d, address: d, pixel_format: BayerRG8}\n");
  QualityGateOptions o;
  // The measured skew is real thread wake-up jitter of the trigger broadcast,
  // which on a loaded 2-core CI machine reaches milliseconds; not tested here.
  o.max_sync_skew_ms = 1000;
  const QualityReport r = CheckCaptureSet(shot->set, o);
  EXPECT_EQ(r.verdict, Verdict::kAccept) << r.ToJson().dump(2);
  ASSERT_EQ(r.cameras.size(), 4u);
  for (const auto& c : r.cameras) {
    EXPECT_GT(c.image.sharpness, 50.0) << c.id;
    EXPECT_EQ(c.image.clipped_high_fraction, 0.0) << c.id;
    EXPECT_GE(c.trigger_latency_ms, 0.0);
  }
  EXPECT_EQ(r.ToJson()["verdict"], "accept");
}

TEST(QualityGate, BlurClippingMissingAndLateCamerasAskForRetake) {
  auto shot = Capture(
      "  - {id: sharp, address: sharp}\n"
      "  - {id: blur, address: blurry}\n"
      "  - {id: bright, address: bright, exposure_us: 25000}\n"   // 2.5x the light: most pixels saturate
      "  - {id: dark, address: dark, exposure_us: 10, gain_db: 0}\n"  // almost no light: black
      "  - {id: gone, address: \"gone?never_answer=1\"}\n"
      "  - {id: late, address: \"late?latency_ms=30\"}\n");
  QualityGateOptions o;
  o.max_trigger_latency_ms = 20;
  o.max_sync_skew_ms = 10;
  const QualityReport r = CheckCaptureSet(shot->set, o);
  EXPECT_EQ(r.verdict, Verdict::kRetake);
  EXPECT_TRUE(HasReason(r, "blur: blurred")) << r.ToJson().dump(2);
  EXPECT_TRUE(HasReason(r, "bright: over-exposed"));
  EXPECT_TRUE(HasReason(r, "dark: under-exposed"));
  EXPECT_TRUE(HasReason(r, "missing: gone (timeout)"));
  EXPECT_TRUE(HasReason(r, "late (trigger-to-exposure > 20 ms): late"));
  EXPECT_TRUE(HasReason(r, "sync skew"));
  EXPECT_FALSE(HasReason(r, "sharp:"));
  EXPECT_EQ(r.missing, std::vector<std::string>{"gone"});
  EXPECT_EQ(r.late, std::vector<std::string>{"late"});
  // Exposure starts differ by the injected 30 ms plus at most the trigger spread.
  EXPECT_NEAR(r.sync_skew_ms, 30.0, shot->set.trigger_spread_ns * 1e-6 + 1e-3);
}

// The sim's lens cap (a file) on one camera: the take is complete, and the gate says retake
// for that camera alone; the cap off, the rig opened again for the retake passes.
TEST(QualityGate, ACappedLensAsksForARetakeThatPassesOnceTheCapIsOff) {
  TempDir caps;
  const std::filesystem::path cap = caps.path() / "b.cap";
  std::ofstream(cap) << "on\n";
  const std::string cameras = "  - {id: a, address: a}\n  - {id: b, address: \"b?lens_cap=" + cap.string() + "\"}\n";
  QualityGateOptions o;
  o.max_sync_skew_ms = 1000;  // thread wake-up jitter, as in the accepted set above
  const auto first = Capture(cameras);
  const QualityReport r = CheckCaptureSet(first->set, o);
  EXPECT_EQ(r.verdict, Verdict::kRetake);
  EXPECT_TRUE(HasReason(r, "b: under-exposed: 100% pixels black")) << r.ToJson().dump(2);
  EXPECT_TRUE(HasReason(r, "b: blurred"));
  EXPECT_FALSE(HasReason(r, "a:"));
  std::filesystem::remove(cap);
  const auto retake = Capture(cameras);
  const QualityReport again = CheckCaptureSet(retake->set, o);
  EXPECT_EQ(again.verdict, Verdict::kAccept) << again.ToJson().dump(2);
}

TEST(QualityGate, MeasuresMatchKnownImages) {
  // A flat image has zero Laplacian variance; a checkerboard of 0/200 has the analytic one.
  const cv::Mat flat(50, 50, CV_8UC1, cv::Scalar(100));
  EXPECT_EQ(MeasureImage(flat, PixelFormat::kMono8).sharpness, 0.0);
  cv::Mat board(64, 64, CV_8UC1);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) board.at<uint8_t>(y, x) = ((x + y) % 2) ? 200 : 0;
  // Each pixel: Laplacian = 4 * (neighbour - self) = +-800 (borders reflect, so the same everywhere).
  EXPECT_NEAR(MeasureImage(board, PixelFormat::kMono8).sharpness, 800.0 * 800.0, 1.0);
  cv::Mat half(10, 10, CV_8UC1, cv::Scalar(0));
  half.rowRange(0, 3).setTo(255);
  const ImageQuality q = MeasureImage(half, PixelFormat::kMono8);
  EXPECT_DOUBLE_EQ(q.clipped_high_fraction, 0.3);
  EXPECT_DOUBLE_EQ(q.clipped_low_fraction, 0.7);
}

TEST(QualityGate, HandCoverageHookAndOptionChecks) {
  auto shot = Capture("  - {id: a, address: a}\n  - {id: b, address: b}\n");
  QualityGateOptions o;
  o.hand_coverage = [](const CaptureSetCamera& c, const cv::Mat&) { return c.id == "a" ? 0.4 : 0.01; };
  const QualityReport r = CheckCaptureSet(shot->set, o);
  EXPECT_EQ(r.verdict, Verdict::kRetake);
  EXPECT_TRUE(HasReason(r, "b: sees 1% of the hand"));
  EXPECT_FALSE(HasReason(r, "a: sees"));
  EXPECT_DOUBLE_EQ(r.cameras[0].hand_coverage, 0.4);
  o.max_clipped_fraction = 2.0;
  EXPECT_THROW(CheckCaptureSet(shot->set, o), InputError);
}

}  // namespace
}  // namespace hs::capture
