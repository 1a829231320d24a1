// The reconstruction stage end to end on the simulated 50-camera rig: a
// synthetic hand rendered through the real capture path, reconstructed, and
// compared with the simulator's surface; then the same with cameras missing,
// a blurred and an over-exposed image, a camera knocked since calibration and
// a trembling hand; then a refusal.
#include "reconstruct/reconstruction.h"

#include <gtest/gtest.h>

#include <iomanip>
#include <opencv2/imgproc.hpp>

#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "core/surface_distance.h"
#include "reconstruct/rest_removal.h"
#include "reconstruct/scan_accuracy.h"
#include "sim/rig_renderer.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reconstruct {
namespace {
namespace fs = std::filesystem;

using sim::testing::SharedTemplate;

// Blurs or over-exposes the named cameras' frames, as a bad lens or a flash would.
class DegradingSource : public capture::FrameSource {
 public:
  DegradingSource(std::shared_ptr<capture::FrameSource> inner, std::string blurred, std::string bright)
      : inner_(std::move(inner)), blurred_(std::move(blurred)), bright_(std::move(bright)) {}
  cv::Mat Render(const capture::FrameRequest& r) override {
    cv::Mat image = inner_->Render(r);
    if (r.camera_id == blurred_) cv::GaussianBlur(image, image, cv::Size(0, 0), 6);
    if (r.camera_id == bright_) image.convertTo(image, -1, 4.0, 60);
    return image;
  }

 private:
  std::shared_ptr<capture::FrameSource> inner_;
  std::string blurred_, bright_;
};

struct SimulatedScan {
  capture::CaptureSet set;
  std::vector<CalibratedCamera> cameras;
  sim::RigScene scene;
};

struct ScanSetup {
  int silent_cameras = 0;       // the last N cameras never answer
  std::string blurred = {}, bright = {};  // camera ids
  double tremor_mm = 0;
  std::string name = {};
  std::string knocked = {};     // camera id: imaged turned by knock_deg about its own y axis, not in the calibration
  double knock_deg = 0;
  bool hand_rest = true;        // the forearm rests on the rig's support (sim::HandRestOptions defaults), as on the real rig
};

SimulatedScan Capture(const ScanSetup& setup) {
  capture::RigConfig config = capture::LoadRigConfig(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  const std::vector<CalibratedCamera> cameras = capture::NominalCameras(config);
  for (int k = 0; k < setup.silent_cameras; ++k) config.cameras[config.cameras.size() - 1 - k].address += "?never_answer=1";
  for (auto& c : config.cameras) c.address += c.address.find('?') == std::string::npos ? "?jitter_ms=4" : "&jitter_ms=4";
  sim::SubjectOptions subject_options;
  subject_options.write_scan = false;
  const sim::Subject subject = sim::SubjectGenerator(SharedTemplate(), subject_options).Generate(11, 0);
  sim::RigSceneOptions scene_options;
  scene_options.tremor.amplitude_mm = setup.tremor_mm;
  scene_options.hand_rest.enabled = setup.hand_rest;
  std::vector<CalibratedCamera> imaging = cameras;
  for (auto& c : imaging)
    if (c.id == setup.knocked) {
      const Eigen::Quaterniond turn(Eigen::AngleAxisd(setup.knock_deg * M_PI / 180, Eigen::Vector3d::UnitY()));
      c.cam_from_world = Rigid3d(turn * c.cam_from_world.rotation, turn * c.cam_from_world.translation);
    }
  auto renderer = std::make_shared<sim::RigRenderer>(imaging, sim::MakeRigScene(subject, scene_options));
  auto source = std::make_shared<DegradingSource>(renderer, setup.blurred, setup.bright);
  capture::BackendRegistry registry;
  registry.Register("sim", [source] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, source); });
  capture::Rig rig(config, registry);
  capture::RigCaptureOptions options;
  options.grab_timeout = std::chrono::milliseconds(setup.silent_cameras ? 300 : 5000);
  options.max_attempts = 1;
  const capture::RigCaptureResult shot = rig.Capture(options);
  const fs::path dir = fs::temp_directory_path() / ("hs_recon_e2e_" + std::to_string(::getpid()));
  fs::remove_all(dir / setup.name);
  const auto written = capture::WriteCaptureSet(shot, dir, setup.name);
  return {capture::ReadCaptureSet(written.path), cameras, renderer->scene()};
}

ScanAccuracy Accuracy(const TriangleMesh& mesh, const sim::RigScene& scene) {
  const Eigen::Vector3d distal = scene.world_from_hand.rotation * Eigen::Vector3d::UnitY();
  ScanAccuracyOptions options;
  options.exclude = CutPlane{-distal, -distal.dot(scene.world_from_hand.translation)};
  return EvaluateScan(mesh, scene.hand, options);
}

ReconstructionOptions WithoutColmap() {
  // COLMAP's steps are tested on their own (colmap_test); here the working volume is the rig's.
  ReconstructionOptions options;
  options.run_colmap = false;
  return options;
}

TEST(Reconstruction, FiftyCameraScanMeetsTheAccuracyTargets) {
  const SimulatedScan scan = Capture({.name = "clean"});
  const fs::path work = fs::temp_directory_path() / ("hs_recon_e2e_work_" + std::to_string(::getpid()));
  const ReconstructionResult r = ReconstructCaptureSet(scan.set, scan.cameras, work, WithoutColmap());
  const nlohmann::json report = r.report.ToJson();
  EXPECT_TRUE(report["meshing"]["watertight"].get<bool>());
  EXPECT_EQ(report["meshing"]["genus"].get<int>(), 0);
  EXPECT_EQ(report["cameras_used"].get<int>(), 50);
  const ScanAccuracy a = Accuracy(r.mesh, scan.scene);
  std::cout << "clean: " << a.ToJson().dump() << "\nseconds " << report["seconds"].dump() << "\nhand_rest "
            << report["hand_rest"].dump() << "\n";
  if (scan.scene.rest.Present()) {
    // The rest is gone from the scan: no vertex inside it beyond the padding's give (the
    // forearm sinks 1 mm into it; Poisson closes the hidden contact patch) plus a margin.
    const sim::HandRest& rest = scan.scene.rest;
    EXPECT_TRUE(report["hand_rest"]["found"].get<bool>()) << report["hand_rest"].dump();
    EXPECT_GT(report["hand_rest"]["removed"].get<int>(), 5000) << report["hand_rest"].dump();
    double deepest = 1e9;
    for (int v = 0; v < r.mesh.NumVertices(); ++v) deepest = std::min(deepest, rest.SignedDistance(r.mesh.V.row(v).transpose()));
    std::cout << "scan vertex deepest in the rest: " << deepest << " mm\n";
    EXPECT_GT(deepest, -(scan.scene.options.hand_rest.compression_mm + 1.0));
    // The removal methods on the same dense points against the simulator's
    // surfaces (fit: the pipeline's; plane: a level plane; known: the rest's true
    // box): what each leaves of the rest, and what each takes of the skin.
    const SurfaceQuery hand_surface(scan.scene.mesh);
    const int n = r.points.NumPoints();
    std::vector<char> skin(n), on_rest(n);
    int skin_total = 0, rest_total = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d p = r.points.positions.row(i).transpose();
      skin[i] = hand_surface.Closest(p).distance < 0.5;
      on_rest[i] = !skin[i] && std::abs(rest.SignedDistance(p)) < 0.5;
      skin_total += skin[i];
      rest_total += on_rest[i];
    }
    RestRemovalOptions known, plane;
    known.method = RestRemovalMethod::kKnown;
    known.known = RestBox{rest.centre, rest.half_extents, rest.corner_radius};
    plane.method = RestRemovalMethod::kPlane;
    for (const RestRemovalOptions& o : {ReconstructionOptions{}.rest, plane, known}) {
      RestRemovalReport why;
      const PointCloud kept = RemoveHandRest(r.points, o, &why);
      // kept is r.points in order with the removed ones left out.
      int rest_left = 0, skin_removed = 0;
      for (int i = 0, k = 0; i < n; ++i) {
        const bool stays = k < kept.NumPoints() && kept.positions.row(k) == r.points.positions.row(i);
        k += stays;
        rest_left += stays && on_rest[i];
        skin_removed += !stays && skin[i];
      }
      std::cout << "rest removal " << why.method << ": removed " << why.removed << " of " << why.points_in
                << "; of the " << rest_total << " points on the rest " << rest_left << " left; of the " << skin_total
                << " on the skin " << skin_removed << " removed; kept touching " << why.kept_touching << "; " << why.seconds
                << " s\n";
      if (o.method == RestRemovalMethod::kPlane) continue;  // measured, not asserted: its top is hardly seen here
      EXPECT_LT(rest_left, rest_total / 100 + 10) << why.method;
      EXPECT_LT(skin_removed, skin_total / 200) << why.method;
    }
  }
  EXPECT_LT(a.scan_to_reference.mean, 0.2);   // issue 6: mean absolute surface error < 0.2 mm
  EXPECT_LT(a.scan_to_reference.p95, 0.6);    // 95th percentile < 0.6 mm
  EXPECT_GT(a.completeness, 0.98);            // ground-truth area within 1 mm of the scan
  // The wrist cut is conservative (no cut unless 10 mm of forearm is seen beyond
  // the wrist; this subject shows less): when a cut is made it must be capped.
  if (!report["wrist"].is_null()) {
    EXPECT_GT(report["meshing"]["cap_points"].get<int>(), 100) << "the wrist cut was not capped: " << report["wrist"].dump();
  }
}

// Everything at once, with COLMAP (the drift check needs its features): 10
// cameras silent, one blurred, one over-exposed, one turned by 0.3 degrees
// (10 px) since calibration, and a trembling hand. The turned camera is found
// by the scan's own features (the only one) and left out of the dense stereo.
TEST(Reconstruction, DegradesGracefullyAndSaysWhy) {
  const SimulatedScan scan = Capture({.silent_cameras = 10, .blurred = "cam05", .bright = "cam12", .tremor_mm = 0.2,
                                      .name = "degraded", .knocked = "cam23", .knock_deg = 0.3});
  ASSERT_EQ(scan.set.missing.size(), 10u);
  const fs::path work = fs::temp_directory_path() / ("hs_recon_e2e_work2_" + std::to_string(::getpid()));
  const ReconstructionResult r = ReconstructCaptureSet(scan.set, scan.cameras, work, ReconstructionOptions{});
  const nlohmann::json report = r.report.ToJson();
  EXPECT_EQ(report["cameras_used"].get<int>(), 37);
  EXPECT_EQ(report["missing"].size(), 10u);
  const std::string warnings = report["warnings"].dump();
  EXPECT_NE(warnings.find("cam05 left out: blurred"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("cam12 left out: over-exposed"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("cam49 gave no frame"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("cameras moved since calibration, left out: cam23"), std::string::npos) << warnings;
  const nlohmann::json& drift = report["drift"];
  std::cout << "drift: rig median " << drift["rig_median_px"] << " px, threshold " << drift["threshold_px"] << " px; medians:";
  int checked = 0;
  double worst_other = 0;
  for (const auto& c : drift["cameras"]) {
    checked += c["checked"].get<bool>();
    if (c["id"] != "cam23") worst_other = std::max(worst_other, c["median_px"].get<double>());
    std::cout << " " << c["id"].get<std::string>() << ":" << std::setprecision(2) << c["median_px"].get<double>() << "/"
              << c["points"].get<int>();
  }
  std::cout << "\n";
  EXPECT_EQ(drift["moved"], nlohmann::json::array({"cam23"})) << drift["moved"].dump();
  EXPECT_GE(checked, 33);  // of the 38 COLMAP saw
  EXPECT_LT(worst_other, drift["threshold_px"].get<double>() / 1.5) << "an unmoved camera is close to being flagged";
  EXPECT_TRUE(report["meshing"]["watertight"].get<bool>());
  const ScanAccuracy a = Accuracy(r.mesh, scan.scene);
  std::cout << "degraded: " << a.ToJson().dump() << "\n";
  // The tremor is evaluated at each camera's real exposure time, which follows the
  // machine's thread scheduling, so this figure varies between runs (0.30, 0.32,
  // 0.36 mm measured without COLMAP's working volume, 0.12 mm with it); graceful
  // here means within 2.5 times the clean target.
  EXPECT_LT(a.scan_to_reference.mean, 0.5);
  EXPECT_GT(a.completeness, 0.9);
}

TEST(Reconstruction, RefusesBelowTheMinimumOfCameras) {
  const SimulatedScan scan = Capture({.silent_cameras = 35, .name = "sparse"});
  const fs::path work = fs::temp_directory_path() / ("hs_recon_e2e_work3_" + std::to_string(::getpid()));
  try {
    ReconstructCaptureSet(scan.set, scan.cameras, work, WithoutColmap());
    FAIL() << "15 cameras must be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("15 usable cameras, at least 20"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hs::reconstruct
