#include "register/forearm_knee.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <vector>

#include "core/error.h"

namespace hs::reg {

void ForearmKneeOptions::Check() const {
  if (!(slice_mm > 0)) throw InputError("forearm knee: slice_mm must be > 0");
  if (!(reference_start_mm >= 0) || !(reference_mm >= slice_mm))
    throw InputError("forearm knee: reference_start_mm must be >= 0 and reference_mm >= slice_mm");
  if (!(rise_mm > 0)) throw InputError("forearm knee: rise_mm must be > 0");
  if (!(search_distal_mm > 0)) throw InputError("forearm knee: search_distal_mm must be > 0");
  if (extreme_rank < 1 || min_slice_vertices < 2 * extreme_rank)
    throw InputError("forearm knee: extreme_rank must be >= 1 and min_slice_vertices >= 2 * extreme_rank");
  if (!(forearm_axis_end_mm >= 0)) throw InputError("forearm knee: forearm_axis_end_mm must be >= 0");
  if (!(max_deviation_deg >= 0 && max_deviation_deg <= 90) || !(max_flexion_deg >= 0 && max_flexion_deg <= 90))
    throw InputError("forearm knee: max_deviation_deg and max_flexion_deg must be in 0..90");
  if (!(std::abs(neutral_deviation_deg) <= 90) || !(std::abs(neutral_flexion_deg) <= 90))
    throw InputError("forearm knee: neutral_deviation_deg and neutral_flexion_deg must be in -90..90");
}

namespace {

constexpr double kMissing = -1e300;  // a slice with too few vertices (a hole)

// Where a per-slice profile, coming from the palm side, falls to its reference (the median
// over the reference slices) + rise; interpolated between the slices. nullopt: no fall.
std::optional<double> Fall(const std::vector<double>& profile, double lo, double rise, const ForearmKneeOptions& o,
                           double* reference_out) {
  const int slices = static_cast<int>(profile.size());
  const int ref_begin = static_cast<int>(std::floor(o.reference_start_mm / o.slice_mm));
  const int ref_end = ref_begin + static_cast<int>(std::round(o.reference_mm / o.slice_mm));
  if (ref_end + 2 > slices) return std::nullopt;
  std::vector<double> ref;
  for (int k = ref_begin; k < ref_end; ++k)
    if (profile[k] != kMissing) ref.push_back(profile[k]);
  if (static_cast<int>(ref.size()) * 2 < ref_end - ref_begin) return std::nullopt;
  std::nth_element(ref.begin(), ref.begin() + ref.size() / 2, ref.end());
  *reference_out = ref[ref.size() / 2];
  const double level = *reference_out + rise;
  int above = -1;
  for (int k = slices - 1; k >= ref_end; --k) {
    if (profile[k] == kMissing) continue;
    if (profile[k] >= level) {
      above = k;
      continue;
    }
    if (above < 0) return std::nullopt;  // the palm side is not wider than the forearm
    const double f = (level - profile[k]) / (profile[above] - profile[k]);
    return lo + (k + 0.5 + f * (above - k)) * o.slice_mm;
  }
  return std::nullopt;  // no steady forearm before the rise
}

// Slices across `axis`. The knee is the mean of the radial and the ulnar edge's (a
// deviated wrist turns the palm in the breadth plane: one edge widens earlier, the other
// later, by the same amount); the breadth's alone when an edge shows none.
std::optional<ForearmKnee> KneeAlong(const Vertices& scan, const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
                                     const Eigen::Vector3d& across, const ForearmKneeOptions& o) {
  if (scan.rows() == 0) return std::nullopt;
  const Eigen::VectorXd s = (scan.rowwise() - origin.transpose()) * axis;
  const Eigen::VectorXd u = (scan.rowwise() - origin.transpose()) * across;
  const double lo = s.minCoeff();
  if (!(lo < o.search_distal_mm)) return std::nullopt;
  const int slices = static_cast<int>(std::ceil((o.search_distal_mm - lo) / o.slice_mm));
  std::vector<std::vector<double>> members(slices);
  for (int i = 0; i < s.size(); ++i) {
    const int k = static_cast<int>((s[i] - lo) / o.slice_mm);
    if (k >= 0 && k < slices) members[k].push_back(u[i]);
  }
  std::vector<double> breadth(slices, kMissing), plus(slices, kMissing), minus(slices, kMissing);
  const int r = o.extreme_rank - 1;
  for (int k = 0; k < slices; ++k) {
    std::vector<double>& m = members[k];
    if (static_cast<int>(m.size()) < o.min_slice_vertices) continue;
    std::nth_element(m.begin(), m.begin() + r, m.end());
    minus[k] = -m[r];
    std::nth_element(m.begin(), m.end() - 1 - r, m.end());
    plus[k] = m[m.size() - 1 - r];
    breadth[k] = plus[k] + minus[k];
  }
  ForearmKnee knee;
  double unused = 0;
  const std::optional<double> whole = Fall(breadth, lo, o.rise_mm, o, &knee.reference_breadth);
  if (!whole) return std::nullopt;
  const std::optional<double> a = Fall(plus, lo, 0.5 * o.rise_mm, o, &unused);
  const std::optional<double> b = Fall(minus, lo, 0.5 * o.rise_mm, o, &unused);
  knee.position = a && b ? 0.5 * (*a + *b) : *whole;
  knee.forearm_length = knee.position - lo;
  knee.axis = axis;
  return knee;
}

}  // namespace

std::optional<ForearmKnee> FindForearmKnee(const Vertices& scan, const Vertices& normals,
                                           const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
                                           const Eigen::Vector3d& across, const ForearmKneeOptions& o) {
  HS_CHECK(normals.rows() == scan.rows(), "forearm knee: ", normals.rows(), " normals for ", scan.rows(), " vertices");
  o.Check();
  if (scan.rows() == 0) return std::nullopt;
  // A flexed or deviated wrist tilts the forearm against the hand's axis, and slices
  // across the hand's axis cut the forearm's end obliquely (the knee moved ~2 mm at 10
  // degrees). The forearm's own axis is the direction its surface normals are
  // perpendicular to: from its vertices 3 mm past the cut to forearm_axis_end_mm before
  // `origin`, those whose normals are within 25 degrees of perpendicular to the hand's
  // axis (not the rounded cut, the widening, spikes).
  const Eigen::VectorXd s = (scan.rowwise() - origin.transpose()) * axis;
  const double lo = s.minCoeff();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  int used = 0;
  for (int i = 0; i < s.size(); ++i) {
    if (s[i] < lo + 3.0 || s[i] > -o.forearm_axis_end_mm) continue;
    const Eigen::Vector3d n = normals.row(i).transpose();
    if (std::abs(n.dot(axis)) > 0.42) continue;
    scatter += n * n.transpose();
    ++used;
  }
  Eigen::Vector3d forearm = axis;
  if (used >= 50) {
    forearm = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvectors().col(0);
    if (forearm.dot(axis) < 0) forearm = -forearm;
    if (forearm.dot(axis) < std::cos(30 * M_PI / 180)) forearm = axis;  // not a steady tube
  }
  // How the forearm turns against the hand: in the breadth plane (the wrist's deviation) and
  // in the thickness plane (its flexion). Beyond the limits one edge of the palm starts
  // widening far before the other and the knee is off by several mm (wide preset).
  const Eigen::Vector3d palmar = axis.cross(across);
  const double deviation = std::atan2(forearm.dot(across), forearm.dot(axis)) * 180 / M_PI - o.neutral_deviation_deg;
  const double flexion = std::atan2(forearm.dot(palmar), forearm.dot(axis)) * 180 / M_PI - o.neutral_flexion_deg;
  if (std::abs(deviation) > o.max_deviation_deg || std::abs(flexion) > o.max_flexion_deg) return std::nullopt;
  std::optional<ForearmKnee> knee =
      KneeAlong(scan, origin, forearm, (across - across.dot(forearm) * forearm).normalized(), o);
  if (knee) {
    knee->deviation_deg = deviation;
    knee->flexion_deg = flexion;
  }
  return knee;
}

}  // namespace hs::reg
