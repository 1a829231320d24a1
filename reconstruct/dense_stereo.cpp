#include "reconstruct/dense_stereo.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <unordered_map>

#include "core/error.h"
#include "core/timing.h"

namespace hs::reconstruct {
namespace {

using Clock = std::chrono::steady_clock;
// The camera as seen in an image resized by `scale` (pixel centres stay centres).
CalibratedCamera Scaled(const CalibratedCamera& c, const cv::Size& size) {
  CalibratedCamera s = c;
  s.width = size.width;
  s.height = size.height;
  const double sx = static_cast<double>(size.width) / c.width, sy = static_cast<double>(size.height) / c.height;
  s.intrinsics.fx *= sx;
  s.intrinsics.fy *= sy;
  s.intrinsics.cx = (c.intrinsics.cx + 0.5) * sx - 0.5;
  s.intrinsics.cy = (c.intrinsics.cy + 0.5) * sy - 0.5;
  return s;
}

struct ScaledView {
  CalibratedCamera camera;  // at the matching scale
  cv::Mat image;
};

// A view's depth and the world points behind it, at the matching scale.
struct PointMap {
  cv::Mat depth;   // CV_32F, 0 = none
  cv::Mat points;  // CV_32FC3, world
};

cv::Mat ToCv(const Eigen::Matrix3d& m) {
  cv::Mat out(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

// Matches reference `a` against partner `b` and splats the result into a's point map.
void MatchPair(const ScaledView& a, const ScaledView& b, const WorkingVolume& volume,
               const DenseStereoOptions& options, PointMap& out) {
  const Eigen::Vector3d ca = a.camera.Center(), cb = b.camera.Center();
  const double baseline = (cb - ca).norm();
  const Eigen::Vector3d x = (cb - ca) / baseline;
  const Eigen::Vector3d z0 = (a.camera.ViewDirection() + b.camera.ViewDirection()).normalized();
  const Eigen::Vector3d y = z0.cross(x).normalized();
  const Eigen::Vector3d z = x.cross(y);
  Eigen::Matrix3d rect_from_world;
  rect_from_world.row(0) = x;
  rect_from_world.row(1) = y;
  rect_from_world.row(2) = z;

  const int W = a.camera.width, H = a.camera.height;
  const double f = 0.25 * (a.camera.intrinsics.fx + a.camera.intrinsics.fy + b.camera.intrinsics.fx +
                           b.camera.intrinsics.fy);
  const Eigen::Vector3d pc = rect_from_world * (volume.center - ca);
  if (pc.z() <= volume.radius * 0.5) return;  // the volume is not in front of this pair
  const double cy = (H - 1) / 2.0 - f * pc.y() / pc.z();
  const double cxa = (W - 1) / 2.0 - f * pc.x() / pc.z();
  const double cxb = (W - 1) / 2.0 - f * (pc.x() - baseline) / pc.z();
  const double offset = cxa - cxb;  // disparity = f B / Z + offset
  const double z_near = std::max(pc.z() - volume.radius, 0.25 * pc.z()), z_far = pc.z() + volume.radius;
  const int min_disp = static_cast<int>(std::floor(f * baseline / z_far + offset)) - 2;
  const int max_disp = static_cast<int>(std::ceil(f * baseline / z_near + offset)) + 2;
  const int num_disp = std::max(16, ((max_disp - min_disp + 15) / 16) * 16);

  cv::Mat rectified[2];
  const ScaledView* views[2] = {&a, &b};
  const double cxs[2] = {cxa, cxb};
  for (int k = 0; k < 2; ++k) {
    const auto& cam = views[k]->camera;
    const Eigen::Matrix3d rect_from_cam = rect_from_world * cam.cam_from_world.rotation.toRotationMatrix().transpose();
    const cv::Matx33d K(cam.intrinsics.fx, 0, cam.intrinsics.cx, 0, cam.intrinsics.fy, cam.intrinsics.cy, 0, 0, 1);
    const cv::Matx33d P(f, 0, cxs[k], 0, f, cy, 0, 0, 1);
    cv::Mat map1, map2;
    cv::initUndistortRectifyMap(K, cam.intrinsics.dist, ToCv(rect_from_cam), P, cv::Size(W, H), CV_16SC2, map1, map2);
    cv::remap(views[k]->image, rectified[k], map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  }

  const int bs = options.block_size;
  auto sgbm = cv::StereoSGBM::create(min_disp, num_disp, bs, 8 * bs * bs, 32 * bs * bs, 1, 63,
                                     options.uniqueness_ratio, 100, 2, cv::StereoSGBM::MODE_SGBM_3WAY);
  cv::Mat disparity;
  sgbm->compute(rectified[0], rectified[1], disparity);

  const Eigen::Matrix3d world_from_rect = rect_from_world.transpose();
  const int invalid = (min_disp - 1) * 16;
  for (int v = 0; v < H; ++v) {
    const short* d = disparity.ptr<short>(v);
    const uint8_t* g = rectified[0].ptr<uint8_t>(v);
    for (int u = 0; u < W; ++u) {
      if (d[u] <= invalid || g[u] < options.min_intensity) continue;
      const double disp = d[u] / 16.0 - offset;
      if (disp <= 0) continue;
      const double Z = f * baseline / disp;
      const Eigen::Vector3d p_world = world_from_rect * Eigen::Vector3d((u - cxa) * Z / f, (v - cy) * Z / f, Z) + ca;
      if ((p_world - volume.center).norm() > volume.radius) continue;
      const Eigen::Vector3d p_cam = a.camera.cam_from_world * p_world;
      const auto px = a.camera.Project(p_world);
      if (!px) continue;
      const int iu = static_cast<int>(std::lround(px->x())), iv = static_cast<int>(std::lround(px->y()));
      if (iu < 0 || iv < 0 || iu >= W || iv >= H) continue;
      float& depth = out.depth.at<float>(iv, iu);
      cv::Vec3f& point = out.points.at<cv::Vec3f>(iv, iu);
      if (depth == 0) {
        depth = static_cast<float>(p_cam.z());
        point = cv::Vec3f(p_world.x(), p_world.y(), p_world.z());
      } else if (depth > 0) {
        if (std::abs(depth - p_cam.z()) < options.consistency_mm) {  // two pairs agree: average
          depth = 0.5f * (depth + static_cast<float>(p_cam.z()));
          point = 0.5f * (point + cv::Vec3f(p_world.x(), p_world.y(), p_world.z()));
        } else {
          depth = -1;  // the pairs disagree: no depth here
        }
      }
    }
  }
}

struct VoxelKey {
  int x, y, z;
  bool operator==(const VoxelKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct VoxelHash {
  size_t operator()(const VoxelKey& k) const {
    return (static_cast<size_t>(k.x) * 73856093u) ^ (static_cast<size_t>(k.y) * 19349663u) ^
           (static_cast<size_t>(k.z) * 83492791u);
  }
};
struct VoxelSum {
  Eigen::Vector3d position = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::Zero();
  int count = 0;
};

}  // namespace

void DenseStereoOptions::Check() const {
  if (!(scale > 0.1 && scale <= 1)) throw InputError(Concat("dense stereo: scale must be in (0.1, 1] (got ", scale, ")"));
  if (pairs_per_camera < 1) throw InputError("dense stereo: pairs_per_camera must be >= 1");
  if (!(min_pair_angle_degrees >= 0 && max_pair_angle_degrees > min_pair_angle_degrees && max_pair_angle_degrees < 90))
    throw InputError("dense stereo: need 0 <= min_pair_angle_degrees < max_pair_angle_degrees < 90");
  if (block_size < 1 || block_size % 2 == 0 || block_size > 21)
    throw InputError(Concat("dense stereo: block_size must be odd and in 1..21 (got ", block_size, ")"));
  if (!(consistency_mm > 0)) throw InputError("dense stereo: consistency_mm must be > 0");
  if (min_consistent_views < 0) throw InputError("dense stereo: min_consistent_views must be >= 0");
  if (max_check_views < min_consistent_views) throw InputError("dense stereo: max_check_views must be >= min_consistent_views");
  if (!(fusion_cell_mm > 0)) throw InputError("dense stereo: fusion_cell_mm must be > 0");
}

nlohmann::json DenseResult::ToJson() const {
  nlohmann::json j;
  j["points"] = points.NumPoints();
  j["pairs"] = num_pairs;
  j["seconds_matching"] = seconds_matching;
  j["seconds_fusion"] = seconds_fusion;
  for (const auto& [id, n] : points_per_camera) j["points_per_camera"][id] = n;
  return j;
}

std::vector<std::vector<int>> SelectStereoPartners(const std::vector<CalibratedCamera>& cameras,
                                                   const DenseStereoOptions& options) {
  const double cmin = std::cos(options.max_pair_angle_degrees * M_PI / 180);
  const double cmax = std::cos(options.min_pair_angle_degrees * M_PI / 180);
  std::vector<std::vector<int>> partners(cameras.size());
  for (size_t i = 0; i < cameras.size(); ++i) {
    std::vector<std::pair<double, int>> candidates;
    for (size_t j = 0; j < cameras.size(); ++j) {
      if (j == i) continue;
      const double c = cameras[i].ViewDirection().dot(cameras[j].ViewDirection());
      if (c >= cmin && c <= cmax) candidates.emplace_back(-c, static_cast<int>(j));
    }
    std::sort(candidates.begin(), candidates.end());
    // Spread the partners around the reference: skip a candidate whose baseline
    // direction is close to one already chosen (a second view along the same
    // epipolar direction adds little).
    std::vector<Eigen::Vector3d> chosen_dirs;
    for (const auto& [neg_cos, j] : candidates) {
      if (static_cast<int>(partners[i].size()) >= options.pairs_per_camera) break;
      const Eigen::Vector3d dir = (cameras[j].Center() - cameras[i].Center()).normalized();
      bool similar = false;
      for (const auto& d : chosen_dirs) similar |= std::abs(d.dot(dir)) > 0.8;
      if (similar) continue;
      chosen_dirs.push_back(dir);
      partners[i].push_back(j);
    }
  }
  return partners;
}

DenseResult ComputeDenseCloud(const std::vector<StereoView>& views, const WorkingVolume& volume,
                              const DenseStereoOptions& options) {
  options.Check();
  if (views.size() < 2) throw InputError(Concat("dense stereo: need at least 2 views, got ", views.size()));
  if (!(volume.radius > 0)) throw InputError("dense stereo: working volume radius must be > 0");
  for (const auto& v : views) {
    if (v.image.empty() || v.image.type() != CV_8UC1)
      throw InputError(Concat("dense stereo: camera ", v.camera.id, ": image must be 8-bit grey"));
    if (v.image.cols != v.camera.width || v.image.rows != v.camera.height)
      throw InputError(Concat("dense stereo: camera ", v.camera.id, ": image is ", v.image.cols, "x", v.image.rows,
                              ", its calibration is ", v.camera.width, "x", v.camera.height));
  }
  const auto start = Clock::now();
  const int n = static_cast<int>(views.size());
  std::vector<ScaledView> scaled(n);
  std::vector<CalibratedCamera> cameras;
  for (const auto& v : views) cameras.push_back(v.camera);
  if (options.num_threads > 0) omp_set_num_threads(options.num_threads);
#pragma omp parallel for schedule(dynamic)
  for (int i = 0; i < n; ++i) {
    const cv::Size size(static_cast<int>(std::lround(views[i].camera.width * options.scale)),
                        static_cast<int>(std::lround(views[i].camera.height * options.scale)));
    if (options.scale == 0.5) cv::pyrDown(views[i].image, scaled[i].image, size);
    else if (options.scale == 1) scaled[i].image = views[i].image;
    else cv::resize(views[i].image, scaled[i].image, size, 0, 0, cv::INTER_AREA);
    scaled[i].camera = Scaled(views[i].camera, size);
  }

  const auto partners = SelectStereoPartners(cameras, options);
  std::vector<PointMap> maps(n);
  DenseResult result;
  for (int i = 0; i < n; ++i) result.num_pairs += static_cast<int>(partners[i].size());
#pragma omp parallel for schedule(dynamic)
  for (int i = 0; i < n; ++i) {
    const auto& cam = scaled[i].camera;
    maps[i].depth = cv::Mat::zeros(cam.height, cam.width, CV_32F);
    maps[i].points = cv::Mat::zeros(cam.height, cam.width, CV_32FC3);
    for (int j : partners[i]) MatchPair(scaled[i], scaled[j], volume, options, maps[i]);
  }
  result.seconds_matching = SecondsSince(start);

  // Fusion: keep a point where enough other cameras measured the same depth,
  // average it with theirs, and pool everything in voxels of about one pixel.
  const auto fusion_start = Clock::now();
  double footprint = 0;
  for (const auto& v : scaled)
    footprint += (v.camera.Center() - volume.center).norm() / v.camera.intrinsics.fx;
  footprint /= n;
  const double cell = std::max(options.fusion_cell_mm, footprint);
  // The cameras that can confirm a reference camera's depths: its nearest by viewing direction.
  std::vector<std::vector<int>> check(n);
  for (int i = 0; i < n; ++i) {
    std::vector<std::pair<double, int>> order;
    for (int k = 0; k < n; ++k)
      if (k != i) order.emplace_back(-cameras[i].ViewDirection().dot(cameras[k].ViewDirection()), k);
    std::sort(order.begin(), order.end());
    for (int k = 0; k < std::min<int>(options.max_check_views, order.size()); ++k)
      if (-order[k].first > 0) check[i].push_back(order[k].second);
  }
  std::vector<std::unordered_map<VoxelKey, VoxelSum, VoxelHash>> partial(n);
  std::vector<int> kept(n, 0);
#pragma omp parallel for schedule(dynamic)
  for (int i = 0; i < n; ++i) {
    const auto& cam = scaled[i].camera;
    const cv::Mat& depth = maps[i].depth;
    const cv::Mat& points = maps[i].points;
    const Eigen::Vector3d centre = cam.Center();
    for (int v = 1; v + 1 < cam.height; ++v) {
      for (int u = 1; u + 1 < cam.width; ++u) {
        if (depth.at<float>(v, u) <= 0) continue;
        const cv::Vec3f q = points.at<cv::Vec3f>(v, u);
        const Eigen::Vector3d p(q[0], q[1], q[2]);
        Eigen::Vector3d sum = p;
        int agree = 0;
        for (int k : check[i]) {
          const auto& other = scaled[k].camera;
          const Eigen::Vector3d pk = other.cam_from_world * p;
          if (pk.z() <= 0) continue;
          const Eigen::Vector2d px = other.intrinsics.Project(pk);
          const int ku = static_cast<int>(std::lround(px.x())), kv = static_cast<int>(std::lround(px.y()));
          if (ku < 0 || kv < 0 || ku >= other.width || kv >= other.height) continue;
          const float dk = maps[k].depth.at<float>(kv, ku);
          if (dk <= 0 || std::abs(dk - pk.z()) > options.consistency_mm) continue;
          const cv::Vec3f r = maps[k].points.at<cv::Vec3f>(kv, ku);
          sum += Eigen::Vector3d(r[0], r[1], r[2]);
          ++agree;
        }
        if (agree < options.min_consistent_views) continue;
        // Normal from the neighbouring pixels of this depth map.
        const auto at = [&](int du, int dv) -> std::optional<Eigen::Vector3d> {
          if (depth.at<float>(v + dv, u + du) <= 0) return std::nullopt;
          const cv::Vec3f r = points.at<cv::Vec3f>(v + dv, u + du);
          return Eigen::Vector3d(r[0], r[1], r[2]);
        };
        const auto l = at(-1, 0), r = at(1, 0), t = at(0, -1), b = at(0, 1);
        if (!l || !r || !t || !b) continue;
        Eigen::Vector3d normal = (*r - *l).cross(*b - *t);
        if (normal.norm() < 1e-12) continue;
        normal.normalize();
        if (normal.dot(centre - p) < 0) normal = -normal;
        const Eigen::Vector3d fused = sum / (agree + 1);
        const VoxelKey key{static_cast<int>(std::floor(fused.x() / cell)), static_cast<int>(std::floor(fused.y() / cell)),
                           static_cast<int>(std::floor(fused.z() / cell))};
        VoxelSum& s = partial[i][key];
        s.position += fused;
        s.normal += normal;
        ++s.count;
        ++kept[i];
      }
    }
  }
  std::unordered_map<VoxelKey, VoxelSum, VoxelHash> grid;
  for (auto& m : partial)
    for (auto& [key, s] : m) {
      VoxelSum& g = grid[key];
      g.position += s.position;
      g.normal += s.normal;
      g.count += s.count;
    }
  result.points.positions.resize(static_cast<Eigen::Index>(grid.size()), 3);
  result.points.normals.resize(static_cast<Eigen::Index>(grid.size()), 3);
  Eigen::Index row = 0;
  for (const auto& [key, s] : grid) {
    if (s.normal.norm() < 1e-9) continue;
    result.points.positions.row(row) = (s.position / s.count).transpose();
    result.points.normals.row(row) = s.normal.normalized().transpose();
    ++row;
  }
  result.points.positions.conservativeResize(row, 3);
  result.points.normals.conservativeResize(row, 3);
  for (int i = 0; i < n; ++i) {
    result.points_per_camera.emplace_back(views[i].camera.id, kept[i]);
    result.depth_maps.push_back({views[i].camera.id, maps[i].depth, options.scale});
  }
  result.seconds_fusion = SecondsSince(fusion_start);
  return result;
}

}  // namespace hs::reconstruct
