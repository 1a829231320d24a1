#include "reconstruct/rig_drift.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

#include "core/error.h"
#include "core/surface_distance.h"

namespace hs::reconstruct {

namespace {

struct Ray {
  Eigen::Vector3d origin, direction;  // direction normalised
};

// The point nearest to every ray in the least-squares sense, when the rays
// span at least `min_angle` (radians) and the point lies in front of them.
std::optional<Eigen::Vector3d> NearestPoint(const std::vector<Ray>& rays, double min_angle) {
  double widest = 0;
  for (size_t a = 0; a < rays.size(); ++a)
    for (size_t b = a + 1; b < rays.size(); ++b)
      widest = std::max(widest, std::acos(std::clamp(rays[a].direction.dot(rays[b].direction), -1.0, 1.0)));
  if (widest < min_angle) return std::nullopt;
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Ray& r : rays) {
    const Eigen::Matrix3d M = Eigen::Matrix3d::Identity() - r.direction * r.direction.transpose();
    A += M;
    b += M * r.origin;
  }
  const Eigen::Vector3d x = A.ldlt().solve(b);
  for (const Ray& r : rays)
    if ((x - r.origin).dot(r.direction) <= 0) return std::nullopt;
  return x;
}

}  // namespace

void RigDriftOptions::Check() const {
  if (!(max_median_px > 0)) throw InputError("rig drift: max_median_px must be > 0");
  if (min_points < 1) throw InputError("rig drift: min_points must be >= 1");
  if (!(rig_factor >= 1)) throw InputError("rig drift: rig_factor must be >= 1");
  if (!(min_angle_degrees >= 0 && min_angle_degrees < 90)) throw InputError("rig drift: min_angle_degrees must be in [0, 90)");
}

std::string RigDriftReport::Summary() const {
  if (moved.empty()) return "no camera moved";
  std::string s;
  for (const std::string& id : moved)
    for (const auto& c : cameras)
      if (c.camera_id == id) s += (s.empty() ? "" : "; ") + id + " (" + c.reason + ")";
  return s;
}

nlohmann::json RigDriftReport::ToJson() const {
  nlohmann::json j = {{"moved", moved}, {"rig_median_px", rig_median_px}, {"threshold_px", threshold_px},
                      {"cameras", nlohmann::json::array()}};
  for (const auto& c : cameras)
    j["cameras"].push_back({{"id", c.camera_id}, {"keypoints", c.keypoints}, {"observations", c.observations},
                            {"points", c.points}, {"median_px", c.median_px}, {"p90_px", c.p90_px},
                            {"checked", c.checked}, {"moved", c.moved}, {"reason", c.reason}});
  return j;
}

RigDriftReport CheckRigDrift(const ColmapModel& model, const std::vector<VerifiedMatches>& matches,
                             const std::vector<CalibratedCamera>& cameras, const std::vector<std::string>& image_names,
                             const RigDriftOptions& options) {
  options.Check();
  HS_CHECK(image_names.size() == cameras.size(), "rig drift: one image name per camera");
  const int n = static_cast<int>(cameras.size());
  std::map<std::string, int> index_of_name;
  for (int i = 0; i < n; ++i) index_of_name[image_names[i]] = i;
  std::map<int, int> camera_of_image;  // COLMAP image id -> index into cameras
  std::vector<const ColmapImage*> image_of(n, nullptr);
  std::vector<double> scale(n, 1.0);  // COLMAP pixels per full-size pixel
  for (const auto& [id, im] : model.images) {
    const auto it = index_of_name.find(im.name);
    if (it == index_of_name.end()) continue;
    camera_of_image[id] = it->second;
    image_of[it->second] = &im;
    const auto cam = model.cameras.find(im.camera_id);
    if (cam != model.cameras.end() && cam->second.width > 0)
      scale[it->second] = static_cast<double>(cam->second.width) / cameras[it->second].width;
  }
  const auto pixel = [&](int camera, int keypoint) -> std::optional<Eigen::Vector2d> {
    const ColmapImage* im = image_of[camera];
    if (keypoint < 0 || keypoint >= static_cast<int>(im->points2d.size())) return std::nullopt;
    return Eigen::Vector2d(im->points2d[keypoint].xy / scale[camera] - Eigen::Vector2d::Constant(kColmapPixelCentre));
  };

  // For each camera, the tracked points matched to one of its features (the first match wins).
  std::vector<std::map<long, int>> evidence(n);  // point3D id -> the camera's keypoint
  const auto add = [&](int camera, int keypoint, int other, int other_keypoint) {
    const ColmapImage* im = image_of[other];
    if (other_keypoint < 0 || other_keypoint >= static_cast<int>(im->points2d.size())) return;
    const long point = im->points2d[other_keypoint].point3d_id;
    if (point >= 0) evidence[camera].emplace(point, keypoint);
  };
  for (const VerifiedMatches& pair : matches) {
    const auto a = camera_of_image.find(pair.image_id1), b = camera_of_image.find(pair.image_id2);
    if (a == camera_of_image.end() || b == camera_of_image.end()) continue;
    for (const auto& [ka, kb] : pair.matches) {
      add(a->second, ka, b->second, kb);
      add(b->second, kb, a->second, ka);
    }
  }

  RigDriftReport report;
  report.cameras.resize(n);
  const double min_angle = options.min_angle_degrees * M_PI / 180;
  for (int i = 0; i < n; ++i) {
    CameraAgreement& c = report.cameras[i];
    c.camera_id = cameras[i].id;
    if (!image_of[i]) {
      c.reason = "image not in COLMAP's model";
      continue;
    }
    c.keypoints = static_cast<int>(image_of[i]->points2d.size());
    for (const auto& obs : image_of[i]->points2d) c.observations += obs.point3d_id >= 0;
    std::vector<double> errors;
    for (const auto& [point_id, keypoint] : evidence[i]) {
      const auto point = model.points.find(point_id);
      const auto observed = pixel(i, keypoint);
      if (point == model.points.end() || !observed) continue;
      std::vector<Ray> rays;
      for (const auto& t : point->second.track) {
        const auto other = camera_of_image.find(t.image_id);
        if (other == camera_of_image.end() || other->second == i) continue;
        if (const auto xy = pixel(other->second, t.point2d_idx)) {
          const CalibratedCamera& cam = cameras[other->second];
          rays.push_back({cam.Center(), cam.RayDirection(*xy).normalized()});
        }
      }
      if (rays.size() < 2) continue;
      const auto x = NearestPoint(rays, min_angle);
      if (!x) continue;
      if (const auto projected = cameras[i].Project(*x)) errors.push_back((*projected - *observed).norm());
    }
    c.points = static_cast<int>(errors.size());
    c.median_px = Quantile(errors, 0.5);
    c.p90_px = Quantile(errors, 0.9);
    c.checked = c.points >= options.min_points;
    if (!c.checked) c.reason = Concat("too few matched points to judge (", c.points, " of ", options.min_points, ")");
  }
  std::vector<double> medians;
  for (const auto& c : report.cameras)
    if (c.checked) medians.push_back(c.median_px);
  report.rig_median_px = Quantile(medians, 0.5);
  report.threshold_px = std::max(options.max_median_px, options.rig_factor * report.rig_median_px);
  for (auto& c : report.cameras)
    if (c.checked && c.median_px > report.threshold_px) {
      c.moved = true;
      c.reason = Concat("its ", c.points, " matched points reproject ", c.median_px, " px (median) from its features, rig median ",
                        report.rig_median_px, " px; ", c.observations, " of its ", c.keypoints, " features in COLMAP's tracks");
    }
  std::vector<int> moved;
  for (int i = 0; i < n; ++i)
    if (report.cameras[i].moved) moved.push_back(i);
  std::sort(moved.begin(), moved.end(), [&](int a, int b) { return report.cameras[a].median_px > report.cameras[b].median_px; });
  for (int i : moved) report.moved.push_back(cameras[i].id);
  return report;
}

}  // namespace hs::reconstruct
