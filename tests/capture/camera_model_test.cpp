// core/camera_model against OpenCV's own projectPoints / undistortPoints.
#include "core/camera_model.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <random>

#include "capture/rig.h"
#include "core/error.h"

namespace hs {
namespace {

CameraIntrinsics Lens(std::vector<double> dist) {
  CameraIntrinsics k;
  k.fx = 1980, k.fy = 1975, k.cx = 819.5, k.cy = 615.5;
  k.dist = std::move(dist);
  return k;
}

TEST(CameraModel, ProjectMatchesOpenCv) {
  for (const auto& dist : std::vector<std::vector<double>>{
           {}, {-0.05, 0.02, 0.001, -0.0005}, {-0.05, 0.02, 0.001, -0.0005, 0.01},
           {-0.05, 0.02, 0.001, -0.0005, 0.01, 0.002, -0.001, 0.0005}}) {
    const CameraIntrinsics k = Lens(dist);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.35, 0.35);
    std::vector<cv::Point3d> points;
    for (int i = 0; i < 200; ++i) points.emplace_back(u(rng) * 300, u(rng) * 300, 300.0);
    const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    std::vector<cv::Point2d> pixels;
    cv::projectPoints(points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, k.dist, pixels);
    for (size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector2d px = k.Project({points[i].x, points[i].y, points[i].z});
      EXPECT_NEAR(px.x(), pixels[i].x, 1e-6) << "dist size " << dist.size();
      EXPECT_NEAR(px.y(), pixels[i].y, 1e-6);
      const Eigen::Vector2d n = k.Normalize(px);
      EXPECT_NEAR(n.x(), points[i].x / points[i].z, 1e-9);
      EXPECT_NEAR(n.y(), points[i].y / points[i].z, 1e-9);
    }
  }
}

TEST(CameraModel, CalibratedCameraRoundTripsRays) {
  CalibratedCamera cam{"c", 1640, 1232, Lens({-0.05, 0.02, 0, 0, 0}),
                       capture::LookAt({100, 250, 80}, {0, 0, 0}, {0, 0, 1})};
  EXPECT_NEAR((cam.Center() - Eigen::Vector3d(100, 250, 80)).norm(), 0, 1e-9);
  EXPECT_NEAR((cam.ViewDirection() - Eigen::Vector3d(-100, -250, -80).normalized()).norm(), 0, 1e-12);
  const Eigen::Vector3d p(12, -7, 30);
  const auto px = cam.Project(p);
  ASSERT_TRUE(px);
  EXPECT_TRUE(cam.InImage(*px));
  const Eigen::Vector3d dir = cam.RayDirection(*px);
  const Eigen::Vector3d to_p = (p - cam.Center()).normalized();
  EXPECT_NEAR((dir - to_p).norm(), 0, 1e-9);
  EXPECT_FALSE(cam.Project(cam.Center() - cam.ViewDirection() * 10));
}

TEST(CameraModel, NominalCamerasOfTheSimRig) {
  const auto rig = capture::LoadRigConfig(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  const auto cams = capture::NominalCameras(rig);
  ASSERT_EQ(cams.size(), 50u);
  for (const auto& c : cams) {
    const auto centre = c.Project(Eigen::Vector3d::Zero());
    ASSERT_TRUE(centre) << c.id;
    EXPECT_TRUE(c.InImage(*centre)) << c.id;
  }
}

TEST(CameraModel, CheckNamesTheProblem) {
  CameraIntrinsics k = Lens({1, 2, 3});
  try {
    k.Check("cam03");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam03"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("3 distortion"), std::string::npos);
  }
}

TEST(CameraModel, JsonRoundTripAndOldTruthFiles) {
  const CalibratedCamera cam{"cam07", 1640, 1232, Lens({-0.05, 0.02, 0.001, -0.0005, 0.01}),
                             Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())),
                                     Eigen::Vector3d(10, -20, 300))};
  const nlohmann::json j = CameraToJson(cam);
  EXPECT_TRUE(j["cam_from_world"].contains("rotation_wxyz"));
  EXPECT_EQ(j["center_mm"].size(), 3u);
  const CalibratedCamera back = CameraFromJson(j, "test");
  EXPECT_EQ(back.id, cam.id);
  EXPECT_EQ(back.width, cam.width);
  EXPECT_EQ(back.intrinsics.dist, cam.intrinsics.dist);
  EXPECT_EQ(back.intrinsics.fy, cam.intrinsics.fy);
  EXPECT_EQ(back.cam_from_world.rotation.coeffs(), cam.cam_from_world.rotation.coeffs());  // bit for bit
  EXPECT_EQ(back.cam_from_world.translation, cam.cam_from_world.translation);
  // truth.json before the shared layout: "quaternion_wxyz", "centre_mm".
  nlohmann::json old = j;
  old["cam_from_world"]["quaternion_wxyz"] = old["cam_from_world"]["rotation_wxyz"];
  old["cam_from_world"].erase("rotation_wxyz");
  old["centre_mm"] = old["center_mm"];
  old.erase("center_mm");
  EXPECT_EQ(CameraFromJson(old, "old").cam_from_world.rotation.coeffs(), cam.cam_from_world.rotation.coeffs());
  const auto expect_error = [](nlohmann::json bad, const std::string& fragment) {
    try {
      CameraFromJson(bad, "file.json");
      ADD_FAILURE() << "no error, expected '" << fragment << "'";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("file.json"), std::string::npos) << e.what();
    }
  };
  nlohmann::json bad = j;
  bad.erase("cx");
  expect_error(bad, "field 'cx' is missing");
  bad = j;
  bad["width"] = "wide";
  expect_error(bad, "field 'width' has the wrong type");
  bad = j;
  bad["height"] = 0;
  expect_error(bad, "must be positive");
  bad = j;
  bad["cam_from_world"]["translation_mm"] = {1, 2};
  expect_error(bad, "needs 3 numbers");
  bad = j;
  bad["cam_from_world"]["rotation_wxyz"] = {1, 1, 0, 0};
  expect_error(bad, "unit quaternion");
  expect_error(nlohmann::json::array(), "field 'id' is missing");
}

}  // namespace
}  // namespace hs
