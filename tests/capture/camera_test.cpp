#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/core.hpp>
#include <thread>

#include "capture/backends.h"
#include "capture/camera.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "tests/capture/test_util.h"

namespace hs::capture {
namespace {

using std::chrono::milliseconds;

CameraSettings Small(PixelFormat f = PixelFormat::kMono8) {
  CameraSettings s;
  s.width = 64;
  s.height = 48;
  s.pixel_format = f;
  s.exposure_us = 1000;
  return s;
}

TEST(PixelFormat, RoundTripsNamesAndRejectsUnknown) {
  for (auto f : {PixelFormat::kMono8, PixelFormat::kMono16, PixelFormat::kBgr8, PixelFormat::kBayerRG8,
                 PixelFormat::kBayerBG8, PixelFormat::kBayerGB8, PixelFormat::kBayerGR8})
    EXPECT_EQ(PixelFormatFromString(ToString(f), "x"), f);
  EXPECT_EQ(PixelFormatFromString("mono8", "x"), PixelFormat::kMono8);
  try {
    PixelFormatFromString("YUV411", "camera cam01: pixel_format");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("camera cam01"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("YUV411"), std::string::npos);
  }
}

TEST(CameraSettings, CheckNamesCameraAndField) {
  CameraSettings s = Small();
  EXPECT_NO_THROW(s.Check("cam07"));
  s.exposure_us = -1;
  try {
    s.Check("cam07");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam07"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("exposure_us"), std::string::npos);
  }
  s = Small();
  s.width = 0;  // only one of width/height
  EXPECT_THROW(s.Check("c"), InputError);
  s = Small();
  s.gain_db = std::nan("");
  EXPECT_THROW(s.Check("c"), InputError);
}

TEST(BackendRegistry, HasSimAndListsMissingBackendsByName) {
  RegisterAvailableBackends();
  EXPECT_TRUE(Backends().Has("sim"));
  // Each backend is either registered or reported missing, never both.
  for (const char* name : {"aravis", "v4l2", "libcamera"}) {
    const auto missing = MissingBackends();
    const bool is_missing = std::find(missing.begin(), missing.end(), name) != missing.end();
    EXPECT_NE(Backends().Has(name), is_missing) << name;
  }
  try {
    Backends().Get("gphoto");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("gphoto"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("sim"), std::string::npos);  // lists what is available
  }
}

TEST(SimCamera, SoftwareTriggerGivesDeterministicFramesWithTimestamps) {
  SimBackend backend;
  EXPECT_EQ(backend.Enumerate().size(), 2u);
  auto cam = backend.Open("camA?latency_ms=3");
  cam->SetLabel("rig-cam-A");
  cam->Configure(Small());
  cam->Start();
  TestPatternSource reference;
  for (uint64_t k = 0; k < 3; ++k) {
    const TriggerStamp t = cam->Trigger();
    GrabResult r = cam->Grab(milliseconds(500));
    ASSERT_TRUE(r.ok()) << r.reason;
    EXPECT_EQ(r.frame.camera_id, "rig-cam-A");
    EXPECT_EQ(r.frame.serial, "SIM-camA");
    EXPECT_EQ(r.frame.sequence, k);
    EXPECT_EQ(r.frame.image.cols, 64);
    EXPECT_EQ(r.frame.image.rows, 48);
    EXPECT_EQ(r.frame.trigger_time_ns, t.host_time_ns);
    EXPECT_NEAR(r.frame.TriggerToExposureNs() * 1e-6, 3.0, 1e-6);  // the injected latency exactly
    EXPECT_LE(r.frame.exposure_start_ns + 1000000, HostClockNs());  // exposure has ended
    FrameRequest req{"rig-cam-A", "camA", cam->Settings(), k, t.host_time_ns, r.frame.exposure_start_ns};
    EXPECT_EQ(cv::norm(r.frame.image, reference.Render(req), cv::NORM_INF), 0.0);
  }
  // Different sequence numbers give different frames (the pattern is not static).
  cam->Trigger();
  GrabResult a = cam->Grab(milliseconds(500));
  cam->Trigger();
  GrabResult b = cam->Grab(milliseconds(500));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(cv::norm(a.frame.image, b.frame.image, cv::NORM_L1), 0.0);
}

TEST(SimCamera, JitterIsBoundedAndDeterministic) {
  SimBackend backend;
  std::vector<int64_t> first;
  for (int run = 0; run < 2; ++run) {
    auto cam = backend.Open("j?latency_ms=1&jitter_ms=4");
    cam->Configure(Small());
    cam->Start();
    for (int k = 0; k < 6; ++k) {
      cam->Trigger();
      GrabResult r = cam->Grab(milliseconds(500));
      ASSERT_TRUE(r.ok());
      const int64_t lat = r.frame.TriggerToExposureNs();
      EXPECT_GE(lat, 1000000);
      EXPECT_LT(lat, 5000000);
      if (run == 0) first.push_back(lat);
      else EXPECT_EQ(lat, first[k]);
    }
  }
  EXPECT_NE(*std::min_element(first.begin(), first.end()), *std::max_element(first.begin(), first.end()));
}

TEST(SimCamera, GrabWithoutTriggerTimesOut) {
  SimBackend backend;
  auto cam = backend.Open("c0");
  cam->Configure(Small());
  cam->Start();
  const int64_t t0 = HostClockNs();
  GrabResult r = cam->Grab(milliseconds(30));
  EXPECT_EQ(r.status, GrabStatus::kTimeout);
  EXPECT_GE(HostClockNs() - t0, 30000000);  // it waited the whole timeout
  EXPECT_NE(r.reason.find("c0"), std::string::npos);
}

TEST(SimCamera, FormatsFollowSettingsAndExposureScalesBrightness) {
  SimBackend backend;
  auto cam = backend.Open("c1");
  for (auto f : {PixelFormat::kMono8, PixelFormat::kMono16, PixelFormat::kBgr8, PixelFormat::kBayerRG8}) {
    cam->Stop();
    cam->Configure(Small(f));
    cam->Start();
    cam->Trigger();
    GrabResult r = cam->Grab(milliseconds(500));
    ASSERT_TRUE(r.ok()) << r.reason;
    EXPECT_EQ(r.frame.image.type(), CvTypeOf(f));
    EXPECT_EQ(r.frame.pixel_format, f);
  }
  CameraSettings s = Small();
  s.width = 640;  // enough speckle blocks for a stable mean
  s.height = 480;
  s.exposure_us = 10000;
  cam->Stop();
  cam->Configure(s);
  cam->Start();
  cam->Trigger();
  const double mean_ref = cv::mean(cam->Grab(milliseconds(500)).frame.image)[0];
  s.exposure_us = 5000;
  cam->Stop();
  cam->Configure(s);
  cam->Start();
  cam->Trigger();
  const double mean_half = cv::mean(cam->Grab(milliseconds(500)).frame.image)[0];
  EXPECT_NEAR(mean_ref, 128.5, 1.0);
  EXPECT_NEAR(mean_half / mean_ref, 0.5, 0.01);
}

TEST(SimCamera, FaultInjection) {
  SimBackend backend;
  // Corrupt first frame: the truncated payload is detected, the next frame is fine.
  auto cam = backend.Open("bad?corrupt_first=1");
  cam->Configure(Small());
  cam->Start();
  cam->Trigger();
  GrabResult r = cam->Grab(milliseconds(500));
  EXPECT_EQ(r.status, GrabStatus::kCorrupt);
  EXPECT_NE(r.reason.find("bad"), std::string::npos);
  cam->Trigger();
  EXPECT_TRUE(cam->Grab(milliseconds(500)).ok());
  // A latency beyond the timeout is a timeout (a late camera).
  auto slow = backend.Open("slow?latency_ms=200");
  slow->Configure(Small());
  slow->Start();
  slow->Trigger();
  EXPECT_EQ(slow->Grab(milliseconds(50)).status, GrabStatus::kTimeout);
  // Unknown options and unreachable cameras are InputErrors naming the address.
  EXPECT_THROW(backend.Open("x?lattency_ms=3"), InputError);
  EXPECT_THROW(backend.Open("x?latency_ms=abc"), InputError);
  EXPECT_THROW(backend.Open("gone?fail_open=1"), InputError);
  // Configuring beyond the sensor is refused.
  CameraSettings big = Small();
  big.width = 5000;
  big.height = 4000;
  auto c = backend.Open("c");
  EXPECT_THROW(c->Configure(big), InputError);
}

// The lens cap is a file, not a count in the camera: a camera opened again (as a retake
// opens the rig again) is still capped, and the next frame after the file goes is the hand's.
TEST(SimCamera, LensCapBlacksFramesWhileItsFileExists) {
  testing::TempDir tmp;
  const std::filesystem::path cap = tmp.path() / "cam.cap";
  std::ofstream(cap) << "on\n";
  SimBackend backend;
  const std::string address = "capped?lens_cap=" + cap.string();
  auto open = [&] {
    auto cam = backend.Open(address);
    cam->Configure(Small(PixelFormat::kMono16));
    cam->Start();
    return cam;
  };
  auto grab = [](Camera& cam) {
    cam.Trigger();
    GrabResult r = cam.Grab(milliseconds(500));
    EXPECT_TRUE(r.ok()) << r.reason;  // a capped camera still delivers well-formed frames
    EXPECT_EQ(r.frame.image.type(), CvTypeOf(PixelFormat::kMono16));
    EXPECT_EQ(r.frame.image.size(), cv::Size(64, 48));
    return r.frame.image;
  };
  auto cam = open();
  EXPECT_EQ(cv::countNonZero(grab(*cam)), 0);
  cam->Close();
  cam = open();
  EXPECT_EQ(cv::countNonZero(grab(*cam)), 0) << "the cap came off when the camera was opened again";
  std::filesystem::remove(cap);
  EXPECT_GT(cv::mean(grab(*cam))[0], 1000.0);  // the test pattern: mean ~3300 (128 x 256 at 10 ms, here 1 ms)
  EXPECT_THROW(backend.Open("x?lens_cap"), InputError);
  EXPECT_THROW(backend.Open("x?lens_cap="), InputError);
}

TEST(SimCamera, FrameSourceIsPluggable) {
  struct Constant : FrameSource {
    cv::Mat Render(const FrameRequest& r) override {
      return cv::Mat(r.settings.height, r.settings.width, CV_8UC1, cv::Scalar(77));
    }
  };
  struct Failing : FrameSource {
    cv::Mat Render(const FrameRequest&) override { throw std::runtime_error("renderer out of memory"); }
  };
  SimBackend backend;
  backend.SetFrameSource(std::make_shared<Constant>());
  auto cam = backend.Open("k");
  cam->Configure(Small());
  cam->Start();
  cam->Trigger();
  GrabResult r = cam->Grab(milliseconds(200));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(cv::mean(r.frame.image)[0], 77.0);
  backend.SetFrameSource(std::make_shared<Failing>());
  auto bad = backend.Open("f");
  bad->Configure(Small());
  bad->Start();
  bad->Trigger();
  r = bad->Grab(milliseconds(200));
  EXPECT_EQ(r.status, GrabStatus::kError);
  EXPECT_NE(r.reason.find("renderer out of memory"), std::string::npos);
}

}  // namespace
}  // namespace hs::capture
