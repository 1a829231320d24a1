// The per-scan drift check on synthetic COLMAP tracks: points on a hand-sized
// sphere seen by the sim-50 rig, observed with 0.2 px noise in images
// downscaled as the reconstruction has COLMAP see them; one camera knocked a
// little (its observations stay in the tracks) or a lot (COLMAP's filter drops
// them), against the calibration it was knocked away from.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <map>
#include <random>

#include "core/error.h"
#include "reconstruct/rig_drift.h"
#include "tests/reconstruct/synthetic_scene.h"

namespace hs::reconstruct {
namespace {

constexpr double kScale = 1100.0 / 1640.0;  // COLMAP's image width / full size (sim-50)

CalibratedCamera Knocked(const CalibratedCamera& c, double degrees) {
  CalibratedCamera k = c;
  const Eigen::Quaterniond turn(Eigen::AngleAxisd(degrees * M_PI / 180, Eigen::Vector3d::UnitY()));
  k.cam_from_world = Rigid3d(turn * c.cam_from_world.rotation, turn * c.cam_from_world.translation);
  return k;
}

struct Scene {
  ColmapModel model;
  std::vector<VerifiedMatches> matches;
  std::vector<std::string> names;
};

// `truth`: the cameras as they really are; observations farther than
// `filter_px` from the point COLMAP would triangulate from the calibration are
// dropped from the tracks, as COLMAP's filter does (the keypoints stay).
Scene Observe(const std::vector<CalibratedCamera>& calibration, const std::vector<CalibratedCamera>& truth,
              double filter_px = 2.0) {
  Scene s;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.2);
  std::uniform_real_distribution<double> u(-1, 1);
  for (size_t i = 0; i < truth.size(); ++i) {
    ColmapImage im;
    im.image_id = static_cast<int>(i + 1);
    im.camera_id = static_cast<int>(i + 1);
    im.name = truth[i].id + ".png";
    s.model.images[im.image_id] = im;
    s.model.cameras[im.camera_id] = {im.camera_id, "OPENCV", static_cast<int>(std::lround(truth[i].width * kScale)),
                                     static_cast<int>(std::lround(truth[i].height * kScale)), {}};
    s.names.push_back(im.name);
  }
  std::map<std::pair<int, int>, std::vector<std::pair<int, int>>> pairs;  // (image 1, image 2) -> keypoints
  for (long p = 0; p < 6000; ++p) {
    Eigen::Vector3d dir(u(rng), u(rng), u(rng));
    if (dir.norm() > 1 || dir.norm() < 0.1) continue;
    const Eigen::Vector3d x = 40.0 * dir.normalized();
    ColmapPoint point;
    point.point3d_id = p;
    point.xyz = x;
    std::vector<std::pair<int, int>> seen;  // (image id, keypoint): every view matches every other
    for (size_t i = 0; i < truth.size(); ++i) {
      // Visible: in the image and on the side of the sphere that faces the camera.
      if ((truth[i].Center() - x).dot(x) <= 0) continue;
      const auto pixel = truth[i].Project(x);
      if (!pixel || !truth[i].InImage(*pixel, 5)) continue;
      const Eigen::Vector2d observed = *pixel + Eigen::Vector2d(noise(rng), noise(rng));
      ColmapImage& im = s.model.images[static_cast<int>(i + 1)];
      const auto predicted = calibration[i].Project(x);
      const bool kept = predicted && (*predicted - observed).norm() <= filter_px;
      im.points2d.push_back({(observed + Eigen::Vector2d::Constant(0.5)) * kScale, kept ? p : -1});
      if (kept) point.track.push_back({im.image_id, static_cast<int>(im.points2d.size() - 1)});
      for (const auto& [other, k] : seen) pairs[{other, im.image_id}].emplace_back(k, static_cast<int>(im.points2d.size() - 1));
      seen.emplace_back(im.image_id, static_cast<int>(im.points2d.size() - 1));
    }
    if (point.track.size() >= 2) {
      s.model.points[p] = point;
    } else {  // no point: its observations are untriangulated features
      for (const auto& t : point.track) s.model.images[t.image_id].points2d[t.point2d_idx].point3d_id = -1;
    }
  }
  for (auto& [ids, m] : pairs) s.matches.push_back({ids.first, ids.second, std::move(m)});
  return s;
}

const std::vector<CalibratedCamera>& Rig() {
  static const auto cameras = testing::RigCameras(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  return cameras;
}

TEST(RigDrift, AnUnmovedRigAgrees) {
  const Scene s = Observe(Rig(), Rig());
  const RigDriftReport r = CheckRigDrift(s.model, s.matches, Rig(), s.names);
  EXPECT_TRUE(r.Ok()) << r.Summary();
  int checked = 0;
  double worst = 0;
  for (const auto& c : r.cameras) {
    checked += c.checked;
    worst = std::max(worst, c.median_px);
  }
  EXPECT_EQ(checked, 50);
  EXPECT_LT(worst, 0.4);  // 0.2 px noise per coordinate
  EXPECT_EQ(r.Summary(), "no camera moved");
}

TEST(RigDrift, ACameraTurnedATenthOfADegreeIsTheOneFound) {
  std::vector<CalibratedCamera> truth = Rig();
  truth[17] = Knocked(truth[17], 0.1);  // 3.5 px at this rig's focal length (1980 px): COLMAP drops most of its observations
  const Scene s = Observe(Rig(), truth);
  const RigDriftReport r = CheckRigDrift(s.model, s.matches, Rig(), s.names);
  ASSERT_EQ(r.moved, std::vector<std::string>{truth[17].id}) << r.Summary();
  const CameraAgreement& c = r.cameras[17];
  EXPECT_GT(c.median_px, 3.0);
  EXPECT_LT(c.observations, c.keypoints / 4);
  EXPECT_NE(r.Summary().find("matched points reproject"), std::string::npos) << r.Summary();
  for (size_t i = 0; i < r.cameras.size(); ++i)
    if (i != 17) {
      EXPECT_LT(r.cameras[i].median_px, 0.6) << r.cameras[i].camera_id;  // leave-one-out: not pulled by cam17
    }
}

TEST(RigDrift, CamerasKnockedFarAreFoundThoughCOLMAPDroppedTheirObservations) {
  std::vector<CalibratedCamera> truth = Rig();
  truth[31] = Knocked(truth[31], 0.5);
  truth[4] = Knocked(truth[4], -0.3);
  const Scene s = Observe(Rig(), truth);
  const RigDriftReport r = CheckRigDrift(s.model, s.matches, Rig(), s.names);
  ASSERT_EQ(r.moved.size(), 2u) << r.Summary();
  EXPECT_TRUE(r.cameras[31].moved);
  EXPECT_TRUE(r.cameras[4].moved);
  EXPECT_GT(r.cameras[31].median_px, 10.0);  // 0.5 degrees: 17 px
  EXPECT_EQ(r.cameras[31].observations, 0);  // COLMAP kept none of its features in a track
  EXPECT_EQ(r.moved[0], truth[31].id);       // worst first
  const nlohmann::json j = r.ToJson();
  EXPECT_EQ(j["moved"].size(), 2u);
  EXPECT_TRUE(j["cameras"][31]["moved"].get<bool>());
}

TEST(RigDrift, CamerasWithoutEnoughFeaturesAreUncheckedAndBadOptionsRefused) {
  const Scene s = Observe(Rig(), Rig());
  std::vector<std::string> names = s.names;
  names[9] = "not-in-the-model.png";
  const RigDriftReport r = CheckRigDrift(s.model, s.matches, Rig(), names);
  EXPECT_FALSE(r.cameras[9].checked);
  EXPECT_FALSE(r.cameras[9].moved);
  EXPECT_EQ(r.cameras[9].reason, "image not in COLMAP's model");
  RigDriftOptions bad;
  bad.max_median_px = 0;
  EXPECT_THROW(CheckRigDrift(s.model, s.matches, Rig(), s.names, bad), InputError);
}

}  // namespace
}  // namespace hs::reconstruct
