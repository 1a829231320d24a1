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
          {"palm_width_mm", palm_width},
          {"profile", profile}};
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

  // Cross-section width: the 5-95 % extent of a slice along its principal in-plane axis.
  const Eigen::VectorXd s = centred * axis;
  const double lo = s.minCoeff(), hi = s.maxCoeff();
  const int slices = std::max(1, static_cast<int>((hi - lo) / options.slice_mm));
  std::vector<std::vector<Eigen::Vector3d>> members(slices);
  for (int i = 0; i < n; ++i) {
    const int k = std::min(slices - 1, static_cast<int>((s[i] - lo) / options.slice_mm));
    members[k].push_back(centred.row(i).transpose() - s[i] * axis);
  }
  std::vector<size_t> counts;
  for (const auto& m : members) counts.push_back(m.size());
  std::nth_element(counts.begin(), counts.begin() + slices / 2, counts.end());
  const size_t min_count = std::max<size_t>(20, counts[slices / 2] / 4);  // partial sections at the volume's edge do not count
  WristCutResult result;
  result.axis = axis;
  std::vector<double> width(slices, 0);
  for (int k = 0; k < slices; ++k) {
    const auto& m = members[k];
    if (m.size() < min_count) continue;
    Eigen::Vector3d mean_k = Eigen::Vector3d::Zero();
    for (const auto& p : m) mean_k += p;
    mean_k /= m.size();
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : m) cov += (p - mean_k) * (p - mean_k).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> e(cov);
    const Eigen::Vector3d major = e.eigenvectors().col(2);
    std::vector<double> t;
    for (const auto& p : m) t.push_back(p.dot(major));
    std::sort(t.begin(), t.end());
    width[k] = t[(95 * (t.size() - 1)) / 100] - t[(5 * (t.size() - 1)) / 100];
    result.profile.emplace_back(lo + (k + 0.5) * options.slice_mm, width[k]);
  }
  // From the proximal end: the palm is the widest section in the proximal 60 %;
  // the narrow part before it is the forearm ending in the wrist, and the wrist
  // is the distal end of that narrow part (within 5 % of its narrowest width).
  const int reach = static_cast<int>(0.6 * slices);
  // The proximal end of the cloud is where the working volume cut the forearm:
  // its first sections are partial, so the search starts 6 mm beyond it.
  int first = 0;
  while (first < slices && width[first] == 0) ++first;
  const int first_full = first;
  first += static_cast<int>(std::ceil(6.0 / options.slice_mm));
  int palm = -1;
  for (int k = first; k <= reach; ++k)
    if (width[k] > 0 && (palm < 0 || width[k] > width[palm])) palm = k;
  if (palm <= first) return std::nullopt;
  double narrowest = 0;
  for (int k = first; k < palm; ++k)
    if (width[k] > 0 && (narrowest == 0 || width[k] < narrowest)) narrowest = width[k];
  int wrist = -1;
  for (int k = first; k < palm; ++k)
    if (width[k] > 0 && width[k] <= 1.05 * narrowest) wrist = k;
  if (wrist < 0 || width[palm] < options.min_widening * width[wrist]) return std::nullopt;
  result.wrist_width = width[wrist];
  result.palm_width = width[palm];
  const double wrist_s = lo + (wrist + 0.5) * options.slice_mm;
  result.wrist_position = wrist_s;
  // The cut must cross the forearm that is there: at most as far as its proximal
  // end. A wrist within 10 mm of that end is not trusted (too little forearm
  // was seen, e.g. the cameras below the hand are missing, and a wrong wrist
  // would cut into the palm): no cut; registration trims forearm stubs anyway.
  const double proximal_end = lo + (first_full + 1) * options.slice_mm;
  if (wrist_s - proximal_end < 10.0) return std::nullopt;
  const double keep = std::clamp(wrist_s - proximal_end, 0.0, options.forearm_keep_mm);
  // Keep n . x <= offset with n = -axis: x . axis >= wrist_s - keep (relative to the mean).
  result.plane.normal = -axis;
  result.plane.offset = -(wrist_s - keep) - axis.dot(mean);
  return result;
}

}  // namespace hs::reconstruct
