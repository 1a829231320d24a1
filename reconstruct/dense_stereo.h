#pragma once
// CPU dense stereo for a calibrated rig (COLMAP's patch-match needs CUDA,
// which Debian's build lacks). Each camera is paired with its neighbours; a
// pair is rectified with our own rotation (baseline along x, so vertical and
// horizontal neighbours work alike), matched by OpenCV's semi-global block
// matching, and its disparities become a depth map of the reference camera.
// The depth maps are then checked against each other: a point is kept only
// where at least `min_consistent_views` other cameras see the same depth.
//
//   DenseResult dense = ComputeDenseCloud(views, DenseStereoOptions{});
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera_model.h"
#include "core/mesh.h"

namespace hs::reconstruct {

struct StereoView {
  CalibratedCamera camera;
  cv::Mat image;  // 8-bit grey, camera.width x camera.height
};

// Where to look for the surface: a ball around the object.
struct WorkingVolume {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 130;  // mm
};

struct DenseStereoOptions {
  double scale = 0.5;               // images are matched at this fraction of their size
  int pairs_per_camera = 2;         // stereo partners per reference camera
  double min_pair_angle_degrees = 8;   // partner's optical axis at least this far...
  double max_pair_angle_degrees = 40;  // ...and at most this far from the reference's
  int block_size = 5;               // SGBM matching window, px (odd)
  int uniqueness_ratio = 8;         // SGBM: best cost must beat the second by this %
  int min_intensity = 35;           // grey level below which a pixel is background (dark rig interior)
  double consistency_mm = 0.4;      // depths agree when within this (along the ray)
  int min_consistent_views = 2;     // other cameras that must agree for a point to be kept
  int max_check_views = 12;         // cameras checked for agreement: the nearest by viewing direction
  double fusion_cell_mm = 0.4;      // fused points are pooled in cells of this size (at least the pixel footprint)
  int num_threads = 0;              // 0: OpenMP default
  void Check() const;
};

struct DepthMap {
  std::string camera_id;
  cv::Mat depth;  // CV_32F at the matching scale, 0 = no depth; z in the camera frame, mm
  double scale = 1;
};

struct DenseResult {
  PointCloud points;                   // fused points with normals towards the cameras, world frame
  std::vector<DepthMap> depth_maps;
  std::vector<std::pair<std::string, int>> points_per_camera;  // kept points whose reference is this camera
  int num_pairs = 0;
  double seconds_matching = 0, seconds_fusion = 0;
  nlohmann::json ToJson() const;
};

// Per reference camera, its stereo partners (indices into `cameras`).
std::vector<std::vector<int>> SelectStereoPartners(const std::vector<CalibratedCamera>& cameras,
                                                   const DenseStereoOptions& options);

// InputError when fewer than 2 views, an image does not match its camera, or options are bad.
DenseResult ComputeDenseCloud(const std::vector<StereoView>& views, const WorkingVolume& volume,
                              const DenseStereoOptions& options = {});

}  // namespace hs::reconstruct
