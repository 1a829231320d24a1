#include <gtest/gtest.h>

#include <set>

#include "capture/rig.h"
#include "core/error.h"
#include "tests/capture/test_util.h"

namespace hs::capture {
namespace {

using testing::kRigs;

// A small sim rig; `extra` is appended to each camera's address.
RigConfig SmallRig(const std::vector<std::string>& addresses, int width = 80, int height = 60) {
  std::string yaml = "id: test-rig\ncalibration_id: cal-1\ndefaults: {backend: sim, width: " + std::to_string(width) +
                     ", height: " + std::to_string(height) + ", exposure_us: 1000}\ncameras:\n";
  for (size_t i = 0; i < addresses.size(); ++i)
    yaml += "  - {id: c" + std::to_string(i) + ", address: \"" + addresses[i] + "\"}\n";
  return ParseRigConfig(yaml, "small.yaml");
}

TEST(RigConfig, Sim50SurroundsTheHandAtCloseRange) {
  const RigConfig rig = LoadRigConfig(kRigs / "sim-50.yaml");
  EXPECT_EQ(rig.id, "sim-50");
  ASSERT_EQ(rig.cameras.size(), 50u);
  std::set<std::string> ids;
  Eigen::Vector3d mean_dir = Eigen::Vector3d::Zero();
  for (const auto& c : rig.cameras) {
    ids.insert(c.id);
    EXPECT_EQ(c.backend, "sim");
    EXPECT_EQ(c.settings.width, 1640);
    EXPECT_EQ(c.settings.height, 1232);
    ASSERT_TRUE(c.intrinsics && c.cam_from_rig);
    // The hand centre (rig origin) is on the optical axis, 300..345 mm in front of each camera.
    const Eigen::Vector3d p = *c.cam_from_rig * Eigen::Vector3d::Zero();
    EXPECT_NEAR(p.x(), 0.0, 1e-9);
    EXPECT_NEAR(p.y(), 0.0, 1e-9);
    EXPECT_GT(p.z(), 299.0);
    EXPECT_LT(p.z(), 346.0);
    const Eigen::Vector3d center = c.cam_from_rig->Inverse().translation;
    mean_dir += center.normalized();
    // The layout direction (before the ellipsoid stretch) keeps out of the 35 degree arm-entry cone around -y.
    const Eigen::Vector3d dir = Eigen::Vector3d(center.x() / 300, center.y() / 345, center.z() / 300).normalized();
    EXPECT_LT(dir.dot(-Eigen::Vector3d::UnitY()), std::cos(35 * M_PI / 180) + 1e-3);
  }
  EXPECT_EQ(ids.size(), 50u);
  // "Surrounding": the directions balance out except for the open arm cone (mean is small, tilted to +y).
  mean_dir /= 50.0;
  EXPECT_LT(mean_dir.norm(), 0.2);
}

TEST(RigConfig, Sim5x3dmdHasFiveUnitsOfThree) {
  const RigConfig rig = LoadRigConfig(kRigs / "sim-5x3dmd.yaml");
  ASSERT_EQ(rig.cameras.size(), 15u);
  std::map<std::string, int> per_unit;
  for (const auto& c : rig.cameras) ++per_unit[c.unit];
  EXPECT_EQ(per_unit.size(), 5u);
  for (const auto& [unit, n] : per_unit) EXPECT_EQ(n, 3) << unit;
  // Stereo baseline of a unit: 120 mm.
  const Eigen::Vector3d l = rig.Find("u0_left")->cam_from_rig->Inverse().translation;
  const Eigen::Vector3d r = rig.Find("u0_right")->cam_from_rig->Inverse().translation;
  EXPECT_NEAR((l - r).norm(), 120.0, 0.2);
  EXPECT_EQ(rig.Find("u0_colour")->settings.pixel_format, PixelFormat::kBgr8);
}

TEST(RigConfig, LookAtFollowsOpenCvAxes) {
  // Camera on +z looking at the origin, world +y up: OpenCV axes x right, y down, z forward.
  const Rigid3d T = LookAt({0, 0, 100}, {0, 0, 0}, {0, 1, 0});
  EXPECT_NEAR((T * Eigen::Vector3d(0, 0, 0) - Eigen::Vector3d(0, 0, 100)).norm(), 0, 1e-12);
  EXPECT_LT((T * Eigen::Vector3d(0, 10, 0)).y(), 0.0);  // up in the world is up (negative y) in the image
}

struct BadCase {
  const char* yaml;
  std::vector<const char*> expected;  // substrings of the message
};

TEST(RigConfig, MalformedConfigsNameFileCameraAndField) {
  const std::vector<BadCase> cases = {
      {"id: r\ncameras: [", {"bad.yaml", "YAML"}},
      {"calibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8}\n", {"bad.yaml", "'id'", "missing"}},
      {"id: r\ncalibration_id: c\ncameras: []\n", {"bad.yaml", "'cameras'"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: abc, height: 8}\n",
       {"bad.yaml", "camera 'a'", "'width'", "integer", "abc"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, exposure_us: -5}\n",
       {"bad.yaml", "camera a", "exposure_us"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, pixel_format: RGB565}\n",
       {"bad.yaml", "camera 'a'", "pixel_format", "RGB565"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, width: 8, height: 8}\n",
       {"bad.yaml", "camera 'a'", "'address'", "missing"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, exposure: 5}\n",
       {"bad.yaml", "camera 'a'", "'exposure'", "unknown field"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8}\n"
       "  - {id: a, backend: sim, address: b, width: 8, height: 8}\n",
       {"bad.yaml", "camera 'a'", "duplicate"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, center_mm: [1, 2]}\n",
       {"bad.yaml", "camera 'a'", "center_mm", "3 numbers"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, center_mm: [0, 0, 5]}\n",
       {"bad.yaml", "camera 'a'", "look_at_mm"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, "
       "intrinsics: {fx: 10, fy: 10, cx: 50, cy: 4}}\n",
       {"bad.yaml", "camera 'a'", "intrinsics", "principal point"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, "
       "intrinsics: {fx: 10, fy: 10, cx: 4, cy: 4, dist: [1, 2, 3]}}\n",
       {"bad.yaml", "camera 'a'", "intrinsics.dist", "3 coefficients"}},
      {"id: r\ncalibration_id: c\ndefaults: {widht: 3}\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8}\n",
       {"bad.yaml", "defaults", "widht"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: a, backend: sim, address: a, width: 8, height: 8, trigger: sometimes}\n",
       {"bad.yaml", "camera 'a'", "trigger", "sometimes"}},
      {"id: r\ncalibration_id: c\ncameras:\n  - {id: \"a/b\", backend: sim, address: a, width: 8, height: 8}\n",
       {"bad.yaml", "'id'", "a/b"}},
  };
  for (const auto& c : cases) {
    try {
      ParseRigConfig(c.yaml, "bad.yaml");
      ADD_FAILURE() << "no error for:\n" << c.yaml;
    } catch (const InputError& e) {
      for (const char* s : c.expected)
        EXPECT_NE(std::string(e.what()).find(s), std::string::npos) << "'" << s << "' not in: " << e.what();
    }
  }
  EXPECT_THROW(LoadRigConfig(kRigs / "no-such-rig.yaml"), InputError);
}

TEST(Rig, SynchronisedCaptureMeasuresPerCameraSkew) {
  // Latencies 0, 2, 4, 6 ms: the measured trigger-to-exposure per camera is
  // the injected one and the rig's exposure skew is their spread plus the
  // trigger spread.
  Rig rig(SmallRig({"a?latency_ms=0", "b?latency_ms=2", "c?latency_ms=4", "d?latency_ms=6"}));
  EXPECT_TRUE(rig.OpenFailures().empty());
  RigCaptureResult r = rig.Capture();
  ASSERT_TRUE(r.Complete()) << r.FailureSummary();
  EXPECT_EQ(r.rig_id, "test-rig");
  EXPECT_EQ(r.calibration_id, "cal-1");
  for (size_t i = 0; i < 4; ++i) {
    const auto& c = r.cameras[i];
    EXPECT_EQ(c.camera_id, "c" + std::to_string(i));
    EXPECT_EQ(c.frame.camera_id, c.camera_id);
    EXPECT_EQ(c.attempts, 1);
    EXPECT_NEAR(c.trigger_to_exposure_ns * 1e-6, 2.0 * i, 1e-6);
  }
  EXPECT_NEAR(r.sync_skew_ns * 1e-6, 6.0, r.trigger_spread_ns * 1e-6 + 1e-6);
  // A second capture gives the next frame of every camera.
  RigCaptureResult r2 = rig.Capture();
  ASSERT_TRUE(r2.Complete());
  for (const auto& c : r2.cameras) EXPECT_EQ(c.frame.sequence, 1u);
}

TEST(Rig, CameraThatNeverAnswersIsReportedAfterRetriesOthersAreKept) {
  Rig rig(SmallRig({"ok0", "dead?never_answer=1", "ok2"}));
  RigCaptureOptions o;
  o.grab_timeout = std::chrono::milliseconds(40);
  o.max_attempts = 3;
  RigCaptureResult r = rig.Capture(o);
  EXPECT_EQ(r.NumOk(), 2);
  EXPECT_EQ(r.FailedIds(), std::vector<std::string>{"c1"});
  const auto& dead = r.cameras[1];
  EXPECT_EQ(dead.status, GrabStatus::kTimeout);
  EXPECT_EQ(dead.attempts, 3);
  EXPECT_EQ(dead.attempt_reasons.size(), 3u);
  EXPECT_NE(dead.reason.find("c1"), std::string::npos);
  EXPECT_NE(dead.reason.find("40 ms"), std::string::npos);
  EXPECT_NE(r.FailureSummary().find("c1: timeout"), std::string::npos);
  EXPECT_FALSE(r.cameras[0].frame.image.empty());
  EXPECT_FALSE(r.cameras[2].frame.image.empty());
}

TEST(Rig, RetriesRecoverTransientTimeoutsAndCorruptFrames) {
  Rig rig(SmallRig({"t?fail_first=1", "k?corrupt_first=2", "bad?corrupt_first=-1"}));
  RigCaptureOptions o;
  o.grab_timeout = std::chrono::milliseconds(40);
  o.max_attempts = 3;
  RigCaptureResult r = rig.Capture(o);
  EXPECT_TRUE(r.cameras[0].ok());
  EXPECT_EQ(r.cameras[0].attempts, 2);
  EXPECT_TRUE(r.cameras[1].ok());
  EXPECT_EQ(r.cameras[1].attempts, 3);
  EXPECT_EQ(r.cameras[2].status, GrabStatus::kCorrupt);
  EXPECT_NE(r.cameras[2].reason.find("corrupt frame"), std::string::npos);
  EXPECT_NE(r.cameras[2].reason.find("c2"), std::string::npos);
}

TEST(Rig, UnopenableOrWrongCamerasAreReportedNotFatal) {
  RigConfig cfg = SmallRig({"fine", "gone?fail_open=1", "fine2"});
  cfg.cameras[2].serial = "SERIAL-XYZ";  // the sim camera reports SIM-fine2
  Rig rig(cfg);
  const auto failures = rig.OpenFailures();
  ASSERT_EQ(failures.size(), 2u);
  EXPECT_EQ(failures[0].first, "c1");
  EXPECT_NE(failures[1].second.find("SERIAL-XYZ"), std::string::npos);
  RigCaptureResult r = rig.Capture();
  EXPECT_EQ(r.NumOk(), 1);
  EXPECT_EQ(r.cameras[1].status, GrabStatus::kError);
  EXPECT_NE(r.cameras[1].reason.find("fail_open"), std::string::npos);

  RigConfig unknown = SmallRig({"x"});
  unknown.cameras[0].backend = "nonexistent";
  Rig rig2(unknown);
  ASSERT_EQ(rig2.OpenFailures().size(), 1u);
  EXPECT_NE(rig2.OpenFailures()[0].second.find("nonexistent"), std::string::npos);
}

TEST(Rig, NoCameraAtAllStillGivesAResult) {
  Rig rig(SmallRig({"a?fail_open=1", "b?fail_open=1"}));
  const RigCaptureResult r = rig.Capture();
  EXPECT_EQ(r.NumOk(), 0);
  EXPECT_EQ(r.cameras.size(), 2u);
  EXPECT_EQ(r.sync_skew_ns, 0);
  EXPECT_EQ(r.FailedIds(), (std::vector<std::string>{"c0", "c1"}));
}

TEST(Rig, BadCaptureOptionsAreRefused) {
  Rig rig(SmallRig({"a"}));
  RigCaptureOptions o;
  o.max_attempts = 0;
  EXPECT_THROW(rig.Capture(o), InputError);
  o.max_attempts = 1;
  o.grab_timeout = std::chrono::milliseconds(0);
  EXPECT_THROW(rig.Capture(o), InputError);
}

}  // namespace
}  // namespace hs::capture
