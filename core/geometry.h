#pragma once
// Small geometric helpers.
#include <Eigen/Core>
#include <algorithm>

namespace hs {

// Distance from p to the segment ab (to a when a == b).
inline double PointSegmentDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - a - t * ab).norm();
}

}  // namespace hs
