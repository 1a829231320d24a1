// Rig calibration against the simulated rig (known cameras), board detection
// against projected truth, calibration files, drift check, and a chessboard
// calibration on OpenCV's own sample images compared with OpenCV's result.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <mutex>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <thread>

#include "capture/calibration/board.h"
#include "capture/calibration/calibration_file.h"
#include "capture/calibration/detection.h"
#include "capture/calibration/drift_check.h"
#include "capture/calibration/rig_calibration.h"
#include "capture/rig.h"
#include "core/error.h"
#include "core/file_util.h"
#include "sim/board_renderer.h"
#include "tests/capture/test_util.h"

namespace hs::capture {
namespace {

namespace fs = std::filesystem;

const BoardSpec kBoard = ParseBoardSpec("charuco:10x7:15:11:DICT_5X5_100");

RigConfig SimRig() { return LoadRigConfig(fs::path(HS_SOURCE_DIR) / "config/rigs/sim-50.yaml"); }

// The nominal camera and its nearest neighbours (by centre), `n` in all.
std::vector<CalibratedCamera> Cluster(const std::vector<CalibratedCamera>& all, size_t first, size_t n) {
  std::vector<CalibratedCamera> cams = all;
  const Eigen::Vector3d c0 = all[first].Center();
  std::sort(cams.begin(), cams.end(), [&](const auto& a, const auto& b) {
    return (a.Center() - c0).norm() < (b.Center() - c0).norm();
  });
  cams.resize(n);
  return cams;
}

// Renders every camera at every pose and detects the board, on two threads.
std::vector<BoardDetection> RenderAndDetect(const std::vector<CalibratedCamera>& truth, const sim::BoardRenderer& renderer,
                                            const std::vector<Rigid3d>& poses) {
  std::vector<BoardDetection> out(truth.size() * poses.size());
  std::atomic<size_t> next{0};
  const auto work = [&] {
    for (size_t i; (i = next++) < out.size();) {
      const size_t p = i / truth.size(), c = i % truth.size();
      const cv::Mat img = renderer.Render(truth[c], poses[p], p);
      out[i] = DetectBoard(img, renderer.board());
      out[i].camera_id = truth[c].id;
      out[i].view_id = "pose" + std::to_string(p);
    }
  };
  std::thread t(work);
  work();
  t.join();
  return out;
}

TEST(Board, ParsesAndChecks) {
  const BoardSpec b = ParseBoardSpec("charuco:10x7:15:11:DICT_5X5_100");
  EXPECT_EQ(b.NumCorners(), 9 * 6);
  EXPECT_EQ(ParseBoardSpec(b.ToString()).ToString(), b.ToString());
  const BoardSpec c = ParseBoardSpec("chessboard:9x6:25");
  EXPECT_EQ(c.InnerCornersX(), 9);
  EXPECT_EQ(c.type, BoardType::kChessboard);
  EXPECT_DOUBLE_EQ(c.CornerPositions()[10].x(), 2 * 25.0);
  EXPECT_THROW(ParseBoardSpec("charuco:10x7:15:16:DICT_5X5_100"), InputError);  // marker larger than square
  EXPECT_THROW(ParseBoardSpec("charuco:10x7:15:11:DICT_9X9_1"), InputError);
  EXPECT_THROW(ParseBoardSpec("charuco:20x20:15:11:DICT_4X4_50"), InputError);  // too many markers
  EXPECT_THROW(ParseBoardSpec("chessboard:9:25"), InputError);
  EXPECT_THROW(ParseBoardSpec("circles:4x11:20"), InputError);
  // The board geometry is OpenCV's.
  const auto cb = MakeCharucoBoard(b);
  const auto X = b.CornerPositions();
  ASSERT_EQ(cb->chessboardCorners.size(), X.size());
  for (size_t i = 0; i < X.size(); ++i) {
    EXPECT_NEAR(cb->chessboardCorners[i].x, X[i].x(), 1e-4);
    EXPECT_NEAR(cb->chessboardCorners[i].y, X[i].y(), 1e-4);
  }
}

TEST(Detection, RenderedBoardCornersMatchProjectedTruth) {
  const auto cams = NominalCameras(SimRig());
  const sim::BoardRenderer renderer(kBoard);
  sim::BoardPoseOptions po;
  po.num_poses = 6;
  const auto poses = sim::GenerateBoardPoses(cams, kBoard, po);
  const auto X = kBoard.CornerPositions();
  double sum_sq = 0, worst = 0;
  Eigen::Vector2d mean_d(0, 0);
  int n = 0, views = 0;
  for (size_t p = 0; p < poses.world_from_board.size(); ++p) {
    for (int ci : poses.cameras_of_pose[p]) {
      if (views >= 12) break;
      const CalibratedCamera& cam = cams[ci];
      const BoardDetection d = DetectBoard(renderer.Render(cam, poses.world_from_board[p], p), kBoard);
      ASSERT_TRUE(d.Found()) << cam.id << " pose " << p << ": " << d.failure;
      ++views;
      for (size_t i = 0; i < d.corner_ids.size(); ++i) {
        const auto truth = cam.Project(poses.world_from_board[p] * X[d.corner_ids[i]]);
        ASSERT_TRUE(truth);
        const double e = (*truth - d.corners[i]).norm();
        EXPECT_LT(e, 1.0) << cam.id << " corner " << d.corner_ids[i] << ": wrong id or position";
        sum_sq += e * e;
        worst = std::max(worst, e);
        mean_d += d.corners[i] - *truth;
        ++n;
      }
    }
  }
  ASSERT_GT(n, 200);
  const double rms = std::sqrt(sum_sq / n);
  std::cout << "detected corners vs projected truth: " << n << " corners in " << views << " views, rms " << rms
            << " px, max " << worst << " px, mean offset " << (mean_d / std::max(n, 1)).transpose() << " px\n";
  EXPECT_LT(rms, 0.1);
}

TEST(Detection, RenderedChessboardCornersMatchProjectedTruth) {
  const BoardSpec board = ParseBoardSpec("chessboard:9x6:15");
  const auto cams = NominalCameras(SimRig());
  const sim::BoardRenderer renderer(board);
  const auto X = board.CornerPositions();
  double sum_sq = 0;
  Eigen::Vector2d mean_d(0, 0);
  int n = 0;
  for (int p = 0; p < 3; ++p) {
    // In front of a camera, 280..320 mm away, tilted by 0, 20 and 40 degrees.
    const CalibratedCamera& cam = cams[7 * p];
    const Eigen::Matrix3d tilt = Eigen::AngleAxisd(p * 20 * M_PI / 180, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
    const Rigid3d cam_from_board(tilt, Eigen::Vector3d(0, 0, 280 + 20 * p) -
                                           tilt * Eigen::Vector3d(board.WidthMm() / 2, board.HeightMm() / 2, 0));
    const Rigid3d world_from_board = cam.cam_from_world.Inverse() * cam_from_board;
    const BoardDetection d = DetectBoard(renderer.Render(cam, world_from_board, p), board);
    ASSERT_TRUE(d.Found()) << cam.id << ": " << d.failure;
    // The chessboard's corner order may start at either end: match by position.
    for (const auto& c : d.corners) {
      double best = 1e9;
      Eigen::Vector2d off;
      for (const auto& x : X) {
        const Eigen::Vector2d t = *cam.Project(world_from_board * x);
        if ((c - t).norm() < best) best = (c - t).norm(), off = c - t;
      }
      sum_sq += best * best;
      mean_d += off;
      ++n;
    }
  }
  const double rms = std::sqrt(sum_sq / n);
  std::cout << "chessboard corners vs projected truth: " << n << " corners, rms " << rms << " px, mean offset "
            << (mean_d / n).transpose() << " px\n";
  EXPECT_LT(rms, 0.1);
}

TEST(Detection, ReportsWhyTheBoardWasNotFound) {
  const cv::Mat grey(480, 640, CV_8UC1, cv::Scalar(90));
  const BoardDetection d = DetectBoard(grey, kBoard);
  EXPECT_FALSE(d.Found());
  EXPECT_NE(d.failure.find("no ChArUco markers"), std::string::npos) << d.failure;
  const BoardDetection c = DetectBoard(grey, ParseBoardSpec("chessboard:9x6:25"));
  EXPECT_FALSE(c.Found());
  EXPECT_NE(c.failure.find("9x6"), std::string::npos) << c.failure;
  EXPECT_FALSE(DetectBoard(cv::Mat(), kBoard).Found());
}

// One calibration of a 12-camera part of sim-50 from rendered images, shared by the tests below.
class SimRigCalibration : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const auto nominal_all = NominalCameras(SimRig());
    nominal_ = new std::vector<CalibratedCamera>(Cluster(nominal_all, 0, 12));
    sim::CameraPerturbation perturbation;
    perturbation.seed = 11;
    truth_ = new std::vector<CalibratedCamera>(sim::PerturbCameras(*nominal_, perturbation));
    const sim::BoardRenderer renderer(kBoard);
    sim::BoardPoseOptions po;
    po.num_poses = 24;
    poses_ = new std::vector<Rigid3d>(sim::GenerateBoardPoses(*truth_, kBoard, po).world_from_board);
    detections_ = new std::vector<BoardDetection>(RenderAndDetect(*truth_, renderer, *poses_));
    std::vector<CalibrationCamera> input;
    for (const auto& c : *nominal_) input.push_back({c.id, c.width, c.height, c.intrinsics, c.cam_from_world});
    result_ = new RigCalibrationResult(CalibrateRig(input, kBoard, *detections_));
  }
  static void TearDownTestSuite() {
    delete nominal_;
    delete truth_;
    delete poses_;
    delete detections_;
    delete result_;
  }
  static std::vector<CalibratedCamera>* nominal_;
  static std::vector<CalibratedCamera>* truth_;
  static std::vector<Rigid3d>* poses_;  // view "pose<i>" is poses_[i]
  static std::vector<BoardDetection>* detections_;
  static RigCalibrationResult* result_;
};
std::vector<CalibratedCamera>* SimRigCalibration::nominal_ = nullptr;
std::vector<CalibratedCamera>* SimRigCalibration::truth_ = nullptr;
std::vector<Rigid3d>* SimRigCalibration::poses_ = nullptr;
std::vector<BoardDetection>* SimRigCalibration::detections_ = nullptr;
RigCalibrationResult* SimRigCalibration::result_ = nullptr;

TEST_F(SimRigCalibration, RecoversTheTrueCameras) {
  const RigCalibrationResult& r = *result_;
  ASSERT_EQ(r.cameras.size(), truth_->size()) << ::testing::PrintToString(r.uncalibrated);
  EXPECT_TRUE(r.aligned_to_nominal);
  // The calibrated frame is the nominal one up to a rigid motion; compare shapes.
  Vertices est(r.cameras.size(), 3), tru(r.cameras.size(), 3);
  double worst_f = 0, nominal_f = 0;
  for (size_t i = 0; i < r.cameras.size(); ++i) {
    const CalibratedCamera& t = (*truth_)[i];
    ASSERT_EQ(r.cameras[i].id, t.id);
    est.row(i) = r.cameras[i].Center().transpose();
    tru.row(i) = t.Center().transpose();
    worst_f = std::max({worst_f, std::abs(r.cameras[i].intrinsics.fx / t.intrinsics.fx - 1),
                        std::abs(r.cameras[i].intrinsics.fy / t.intrinsics.fy - 1)});
    nominal_f = std::max(nominal_f, std::abs((*nominal_)[i].intrinsics.fx / t.intrinsics.fx - 1));
  }
  const Rigid3d truth_from_est = FitRigid(est, tru);
  double worst_c = 0, sum_c = 0;
  for (size_t i = 0; i < r.cameras.size(); ++i) {
    const double e = (truth_from_est * Eigen::Vector3d(est.row(i).transpose()) - Eigen::Vector3d(tru.row(i).transpose())).norm();
    worst_c = std::max(worst_c, e);
    sum_c += e;
  }
  std::cout << r.cameras.size() << " cameras, " << r.num_views << " views, " << r.num_observations
            << " corners: focal error max " << 100 * worst_f << " % (nominal start " << 100 * nominal_f
            << " %), centre error max " << worst_c << " mm (mean " << sum_c / r.cameras.size()
            << "), reprojection rms " << r.rms_px << " px mean " << r.mean_px << " px (start " << r.initial_rms_px
            << " px), " << r.outlier_views.size() << " outlier views, " << r.num_outlier_corners << " outlier corners, BA " << r.solve_seconds << " s\n";
  for (size_t i = 0; i < std::min<size_t>(6, r.outlier_views.size()); ++i)
    std::cout << "  outlier view " << r.outlier_views[i].camera_id << " " << r.outlier_views[i].view_id << ": "
              << r.outlier_views[i].num_points << " corners, rms " << r.outlier_views[i].rms_px << " px, final "
              << r.outlier_views[i].final_rms_px << " px\n";
  std::cout << "  solver: " << r.solver_report << "\n";
  EXPECT_GT(nominal_f, 0.01);  // the start really was off
  EXPECT_LT(worst_f, 0.002);
  EXPECT_LT(worst_c, 0.5);
  EXPECT_LT(r.mean_px, 0.3);
  for (const auto& s : r.camera_stats) {
    EXPECT_GE(s.num_views, 3) << s.camera_id;
    EXPECT_LT(s.rms_px, 0.3) << s.camera_id;
  }
}

// Every view of every camera, oblique ones included (OpenCV 4.6's own ChArUco
// corners were up to 12 px off in views of the board at 64 to 84 degrees).
TEST_F(SimRigCalibration, EveryDetectedCornerMatchesProjectedTruth) {
  const auto X = kBoard.CornerPositions();
  int views = 0, corners = 0;
  double sum_sq = 0, worst = 0;
  for (const BoardDetection& d : *detections_) {
    if (!d.Found()) continue;
    const CalibratedCamera* cam = nullptr;
    for (const auto& c : *truth_)
      if (c.id == d.camera_id) cam = &c;
    ASSERT_NE(cam, nullptr);
    const Rigid3d& world_from_board = (*poses_)[std::stoi(d.view_id.substr(4))];
    double view_sq = 0;
    for (size_t i = 0; i < d.corner_ids.size(); ++i) {
      const double e = (*cam->Project(world_from_board * X[d.corner_ids[i]]) - d.corners[i]).norm();
      EXPECT_LT(e, 0.5) << d.camera_id << " " << d.view_id << " corner " << d.corner_ids[i];
      view_sq += e * e;
      worst = std::max(worst, e);
    }
    sum_sq += view_sq;
    corners += static_cast<int>(d.corner_ids.size());
    ++views;
    EXPECT_LT(std::sqrt(view_sq / d.corner_ids.size()), 0.2) << d.camera_id << " " << d.view_id;
  }
  std::cout << views << " views, " << corners << " corners vs projected truth: rms " << std::sqrt(sum_sq / corners)
            << " px, max " << worst << " px\n";
  EXPECT_GT(views, 200);
}

TEST_F(SimRigCalibration, FileRoundTrip) {
  testing::TempDir dir;
  const RigCalibration cal = MakeRigCalibration(*result_, "sim-50", kBoard);
  EXPECT_EQ(cal.id.rfind("calib-", 0), 0u);
  const fs::path file = dir.path() / "calibration.json";
  WriteCalibration(file, cal);
  const RigCalibration back = ReadCalibration(file);
  EXPECT_EQ(back.id, cal.id);
  EXPECT_EQ(back.rig_id, "sim-50");
  EXPECT_EQ(back.board.ToString(), kBoard.ToString());
  ASSERT_EQ(back.cameras.size(), cal.cameras.size());
  for (size_t i = 0; i < cal.cameras.size(); ++i) {
    EXPECT_EQ(back.cameras[i].id, cal.cameras[i].id);
    EXPECT_EQ(back.cameras[i].intrinsics.fx, cal.cameras[i].intrinsics.fx);
    EXPECT_EQ(back.cameras[i].intrinsics.dist, cal.cameras[i].intrinsics.dist);
    EXPECT_LT((back.cameras[i].Center() - cal.cameras[i].Center()).norm(), 1e-9);
    EXPECT_EQ(back.stats[i].num_views, cal.stats[i].num_views);
  }
  // Same numbers, later date: same id.
  RigCalibration later = cal;
  later.created_utc = "2030-01-01T00:00:00Z";
  EXPECT_EQ(CalibrationContentId(later), cal.id);
  later.cameras[0].intrinsics.fx += 1e-9;
  EXPECT_NE(CalibrationContentId(later), cal.id);
}

TEST_F(SimRigCalibration, MalformedFilesAreInputErrors) {
  testing::TempDir dir;
  const RigCalibration cal = MakeRigCalibration(*result_, "sim-50", kBoard);
  const nlohmann::json good = CalibrationToJson(cal);
  const auto expect_error = [&](const nlohmann::json& j, const std::string& fragment) {
    const fs::path file = dir.path() / "bad.json";
    WriteJson(file, j);
    try {
      ReadCalibration(file);
      ADD_FAILURE() << "no error for a file that should mention '" << fragment << "'";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  nlohmann::json j = good;
  j["format"] = "handstation.calibration/0";
  expect_error(j, "format");
  j = good;
  j["cameras"][0].erase("fx");
  expect_error(j, "'fx'");
  j = good;
  j["cameras"][1]["fy"] = -3.0;
  expect_error(j, "fx and fy must be > 0");
  j = good;
  j["cameras"][0]["dist"] = {0.1, 0.2, 0.3};
  expect_error(j, "distortion");
  j = good;
  j["cameras"][0]["cam_from_world"]["rotation_wxyz"] = {1.0, 1.0, 0.0, 0.0};
  expect_error(j, "unit quaternion");
  j = good;
  j["cameras"][1]["id"] = j["cameras"][0]["id"];
  expect_error(j, "not unique");
  j = good;
  j["cameras"][2]["cx"] = j["cameras"][2]["cx"].get<double>() + 1.0;
  expect_error(j, "does not match the content");
  j = good;
  j["board"]["dictionary"] = "DICT_NONE";
  expect_error(j, "dictionary");
  j = good;
  j["cameras"] = nlohmann::json::array();
  expect_error(j, "cameras");
  const fs::path text = dir.path() / "text.json";
  std::ofstream(text) << "{\"format\": \"handstation.calibration/1\", ";
  EXPECT_THROW(ReadCalibration(text), InputError);
  EXPECT_THROW(ReadCalibration(dir.path() / "missing.json"), InputError);
}

TEST_F(SimRigCalibration, RejectsDetectionsOfUnknownCameras) {
  std::vector<BoardDetection> d = {(*detections_)[0]};
  d[0].camera_id = "cam99";
  std::vector<CalibrationCamera> input;
  for (const auto& c : *nominal_) input.push_back({c.id, c.width, c.height, c.intrinsics, c.cam_from_world});
  EXPECT_THROW(CalibrateRig(input, kBoard, d), InputError);
}

// The drift check on rendered board views (the detector's real errors, oblique
// views included) against the calibration above: fresh board poses, the rig
// unmoved, then one camera turned by 0.3 degrees, then one moved by 1 mm.
TEST_F(SimRigCalibration, DriftCheckOnRenderedViews) {
  const sim::BoardRenderer renderer(kBoard);
  sim::BoardPoseOptions po;
  po.num_poses = 8;
  po.seed = 7;
  const std::vector<Rigid3d> poses = sim::GenerateBoardPoses(*truth_, kBoard, po).world_from_board;
  const std::vector<BoardDetection> unmoved = RenderAndDetect(*truth_, renderer, poses);
  const DriftReport still = CheckDriftWithBoard(result_->cameras, kBoard, unmoved);
  double worst = 0;
  int outlier_views = 0;
  for (const auto& c : still.cameras) worst = std::max(worst, c.rms_px), outlier_views += c.num_outlier_views;
  std::cout << "unmoved rig: " << still.NumChecked() << " cameras checked, worst rms " << worst << " px, "
            << outlier_views << " outlier views\n";
  EXPECT_TRUE(still.Ok()) << still.Summary() << still.ToJson().dump(1);
  EXPECT_EQ(still.NumChecked(), static_cast<int>(truth_->size()));

  // The camera with the most views of these poses is the one knocked.
  size_t k = 0;
  for (size_t i = 0; i < still.cameras.size(); ++i)
    if (still.cameras[i].num_views > still.cameras[k].num_views) k = i;
  ASSERT_EQ(still.cameras[k].camera_id, (*truth_)[k].id);
  const auto knock = [&](const CalibratedCamera& knocked, const std::string& what) {
    std::vector<BoardDetection> detections;
    for (const auto& d : unmoved)
      if (d.camera_id != knocked.id) detections.push_back(d);
    for (const auto& d : RenderAndDetect({knocked}, renderer, poses)) detections.push_back(d);
    const DriftReport r = CheckDriftWithBoard(result_->cameras, kBoard, detections);
    double others = 0;
    for (const auto& c : r.cameras)
      if (c.camera_id != knocked.id) others = std::max(others, c.rms_px);
    std::cout << what << ": " << r.Summary() << "  worst other camera " << others << " px\n";
    ASSERT_EQ(r.moved.size(), 1u) << what << ": " << r.Summary();
    EXPECT_EQ(r.moved[0], knocked.id) << what;
  };
  CalibratedCamera turned = (*truth_)[k];
  const Eigen::Vector3d centre = turned.Center();
  turned.cam_from_world.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * M_PI / 180, Eigen::Vector3d::UnitY())) * turned.cam_from_world.rotation;
  turned.cam_from_world.translation = -(turned.cam_from_world.rotation * centre);
  knock(turned, "turned by 0.3 deg");
  for (const Eigen::Vector3d dir : {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ()}) {
    CalibratedCamera moved = (*truth_)[k];
    moved.cam_from_world.translation = -(moved.cam_from_world.rotation * (centre + dir));
    knock(moved, Concat("moved by 1 mm along (", dir.transpose(), ")"));
  }
}

// Drift check: board corners seen by the rig as it is now, against the calibration.
class DriftCheck : public ::testing::Test {
 protected:
  void SetUp() override {
    cameras_ = Cluster(NominalCameras(SimRig()), 0, 12);
    sim::BoardPoseOptions po;
    po.num_poses = 6;
    po.seed = 5;
    poses_ = sim::GenerateBoardPoses(cameras_, kBoard, po).world_from_board;
  }
  // Projected corners with 0.1 px noise, as the detector finds them.
  std::vector<BoardDetection> Observe(const std::vector<CalibratedCamera>& actual) const {
    std::mt19937 rng(3);
    std::normal_distribution<double> noise(0.0, 0.1);
    std::vector<BoardDetection> out;
    const auto X = kBoard.CornerPositions();
    for (size_t p = 0; p < poses_.size(); ++p)
      for (const auto& cam : actual) {
        BoardDetection d;
        d.camera_id = cam.id;
        d.view_id = "pose" + std::to_string(p);
        for (int id : sim::VisibleCorners(cam, kBoard, poses_[p])) {
          d.corner_ids.push_back(id);
          d.corners.push_back(*cam.Project(poses_[p] * X[id]) + Eigen::Vector2d(noise(rng), noise(rng)));
        }
        if (d.corner_ids.empty()) d.failure = "not visible";
        out.push_back(d);
      }
    return out;
  }
  std::vector<CalibratedCamera> cameras_;
  std::vector<Rigid3d> poses_;
};

TEST_F(DriftCheck, PassesAnUnmovedRig) {
  const DriftReport r = CheckDriftWithBoard(cameras_, kBoard, Observe(cameras_));
  EXPECT_TRUE(r.Ok()) << r.Summary();
  EXPECT_EQ(r.NumChecked(), static_cast<int>(cameras_.size())) << r.ToJson().dump(1);
  for (const auto& c : r.cameras) EXPECT_LT(c.rms_px, 0.3) << c.camera_id;
}

TEST_F(DriftCheck, FlagsACameraMovedByOneMillimetre) {
  for (const Eigen::Vector3d& dir : {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ()}) {
    std::vector<CalibratedCamera> actual = cameras_;
    CalibratedCamera& moved = actual[4];
    const Eigen::Vector3d centre = moved.Center() + dir;  // 1 mm along a world axis
    moved.cam_from_world.translation = -(moved.cam_from_world.rotation * centre);
    const DriftReport r = CheckDriftWithBoard(cameras_, kBoard, Observe(actual));
    ASSERT_EQ(r.moved.size(), 1u) << r.Summary() << " direction " << dir.transpose();
    EXPECT_EQ(r.moved[0], moved.id);
    EXPECT_NE(r.Summary().find(moved.id), std::string::npos);
  }
}

TEST_F(DriftCheck, FlagsACameraRotatedByATenthOfADegree) {
  std::vector<CalibratedCamera> actual = cameras_;
  CalibratedCamera& turned = actual[7];
  const Eigen::Vector3d centre = turned.Center();
  turned.cam_from_world.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * M_PI / 180, Eigen::Vector3d::UnitY())) * turned.cam_from_world.rotation;
  turned.cam_from_world.translation = -(turned.cam_from_world.rotation * centre);
  const DriftReport r = CheckDriftWithBoard(cameras_, kBoard, Observe(actual));
  ASSERT_EQ(r.moved.size(), 1u) << r.Summary();
  EXPECT_EQ(r.moved[0], turned.id);
}

// A bad detection (half of one view's corners 3.6 px off, as OpenCV 4.6's
// ChArUco interpolation gave on oblique boards) is not a move; the camera's
// other views agree that it stayed.
TEST_F(DriftCheck, ABadDetectionInOneViewIsNotAMove) {
  std::vector<BoardDetection> observed = Observe(cameras_);
  BoardDetection* bad = nullptr;
  for (auto& d : observed)
    if (d.camera_id == cameras_[5].id && d.corner_ids.size() >= 20) bad = &d;
  ASSERT_NE(bad, nullptr);
  for (size_t i = 0; i < bad->corners.size(); i += 2) bad->corners[i] += Eigen::Vector2d(3.0, -2.0);
  const DriftReport r = CheckDriftWithBoard(cameras_, kBoard, observed);
  EXPECT_TRUE(r.Ok()) << r.Summary() << r.ToJson().dump(1);
  EXPECT_EQ(r.cameras[5].num_outlier_views, 1) << r.ToJson().dump(1);
  EXPECT_LT(r.cameras[5].rms_px, 0.3);
  EXPECT_NE(r.cameras[5].note.find("left out as bad detections"), std::string::npos) << r.cameras[5].note;
  for (const auto& c : r.cameras) EXPECT_LT(c.rms_px, 0.3) << c.camera_id;
}

TEST_F(DriftCheck, KnownPoints) {
  std::vector<Eigen::Vector3d> points = {{0, 0, 0}, {20, -10, 5}, {-15, 25, -10}, {30, 30, 30}, {-30, 10, 20}};
  std::vector<CalibratedCamera> actual = cameras_;
  actual[2].cam_from_world.translation += Eigen::Vector3d(1.0, 0, 0);
  std::vector<PointObservation> obs;
  for (const auto& cam : actual)
    for (size_t i = 0; i < points.size(); ++i) obs.push_back({cam.id, static_cast<int>(i), *cam.Project(points[i])});
  const DriftReport r = CheckDriftWithPoints(cameras_, points, obs);
  ASSERT_EQ(r.moved.size(), 1u) << r.Summary();
  EXPECT_EQ(r.moved[0], actual[2].id);
  obs[0].camera_id = "nope";
  EXPECT_THROW(CheckDriftWithPoints(cameras_, points, obs), InputError);
}

// OpenCV's sample stereo images (Debian opencv-doc): 13 left views of a 9x6
// chessboard. Reference: left_intrinsics.yml beside them, written by OpenCV's
// calibration sample over the same 13 images (-w=9 -h=6 -s=0.025 -a=1: fixed
// aspect ratio, flags 2), 5 distortion coefficients.
TEST(OpenCvSampleImages, ChessboardCalibrationMatchesOpenCvsResult) {
  const fs::path dir = "/usr/share/doc/opencv-doc/examples/data";
  if (!fs::exists(dir / "left01.jpg") || !fs::exists(dir / "left_intrinsics.yml"))
    GTEST_SKIP() << "opencv-doc sample images not installed (" << dir << ")";
  const BoardSpec board = ParseBoardSpec("chessboard:9x6:25");
  std::vector<BoardDetection> detections;
  int width = 0, height = 0;
  for (int i = 1; i <= 14; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "left%02d.jpg", i);
    if (!fs::exists(dir / name)) continue;  // left10.jpg is not shipped
    const cv::Mat img = cv::imread((dir / name).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty()) << name;
    BoardDetection d = DetectBoard(img, board);
    ASSERT_TRUE(d.Found()) << name << ": " << d.failure;
    d.camera_id = "left";
    d.view_id = name;
    detections.push_back(d);
    width = img.cols;
    height = img.rows;
  }
  ASSERT_EQ(detections.size(), 13u);
  RigCalibrationOptions options;
  options.fix_aspect_ratio = true;  // as the reference (flags 2)
  options.drop_outliers = false;
  options.loss_scale_px = 1e3;  // plain least squares, as cv::calibrateCamera
  const RigCalibrationResult r = CalibrateRig({{"left", width, height, std::nullopt, std::nullopt}}, board, detections, options);
  ASSERT_EQ(r.cameras.size(), 1u);

  cv::FileStorage fsr((dir / "left_intrinsics.yml").string(), cv::FileStorage::READ);
  cv::Mat K, D;
  fsr["camera_matrix"] >> K;
  fsr["distortion_coefficients"] >> D;
  const double ref_rms = static_cast<double>(fsr["avg_reprojection_error"]);
  CalibratedCamera ref{"ref", width, height, {}, {}};
  ref.intrinsics.fx = K.at<double>(0, 0);
  ref.intrinsics.fy = K.at<double>(1, 1);
  ref.intrinsics.cx = K.at<double>(0, 2);
  ref.intrinsics.cy = K.at<double>(1, 2);
  for (int i = 0; i < 5; ++i) ref.intrinsics.dist.push_back(D.at<double>(i));
  const CameraIntrinsics& k = r.cameras[0].intrinsics;

  // OpenCV's solver on the same corners, same model and flags.
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  for (const auto& d : detections) {
    obj.emplace_back();
    img.emplace_back();
    for (size_t i = 0; i < d.corner_ids.size(); ++i) {
      const Eigen::Vector3d p = board.CornerPositions()[d.corner_ids[i]];
      obj.back().emplace_back(p.x(), p.y(), 0.f);
      img.back().emplace_back(d.corners[i].x(), d.corners[i].y());
    }
  }
  cv::Mat K2 = cv::Mat::eye(3, 3, CV_64F), D2;
  std::vector<cv::Mat> rv, tv;
  const double cv_rms = cv::calibrateCamera(obj, img, cv::Size(width, height), K2, D2, rv, tv, cv::CALIB_FIX_ASPECT_RATIO);
  CameraIntrinsics same;
  same.fx = K2.at<double>(0, 0);
  same.fy = K2.at<double>(1, 1);
  same.cx = K2.at<double>(0, 2);
  same.cy = K2.at<double>(1, 2);
  for (int i = 0; i < 5; ++i) same.dist.push_back(D2.at<double>(i));

  // The lens models as wholes: a pixel through the other model's ray back into
  // ours (the coefficients trade off against each other), over the part of the
  // image the board covered and over the whole image.
  Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
  for (const auto& d : detections)
    for (const auto& c : d.corners) lo = lo.cwiseMin(c), hi = hi.cwiseMax(c);
  const auto difference = [&](const CameraIntrinsics& other, bool covered_only) {
    double worst = 0;
    for (int y = 0; y < height; y += 10)
      for (int x = 0; x < width; x += 10) {
        const Eigen::Vector2d px(x, y);
        if (covered_only && (px.x() < lo.x() || px.y() < lo.y() || px.x() > hi.x() || px.y() > hi.y())) continue;
        const Eigen::Vector2d nrm = other.Normalize(px);
        worst = std::max(worst, (k.Project(Eigen::Vector3d(nrm.x(), nrm.y(), 1.0)) - px).norm());
      }
    return worst;
  };
  const auto print = [](const char* who, const CameraIntrinsics& c, double rms) {
    std::cout << "  " << who << ": fx " << c.fx << " fy " << c.fy << " cx " << c.cx << " cy " << c.cy << " dist ["
              << c.dist[0] << ", " << c.dist[1] << ", " << c.dist[2] << ", " << c.dist[3] << ", " << c.dist[4]
              << "] rms " << rms << " px\n";
  };
  std::cout << "opencv-doc left01..14 (13 views, 9x6 chessboard):\n";
  print("ours (CalibrateRig)", k, r.rms_px);
  print("cv::calibrateCamera, same corners", same, cv_rms);
  print("left_intrinsics.yml", ref.intrinsics, ref_rms);
  std::cout << "  model difference, max px: vs calibrateCamera " << difference(same, true) << " (board area), "
            << difference(same, false) << " (whole image); vs left_intrinsics.yml " << difference(ref.intrinsics, true)
            << " (board area), " << difference(ref.intrinsics, false) << " (whole image)\n";
  // Same input, same model: the two solvers agree.
  EXPECT_NEAR(k.fx / same.fx, 1.0, 1e-4);
  EXPECT_NEAR(r.rms_px, cv_rms, 1e-3);
  EXPECT_LT(difference(same, false), 0.05);
  // OpenCV's shipped result (an older detector on the same images).
  EXPECT_NEAR(k.fx / ref.intrinsics.fx, 1.0, 0.005);
  EXPECT_NEAR(k.fy / ref.intrinsics.fy, 1.0, 0.005);
  EXPECT_NEAR(k.cx, ref.intrinsics.cx, 2.0);
  EXPECT_NEAR(k.cy, ref.intrinsics.cy, 2.0);
  EXPECT_LT(difference(ref.intrinsics, true), 1.0);
  EXPECT_NEAR(r.rms_px, ref_rms, 0.1);
}

}  // namespace
}  // namespace hs::capture
