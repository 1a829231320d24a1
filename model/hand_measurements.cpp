#include "model/hand_measurements.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/error.h"
#include "model/skeleton.h"

namespace hs::model {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

// Andrew's monotone chain; returns the hull's perimeter.
double ConvexHullPerimeter(std::vector<Vector2d> p) {
  if (p.size() < 2) return 0;
  std::sort(p.begin(), p.end(), [](const Vector2d& a, const Vector2d& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  auto cross = [](const Vector2d& o, const Vector2d& a, const Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Vector2d> hull(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], p[i]) <= 0) --k;
    hull[k++] = p[i];
  }
  for (size_t i = p.size() - 1, lower = k + 1; i-- > 0;) {
    while (k >= lower && cross(hull[k - 2], hull[k - 1], p[i]) <= 0) --k;
    hull[k++] = p[i];
  }
  hull.resize(k - 1);
  double perimeter = 0;
  for (size_t i = 0; i < hull.size(); ++i) perimeter += (hull[(i + 1) % hull.size()] - hull[i]).norm();
  return perimeter;
}

double PathLength(const KeyPoints& k, const std::vector<int>& rows) {
  double length = 0;
  for (size_t i = 1; i < rows.size(); ++i) length += (k.row(rows[i]) - k.row(rows[i - 1])).norm();
  return length;
}

int DigitMcp(int digit) { return digit == 0 ? kThumbMcp : kIndexMcp + 3 * (digit - 1); }
int DigitNextJoint(int digit) { return digit == 0 ? kThumbIp : kIndexPip + 3 * (digit - 1); }
int DigitProximalPart(int digit) { return digit == 0 ? kThumbProximal : kIndexProximal + 3 * (digit - 1); }

}  // namespace

void HandMeasurementOptions::Check() const {
  if (!(wrist_offset_mm >= 0 && wrist_offset_mm < 30))
    throw InputError(Concat("measurements: wrist_offset_mm ", wrist_offset_mm, " outside [0, 30)"));
  if (!(mcp_band_mm > 0 && mcp_band_mm < 20))
    throw InputError(Concat("measurements: mcp_band_mm ", mcp_band_mm, " outside (0, 20)"));
}

double SectionCircumference(const TriangleMesh& mesh, const Vector3d& point, const Vector3d& normal,
                            const std::vector<int>& parts, double max_radius_mm) {
  const Vector3d n = normal.normalized();
  // An in-plane basis for the 2D hull.
  const Vector3d u = n.unitOrthogonal(), w = n.cross(u);
  const bool filter = mesh.HasLabels() && !parts.empty();
  auto in_parts = [&](int v) { return std::find(parts.begin(), parts.end(), mesh.labels[v]) != parts.end(); };
  std::vector<Vector2d> section;
  for (int f = 0; f < mesh.F.rows(); ++f) {
    const int a = mesh.F(f, 0), b = mesh.F(f, 1), c = mesh.F(f, 2);
    if (filter && !(in_parts(a) && in_parts(b) && in_parts(c))) continue;
    const int ids[3] = {a, b, c};
    double d[3];
    for (int i = 0; i < 3; ++i) d[i] = n.dot(Vector3d(mesh.V.row(ids[i])) - point);
    for (int i = 0; i < 3; ++i) {
      const int j = (i + 1) % 3;
      if ((d[i] < 0) == (d[j] < 0)) continue;
      const double t = d[i] / (d[i] - d[j]);
      const Vector3d x = (1 - t) * Vector3d(mesh.V.row(ids[i])) + t * Vector3d(mesh.V.row(ids[j]));
      if ((x - point).norm() > max_radius_mm) continue;
      section.emplace_back(u.dot(x - point), w.dot(x - point));
    }
  }
  return ConvexHullPerimeter(std::move(section));
}

nlohmann::json HandMeasurements::ToJson() const {
  nlohmann::json digits = nlohmann::json::object();
  for (int d = 0; d < kNumDigits; ++d) {
    static constexpr std::array<const char*, kNumDigits> kDigitNames = {"thumb", "index", "middle", "ring", "little"};
    digits[kDigitNames[d]] = {{"length_mm", digit_length_mm[d]}, {"circumference_mm", digit_circumference_mm[d]}};
  }
  return {{"hand_length_mm", hand_length_mm},
          {"hand_breadth_mm", hand_breadth_mm},
          {"wrist_circumference_mm", wrist_circumference_mm},
          {"digits", digits},
          {"definitions",
           {{"hand_length", "wrist centre to middle fingertip along the middle digit's bones"},
            {"hand_breadth", "palm extent across the index and little MCP joints, at their level"},
            {"digit_length", "MCP joint centre to fingertip along the bones"},
            {"digit_circumference", "convex-hull perimeter of the section normal to the proximal phalanx at mid-length"},
            {"wrist_circumference", "convex-hull perimeter of the palm's section just distal of the wrist, normal to the "
                                    "wrist -> middle MCP axis"}}}};
}

HandMeasurements MeasureHand(const HandTemplate& hand_template, const Vertices& V, const HandMeasurementOptions& options) {
  options.Check();
  const KeyPoints k = EstimateKeyPoints(hand_template, V);  // InputError for a wrong vertex count
  TriangleMesh mesh;
  mesh.V = V;
  mesh.F = hand_template.mesh.F;
  mesh.labels = hand_template.mesh.labels;

  HandMeasurements m;
  m.hand_length_mm = PathLength(k, {kWrist, kMiddleMcp, kMiddlePip, kMiddleDip, kFingertipPoint + 2});
  for (int d = 0; d < kNumDigits; ++d) {
    m.digit_length_mm[d] = d == 0 ? PathLength(k, {kThumbMcp, kThumbIp, kFingertipPoint + 0})
                                  : PathLength(k, {DigitMcp(d), DigitNextJoint(d), DigitNextJoint(d) + 1, kFingertipPoint + d});
    const Vector3d mcp = k.row(DigitMcp(d)), next = k.row(DigitNextJoint(d));
    const double bone = (next - mcp).norm();
    m.digit_circumference_mm[d] =
        SectionCircumference(mesh, 0.5 * (mcp + next), next - mcp, {DigitProximalPart(d)}, std::max(15.0, bone));
    if (!(m.digit_circumference_mm[d] > 0))
      throw InputError(Concat("measurements: no surface around the proximal phalanx of digit ", d));
  }

  const Vector3d wrist = k.row(kWrist), axis = (Vector3d(k.row(kMiddleMcp)) - wrist).normalized();
  m.wrist_circumference_mm = SectionCircumference(mesh, wrist + options.wrist_offset_mm * axis, axis, {kPalm}, 80.0);
  if (!(m.wrist_circumference_mm > 0)) throw InputError("measurements: no surface at the wrist");

  // Breadth: palm vertices near the MCP level, projected on the little -> index direction
  // made orthogonal to the hand's long axis.
  const Vector3d index_mcp = k.row(kIndexMcp), little_mcp = k.row(kLittleMcp);
  Vector3d across = index_mcp - little_mcp;
  across = (across - across.dot(axis) * axis).normalized();
  const double level = axis.dot(0.5 * (index_mcp + little_mcp));
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (int v = 0; v < mesh.V.rows(); ++v) {
    if (mesh.labels[v] != kPalm) continue;
    const Vector3d x = mesh.V.row(v);
    if (std::abs(axis.dot(x) - level) > options.mcp_band_mm) continue;
    lo = std::min(lo, across.dot(x)), hi = std::max(hi, across.dot(x));
  }
  if (!(hi > lo)) throw InputError("measurements: no palm surface at the MCP level");
  m.hand_breadth_mm = hi - lo;
  return m;
}

}  // namespace hs::model
