#include "core/camera_model.h"

#include <cmath>

#include "core/error.h"

namespace hs {

bool CameraIntrinsics::HasDistortion() const {
  for (double d : dist)
    if (d != 0.0) return true;
  return false;
}

Eigen::Vector2d CameraIntrinsics::Distort(const Eigen::Vector2d& n) const {
  if (dist.empty()) return n;
  const auto at = [&](size_t i) { return i < dist.size() ? dist[i] : 0.0; };
  const double k1 = at(0), k2 = at(1), p1 = at(2), p2 = at(3), k3 = at(4), k4 = at(5), k5 = at(6), k6 = at(7);
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6);
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
          y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

Eigen::Vector2d CameraIntrinsics::Undistort(const Eigen::Vector2d& distorted) const {
  if (!HasDistortion()) return distorted;
  Eigen::Vector2d n = distorted;
  for (int it = 0; it < 50; ++it) {
    const Eigen::Vector2d err = Distort(n) - distorted;
    if (err.squaredNorm() < 1e-26) break;
    // Newton step with a numeric Jacobian (2x2): robust where fixed-point iteration oscillates.
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (Distort(n + Eigen::Vector2d(h, 0)) - Distort(n - Eigen::Vector2d(h, 0))) / (2 * h);
    J.col(1) = (Distort(n + Eigen::Vector2d(0, h)) - Distort(n - Eigen::Vector2d(0, h))) / (2 * h);
    n -= J.inverse() * err;
  }
  return n;
}

Eigen::Vector2d CameraIntrinsics::Project(const Eigen::Vector3d& p) const {
  const Eigen::Vector2d d = Distort(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
  return {fx * d.x() + cx, fy * d.y() + cy};
}

Eigen::Vector2d CameraIntrinsics::Normalize(const Eigen::Vector2d& pixel) const {
  return Undistort(Eigen::Vector2d((pixel.x() - cx) / fx, (pixel.y() - cy) / fy));
}

void CameraIntrinsics::Check(const std::string& what) const {
  if (!(fx > 0 && fy > 0)) throw InputError(Concat(what, ": fx and fy must be > 0 (got ", fx, ", ", fy, ")"));
  const size_t n = dist.size();
  if (n != 0 && n != 4 && n != 5 && n != 8)
    throw InputError(Concat(what, ": ", n, " distortion coefficients; OpenCV takes 4, 5 or 8"));
}

Eigen::Vector3d CalibratedCamera::Center() const { return cam_from_world.Inverse().translation; }

Eigen::Vector3d CalibratedCamera::ViewDirection() const {
  return cam_from_world.rotation.conjugate() * Eigen::Vector3d::UnitZ();
}

std::optional<Eigen::Vector2d> CalibratedCamera::Project(const Eigen::Vector3d& p_world) const {
  const Eigen::Vector3d p = cam_from_world * p_world;
  if (p.z() <= 1e-9) return std::nullopt;
  return intrinsics.Project(p);
}

Eigen::Vector3d CalibratedCamera::RayDirection(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d n = intrinsics.Normalize(pixel);
  return (cam_from_world.rotation.conjugate() * Eigen::Vector3d(n.x(), n.y(), 1.0)).normalized();
}

bool CalibratedCamera::InImage(const Eigen::Vector2d& px, double margin) const {
  return px.x() >= -0.5 + margin && px.y() >= -0.5 + margin && px.x() <= width - 0.5 - margin &&
         px.y() <= height - 0.5 - margin;
}

namespace {

const nlohmann::json& Field(const nlohmann::json& j, const char* key, const std::string& what) {
  if (!j.is_object() || !j.contains(key)) throw InputError(Concat(what, ": field '", key, "' is missing"));
  return j.at(key);
}

template <typename T>
T Get(const nlohmann::json& j, const char* key, const std::string& what) {
  const nlohmann::json& v = Field(j, key, what);
  try {
    return v.get<T>();
  } catch (const nlohmann::json::exception&) {
    throw InputError(Concat(what, ": field '", key, "' has the wrong type (", v.dump(), ")"));
  }
}

std::vector<double> Numbers(const nlohmann::json& j, const char* key, size_t n, const std::string& what) {
  const auto v = Get<std::vector<double>>(j, key, what);
  if (v.size() != n) throw InputError(Concat(what, ": field '", key, "' needs ", n, " numbers (got ", v.size(), ")"));
  for (double x : v)
    if (!std::isfinite(x)) throw InputError(Concat(what, ": field '", key, "' holds a non-finite number"));
  return v;
}

}  // namespace

nlohmann::json CameraToJson(const CalibratedCamera& c) {
  const Eigen::Quaterniond& q = c.cam_from_world.rotation;
  const Eigen::Vector3d& t = c.cam_from_world.translation;
  const Eigen::Vector3d centre = c.Center();
  return {{"id", c.id},
          {"width", c.width},
          {"height", c.height},
          {"fx", c.intrinsics.fx},
          {"fy", c.intrinsics.fy},
          {"cx", c.intrinsics.cx},
          {"cy", c.intrinsics.cy},
          {"dist", c.intrinsics.dist},
          {"cam_from_world", {{"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}}, {"translation_mm", {t.x(), t.y(), t.z()}}}},
          {"center_mm", {centre.x(), centre.y(), centre.z()}}};
}

CalibratedCamera CameraFromJson(const nlohmann::json& j, const std::string& what) {
  CalibratedCamera cam;
  cam.id = Get<std::string>(j, "id", what);
  if (cam.id.empty()) throw InputError(Concat(what, ": field 'id' is empty"));
  const std::string w = Concat(what, ": camera '", cam.id, "'");
  cam.width = Get<int>(j, "width", w);
  cam.height = Get<int>(j, "height", w);
  if (cam.width <= 0 || cam.height <= 0)
    throw InputError(Concat(w, ": image size ", cam.width, "x", cam.height, " must be positive"));
  cam.intrinsics.fx = Get<double>(j, "fx", w);
  cam.intrinsics.fy = Get<double>(j, "fy", w);
  cam.intrinsics.cx = Get<double>(j, "cx", w);
  cam.intrinsics.cy = Get<double>(j, "cy", w);
  cam.intrinsics.dist = Get<std::vector<double>>(j, "dist", w);
  cam.intrinsics.Check(w);
  const nlohmann::json& pose = Field(j, "cam_from_world", w);
  const std::string pw = w + ": cam_from_world";
  const bool old_name = pose.is_object() && !pose.contains("rotation_wxyz") && pose.contains("quaternion_wxyz");
  const auto q = Numbers(pose, old_name ? "quaternion_wxyz" : "rotation_wxyz", 4, pw);
  const auto t = Numbers(pose, "translation_mm", 3, pw);
  const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
  if (std::abs(quat.norm() - 1.0) > 1e-6)
    throw InputError(Concat(pw, ": the rotation is not a unit quaternion (norm ", quat.norm(), ")"));
  cam.cam_from_world.rotation = quat;
  cam.cam_from_world.translation = Eigen::Vector3d(t[0], t[1], t[2]);
  return cam;
}

}  // namespace hs
