#include "reconstruct/wrist_cut.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace hs::reconstruct {

void WristCutOptions::Check() const {
  if (arm_direction.norm() < 1e-9) throw InputError("wrist cut: arm_direction must not be zero");
  if (!(slice_mm > 0)) throw InputError("wrist cut: slice_mm must be > 0");
  if (!(forearm_keep_mm >= 0)) throw InputError("wrist cut: forearm_keep_mm must be >= 0");
  if (!(min_widening > 1)) throw InputError("wrist cut: min_widening must be > 1");
}

nlohmann::json WristCutResult::ToJson() const {
  return {{"normal", {plane.normal.x(), plane.normal.y(), plane.normal.z()}},
          {"offset_mm", plane.offset},
          {"axis", {axis.x(), axis.y(), axis.z()}},
          {"wrist_width_mm", wrist_width},
          {"palm_width_mm", palm_width}};
}

std::optional<WristCutResult> EstimateWristCut(const PointCloud& points, const WristCutOptions& options) {
  options.Check();
  const int n = points.NumPoints();
  if (n < 100) return std::nullopt;
  // The hand's long axis: the principal axis of the points, signed against the arm.
  const Eigen::Vector3d mean = points.positions.colwise().mean().transpose();
  const Eigen::MatrixXd centred = points.positions.rowwise() - mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(centred.transpose() * centred / n);
  Eigen::Vector3d axis = eig.eigenvectors().col(2);
  const Eigen::Vector3d arm = options.arm_direction.normalized();
  if (axis.dot(arm) > 0) axis = -axis;
  // Blend towards the rig's arm direction when the principal axis is far from it (a fist is not elongated).
  if (axis.dot(-arm) < std::cos(45 * M_PI / 180)) axis = -arm;

  // Cross-section width: twice the largest standard deviation of a slice, times 2 (a full ellipse axis ~ 4 sd).
  const Eigen::VectorXd s = centred * axis;
  const double lo = s.minCoeff(), hi = s.maxCoeff();
  const int slices = std::max(1, static_cast<int>((hi - lo) / options.slice_mm));
  std::vector<Eigen::Matrix3d> second(slices, Eigen::Matrix3d::Zero());
  std::vector<Eigen::Vector3d> first(slices, Eigen::Vector3d::Zero());
  std::vector<int> count(slices, 0);
  for (int i = 0; i < n; ++i) {
    const int k = std::min(slices - 1, static_cast<int>((s[i] - lo) / options.slice_mm));
    const Eigen::Vector3d p = centred.row(i).transpose() - s[i] * axis;
    first[k] += p;
    second[k] += p * p.transpose();
    ++count[k];
  }
  WristCutResult result;
  result.axis = axis;
  std::vector<double> width(slices, 0);
  for (int k = 0; k < slices; ++k) {
    if (count[k] < 20) continue;
    const Eigen::Vector3d m = first[k] / count[k];
    const Eigen::Matrix3d cov = second[k] / count[k] - m * m.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> e(cov);
    width[k] = 4 * std::sqrt(std::max(0.0, e.eigenvalues()[2]));
    result.profile.emplace_back(lo + (k + 0.5) * options.slice_mm, width[k]);
  }
  // From the proximal end: the palm is the widest section in the proximal 60 %;
  // the wrist the narrowest section between the proximal end and the palm,
  // leaving out the first sections (cut by the edge of the working volume).
  const int reach = static_cast<int>(0.6 * slices);
  const int skip = std::max(1, static_cast<int>(std::ceil(6.0 / options.slice_mm)));
  int palm = -1;
  for (int k = 0; k <= reach; ++k)
    if (width[k] > 0 && (palm < 0 || width[k] > width[palm])) palm = k;
  if (palm <= skip) return std::nullopt;
  int wrist = -1;
  for (int k = skip; k < palm; ++k)
    if (width[k] > 0 && (wrist < 0 || width[k] < width[wrist])) wrist = k;
  if (wrist < 0 || width[palm] < options.min_widening * width[wrist]) return std::nullopt;
  result.wrist_width = width[wrist];
  result.palm_width = width[palm];
  const double wrist_s = lo + (wrist + 0.5) * options.slice_mm;
  result.wrist_position = wrist_s;
  // Keep n . x <= offset with n = -axis: x . axis >= wrist_s - keep (relative to the mean).
  result.plane.normal = -axis;
  result.plane.offset = -(wrist_s - options.forearm_keep_mm) - axis.dot(mean);
  return result;
}

}  // namespace hs::reconstruct
