// The reconstruction with the cameras of a calibration file (capture
// calibrate's) instead of the rig's nominal ones: a textured sphere imaged by
// part of the sim-50 rig whose cameras are off their nominal poses, captured
// through the sim backend, reconstructed with the calibration of the true
// cameras; and the error for a calibration that lacks a camera of the set.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <random>

#include "capture/calibration/calibration_file.h"
#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "reconstruct/reconstruction.h"
#include "tests/reconstruct/synthetic_scene.h"

namespace hs::reconstruct {
namespace {
namespace fs = std::filesystem;

class SphereSource : public capture::FrameSource {
 public:
  SphereSource(testing::SphereScene scene, std::vector<CalibratedCamera> cameras)
      : scene_(scene), cameras_(std::move(cameras)) {}
  cv::Mat Render(const capture::FrameRequest& r) override {
    for (size_t i = 0; i < cameras_.size(); ++i)
      if (cameras_[i].id == r.camera_id) return testing::RenderSphere(scene_, cameras_[i], 1, static_cast<unsigned>(i + 1));
    throw InputError("no camera " + r.camera_id);
  }

 private:
  testing::SphereScene scene_;
  std::vector<CalibratedCamera> cameras_;
};

// The cameras of sim-50 looking within 55 degrees of cam20's direction, each
// moved by up to 2 mm and turned by up to 0.3 degrees (seeded): the real rig.
std::vector<CalibratedCamera> TrueCameras() {
  const auto all = testing::RigCameras(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<CalibratedCamera> out;
  for (const auto& c : all) {
    if (c.ViewDirection().dot(all[20].ViewDirection()) < std::cos(55 * M_PI / 180)) continue;
    CalibratedCamera t = c;
    const Eigen::Vector3d centre = c.Center() + 2.0 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Quaterniond q =
        Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * M_PI / 180 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized())) *
        c.cam_from_world.rotation;
    t.cam_from_world = Rigid3d(q, -(q * centre));
    out.push_back(t);
  }
  return out;
}

capture::CaptureSet CaptureSphere(const std::vector<CalibratedCamera>& truth, const testing::SphereScene& scene,
                                  const fs::path& dir) {
  capture::RigConfig config;
  config.id = "sim-50";
  config.calibration_id = "calib-test";
  for (const auto& c : truth) {
    capture::RigCameraConfig rc;
    rc.id = rc.address = c.id;
    rc.backend = "sim";
    rc.settings.width = c.width;
    rc.settings.height = c.height;
    config.cameras.push_back(rc);
  }
  auto source = std::make_shared<SphereSource>(scene, truth);
  capture::BackendRegistry registry;
  registry.Register("sim", [source] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, source); });
  capture::Rig rig(config, registry);
  capture::RigCaptureOptions options;
  options.grab_timeout = std::chrono::milliseconds(20000);
  const auto written = capture::WriteCaptureSet(rig.Capture(options), dir, "sphere");
  EXPECT_TRUE(written.complete) << written.reason;
  return capture::ReadCaptureSet(written.path);
}

// Mean and 95th percentile of |distance to the centre - radius| over the points.
std::pair<double, double> RadialError(const PointCloud& points, const testing::SphereScene& scene) {
  std::vector<double> e;
  for (Eigen::Index i = 0; i < points.positions.rows(); ++i)
    e.push_back(std::abs((points.positions.row(i).transpose() - scene.center).norm() - scene.radius));
  std::sort(e.begin(), e.end());
  double mean = 0;
  for (double x : e) mean += x;
  return {mean / e.size(), e[static_cast<size_t>(0.95 * (e.size() - 1))]};
}

TEST(ReconstructionWithCalibration, UsesTheCalibratedCamerasOfTheFile) {
  const testing::SphereScene scene;
  const std::vector<CalibratedCamera> truth = TrueCameras();
  ASSERT_GE(truth.size(), 10u);
  const fs::path dir = fs::temp_directory_path() / ("hs_recon_calib_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const capture::CaptureSet set = CaptureSphere(truth, scene, dir);

  // The calibration file, as capture calibrate writes it, holds the true cameras.
  capture::RigCalibration calibration;
  calibration.rig_id = "sim-50";
  calibration.created_utc = "2026-12-13T00:00:00Z";
  calibration.board = capture::ParseBoardSpec("charuco:10x7:15:11:DICT_5X5_100");
  calibration.cameras = truth;
  calibration.id = capture::CalibrationContentId(calibration);
  capture::WriteCalibration(dir / "calibration.json", calibration);
  const capture::RigCalibration file = capture::ReadCalibration(dir / "calibration.json");

  ReconstructionOptions options;
  options.run_colmap = false;
  options.cut_wrist = false;
  options.min_cameras = 8;
  options.volume.radius = 80;
  options.meshing.poisson_cell_mm = 1.0;  // the points are what is measured here; a coarse mesh is quicker
  options.meshing.target_edge_length = 2.0;
  const auto cameras = CamerasForCaptureSet(set, file.cameras, "calibration.json");
  ASSERT_EQ(cameras.size(), truth.size());
  for (size_t i = 0; i < cameras.size(); ++i) {
    EXPECT_EQ(cameras[i].id, set.cameras[i].id);
    const CalibratedCamera* t = file.Find(cameras[i].id);
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(cameras[i].cam_from_world.translation, t->cam_from_world.translation);
  }
  const ReconstructionResult r = ReconstructCaptureSet(set, cameras, dir / "work", options);
  const auto [mean, p95] = RadialError(r.points, scene);
  std::cout << truth.size() << " cameras, " << r.points.NumPoints() << " dense points from the calibration file: |r - R| mean "
            << mean << " mm, p95 " << p95 << " mm; seconds " << r.report.ToJson()["seconds"].dump() << "\n";
  EXPECT_EQ(r.report.ToJson()["cameras_used"].get<int>(), static_cast<int>(truth.size()));
  EXPECT_LT(mean, 0.1);
  EXPECT_LT(p95, 0.3);

  // A calibration without one of the set's cameras is refused, naming it.
  std::vector<CalibratedCamera> partial = file.cameras;
  const std::string dropped = partial[3].id;
  partial.erase(partial.begin() + 3);
  try {
    CamerasForCaptureSet(set, partial, "calibration.json");
    ADD_FAILURE() << "no error for a calibration without " << dropped;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("camera '" + dropped + "' is not in the calibration calibration.json"),
              std::string::npos)
        << e.what();
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hs::reconstruct
