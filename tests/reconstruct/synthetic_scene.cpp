#include "tests/reconstruct/synthetic_scene.h"

#include <cmath>
#include <random>

#include "capture/rig.h"

namespace hs::reconstruct::testing {
namespace {

uint32_t Hash(int x, int y, int z) {
  uint32_t h = static_cast<uint32_t>(x) * 73856093u ^ static_cast<uint32_t>(y) * 19349663u ^
               static_cast<uint32_t>(z) * 83492791u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}

Eigen::Vector3d Gradient(int x, int y, int z) {
  const uint32_t h = Hash(x, y, z);
  const double theta = (h & 0xffff) / 65536.0 * 2 * M_PI;
  const double u = ((h >> 16) / 65536.0) * 2 - 1;
  const double s = std::sqrt(1 - u * u);
  return {s * std::cos(theta), s * std::sin(theta), u};
}

double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }

double Perlin(const Eigen::Vector3d& p) {
  const int x0 = static_cast<int>(std::floor(p.x())), y0 = static_cast<int>(std::floor(p.y())),
            z0 = static_cast<int>(std::floor(p.z()));
  const Eigen::Vector3d f = p - Eigen::Vector3d(x0, y0, z0);
  double value = 0;
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    const double w = (dx ? Fade(f.x()) : 1 - Fade(f.x())) * (dy ? Fade(f.y()) : 1 - Fade(f.y())) *
                     (dz ? Fade(f.z()) : 1 - Fade(f.z()));
    value += w * Gradient(x0 + dx, y0 + dy, z0 + dz).dot(f - Eigen::Vector3d(dx, dy, dz));
  }
  return value;
}

}  // namespace

double SolidNoise(const Eigen::Vector3d& p) {
  return std::clamp(1.6 * Perlin(p) + 0.8 * Perlin(2.03 * p + Eigen::Vector3d(17, 3, 9)), -1.0, 1.0);
}

cv::Mat RenderSphere(const SphereScene& scene, const CalibratedCamera& camera, int ss, unsigned seed) {
  cv::Mat image(camera.height, camera.width, CV_8UC1);
  const Eigen::Vector3d o = camera.Center();
  const Eigen::Vector3d light = Eigen::Vector3d(0.3, 0.5, 0.8).normalized();
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, scene.noise_sd);
  for (int y = 0; y < camera.height; ++y) {
    for (int x = 0; x < camera.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < ss; ++sy) {
        for (int sx = 0; sx < ss; ++sx) {
          const Eigen::Vector2d px(x - 0.5 + (sx + 0.5) / ss, y - 0.5 + (sy + 0.5) / ss);
          const Eigen::Vector3d d = camera.RayDirection(px);
          const Eigen::Vector3d oc = o - scene.center;
          const double b = oc.dot(d), c = oc.squaredNorm() - scene.radius * scene.radius;
          const double disc = b * b - c;
          if (disc < 0) {
            sum += 20 + 6 * SolidNoise((o + 500 * d) / 8.0);  // far, dark, weakly textured
            continue;
          }
          const Eigen::Vector3d p = o + (-b - std::sqrt(disc)) * d;
          const Eigen::Vector3d n = (p - scene.center) / scene.radius;
          const double shade = 0.45 + 0.55 * std::max(0.0, n.dot(light));
          const double albedo = 0.55 + 0.4 * SolidNoise((p - scene.center) / scene.texture_scale);
          sum += 230 * shade * albedo;
        }
      }
      image.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(sum / (ss * ss) + noise(rng));
    }
  }
  return image;
}

std::vector<CalibratedCamera> RigCameras(const std::string& rig_file, const std::vector<std::string>& ids) {
  const auto all = capture::NominalCameras(capture::LoadRigConfig(rig_file));
  if (ids.empty()) return all;
  std::vector<CalibratedCamera> out;
  for (const auto& id : ids)
    for (const auto& c : all)
      if (c.id == id) out.push_back(c);
  return out;
}

}  // namespace hs::reconstruct::testing
