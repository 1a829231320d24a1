// Dense stereo on a textured sphere seen by neighbouring cameras of the sim-50 rig.
#include "reconstruct/dense_stereo.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "core/error.h"
#include "tests/reconstruct/synthetic_scene.h"

namespace hs::reconstruct {
namespace {

std::vector<StereoView> SphereViews(int count, const testing::SphereScene& scene) {
  const auto all = testing::RigCameras(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  std::vector<std::pair<double, int>> order;
  for (size_t i = 0; i < all.size(); ++i) order.emplace_back(-all[20].ViewDirection().dot(all[i].ViewDirection()), i);
  std::sort(order.begin(), order.end());
  std::vector<StereoView> views(count);
#pragma omp parallel for
  for (int k = 0; k < count; ++k) {
    const auto& cam = all[order[k].second];
    views[k] = {cam, testing::RenderSphere(scene, cam, 1, k + 1)};
  }
  return views;
}

TEST(DenseStereo, SphereSurfaceWithinATenthOfAMillimetre) {
  const testing::SphereScene scene;
  const auto views = SphereViews(8, scene);
  WorkingVolume volume;
  volume.radius = 80;
  const DenseResult dense = ComputeDenseCloud(views, volume);
  const int n = dense.points.NumPoints();
  ASSERT_GT(n, 20000);
  std::vector<double> errors(n);
  double normal_dot = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = dense.points.positions.row(i).transpose() - scene.center;
    errors[i] = std::abs(p.norm() - scene.radius);
    normal_dot += dense.points.normals.row(i).dot(p.normalized());
  }
  std::sort(errors.begin(), errors.end());
  double mean = 0;
  for (double e : errors) mean += e;
  mean /= n;
  const double p95 = errors[static_cast<size_t>(0.95 * (n - 1))];
  std::cout << "dense: " << n << " points from " << dense.num_pairs << " pairs, mean |r - R| " << mean
            << " mm, p95 " << p95 << " mm, normals . radial " << normal_dot / n << ", matching "
            << dense.seconds_matching << " s, fusion " << dense.seconds_fusion << " s\n";
  EXPECT_LT(mean, 0.1);
  EXPECT_LT(p95, 0.3);
  EXPECT_GT(normal_dot / n, 0.9);
}

TEST(DenseStereo, PartnersAreNeighboursInDifferentDirections) {
  const auto all = testing::RigCameras(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  DenseStereoOptions options;
  const auto partners = SelectStereoPartners(all, options);
  int total = 0;
  for (size_t i = 0; i < all.size(); ++i) {
    total += static_cast<int>(partners[i].size());
    for (int j : partners[i]) {
      const double angle = std::acos(all[i].ViewDirection().dot(all[j].ViewDirection())) * 180 / M_PI;
      EXPECT_GE(angle, options.min_pair_angle_degrees);
      EXPECT_LE(angle, options.max_pair_angle_degrees);
    }
  }
  EXPECT_GE(total, 90);  // almost every camera gets two partners on the 50-camera rig
}

TEST(DenseStereo, RejectsBadInput) {
  const testing::SphereScene scene;
  auto views = SphereViews(2, scene);
  EXPECT_THROW(ComputeDenseCloud({views[0]}, {}), InputError);
  auto wrong = views;
  wrong[1].image = wrong[1].image(cv::Rect(0, 0, 100, 100)).clone();
  try {
    ComputeDenseCloud(wrong, {});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(views[1].camera.id), std::string::npos) << e.what();
  }
  DenseStereoOptions bad;
  bad.block_size = 4;
  EXPECT_THROW(ComputeDenseCloud(views, {}, bad), InputError);
}

}  // namespace
}  // namespace hs::reconstruct
