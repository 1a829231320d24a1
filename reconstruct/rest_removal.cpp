#include "reconstruct/rest_removal.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"
#include "core/surface_distance.h"

namespace hs::reconstruct {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<double> NumbersOf(const nlohmann::json& j, const std::string& key, const std::string& what, size_t n) {
  if (!j.is_object() || !j.contains(key)) throw InputError(Concat(what, ": missing field '", key, "'"));
  const nlohmann::json& v = j.at(key);
  if (!v.is_array() || v.size() != n) throw InputError(Concat(what, ": field '", key, "' must be a list of ", n, " numbers"));
  std::vector<double> out;
  for (const auto& x : v) {
    if (!x.is_number()) throw InputError(Concat(what, ": field '", key, "' holds a non-number"));
    out.push_back(x.get<double>());
  }
  return out;
}

}  // namespace

double RestBox::SignedDistance(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d q = (p - centre).cwiseAbs() - half_extents + Eigen::Vector3d::Constant(corner_radius);
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - corner_radius;
}

Eigen::Vector3d RestBox::Outward(const Eigen::Vector3d& p) const {
  constexpr double h = 0.05;
  Eigen::Vector3d g;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[k] = h;
    g[k] = SignedDistance(p + d) - SignedDistance(p - d);
  }
  const double n = g.norm();
  return n > 0 ? Eigen::Vector3d(g / n) : Eigen::Vector3d::UnitZ();
}

void RestBox::Check(const std::string& what) const {
  if (!centre.allFinite()) throw InputError(Concat(what, ": centre_mm must be finite"));
  if (!(half_extents.allFinite() && half_extents.minCoeff() > 0))
    throw InputError(Concat(what, ": half_extents_mm must be > 0 (got ", half_extents.transpose(), ")"));
  if (!(corner_radius >= 0 && corner_radius <= half_extents.minCoeff()))
    throw InputError(Concat(what, ": corner_radius_mm must be in [0, the smallest half extent ", half_extents.minCoeff(),
                            "] (got ", corner_radius, ")"));
}

RestBox RestBox::FromJson(const nlohmann::json& j, const std::string& what) {
  if (!j.is_object()) throw InputError(Concat(what, ": must be an object with centre_mm, half_extents_mm, corner_radius_mm"));
  RestBox b;
  const auto c = NumbersOf(j, "centre_mm", what, 3), h = NumbersOf(j, "half_extents_mm", what, 3);
  b.centre = Eigen::Vector3d(c[0], c[1], c[2]);
  b.half_extents = Eigen::Vector3d(h[0], h[1], h[2]);
  if (j.contains("corner_radius_mm")) {
    if (!j.at("corner_radius_mm").is_number()) throw InputError(Concat(what, ": field 'corner_radius_mm' is not a number"));
    b.corner_radius = j.at("corner_radius_mm").get<double>();
  }
  b.Check(what);
  return b;
}

nlohmann::json RestBox::ToJson() const {
  return {{"centre_mm", {centre.x(), centre.y(), centre.z()}},
          {"half_extents_mm", {half_extents.x(), half_extents.y(), half_extents.z()}},
          {"corner_radius_mm", corner_radius}};
}

const char* ToString(RestRemovalMethod method) {
  switch (method) {
    case RestRemovalMethod::kOff: return "off";
    case RestRemovalMethod::kFit: return "fit";
    case RestRemovalMethod::kPlane: return "plane";
    case RestRemovalMethod::kKnown: return "known";
  }
  return "?";
}

RestRemovalMethod ParseRestRemovalMethod(const std::string& name) {
  if (name == "off") return RestRemovalMethod::kOff;
  if (name == "fit") return RestRemovalMethod::kFit;
  if (name == "plane") return RestRemovalMethod::kPlane;
  if (name == "known") return RestRemovalMethod::kKnown;
  throw InputError(Concat("hand_rest.method must be off, fit, plane or known (got '", name, "')"));
}

void RestRemovalOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& want, double got) {
    throw InputError(Concat("hand_rest.", field, " must be ", want, " (got ", got, ")"));
  };
  if (method == RestRemovalMethod::kOff) return;
  if (method == RestRemovalMethod::kKnown) {
    if (!known) throw InputError("hand_rest.known: the rest's geometry is needed for method 'known'");
    known->Check("hand_rest.known");
  }
  if (method == RestRemovalMethod::kFit) {
    RestBox shape{Eigen::Vector3d::Zero(), shape_half_extents, shape_corner_radius};
    shape.Check("hand_rest.shape");
  }
  if (!(max_inside_fraction >= 0 && max_inside_fraction <= 1)) fail("max_inside_fraction", "in [0, 1]", max_inside_fraction);
  if (!(down.allFinite() && down.norm() > 1e-9)) fail("down", "a non-zero direction; |down|", down.norm());
  if (!(arm_direction.allFinite() && arm_direction.norm() > 1e-9))
    fail("arm_direction", "a non-zero direction; |arm_direction|", arm_direction.norm());
  if (std::abs(down.normalized().dot(arm_direction.normalized())) > 0.9)
    fail("arm_direction", "far from parallel to down; |cos|", std::abs(down.normalized().dot(arm_direction.normalized())));
  if (!(proximal_fraction > 0 && proximal_fraction <= 1)) fail("proximal_fraction", "in (0, 1]", proximal_fraction);
  if (!(max_tilt_degrees >= 0 && max_tilt_degrees < 60)) fail("max_tilt_degrees", "in [0, 60)", max_tilt_degrees);
  if (!(inlier_mm > 0 && inlier_mm <= 5)) fail("inlier_mm", "in (0, 5]", inlier_mm);
  if (!(normal_tolerance_degrees > 0 && normal_tolerance_degrees < 90))
    fail("normal_tolerance_degrees", "in (0, 90)", normal_tolerance_degrees);
  if (iterations < 1 || iterations > 100000) fail("iterations", "in 1..100000", iterations);
  if (min_inliers < 3) fail("min_inliers", ">= 3", min_inliers);
  if (!(min_top_width_mm >= 0 && min_top_width_mm <= 1000)) fail("min_top_width_mm", "in [0, 1000]", min_top_width_mm);
  if (!(min_fraction_above >= 0 && min_fraction_above <= 1)) fail("min_fraction_above", "in [0, 1]", min_fraction_above);
  if (!(footprint_margin_mm >= 0 && footprint_margin_mm <= 50)) fail("footprint_margin_mm", "in [0, 50]", footprint_margin_mm);
  if (!(margin_mm >= 0 && margin_mm <= 10)) fail("margin_mm", "in [0, 10]", margin_mm);
  if (!(contact_depth_mm >= 0 && contact_depth_mm <= 20)) fail("contact_depth_mm", "in [0, 20]", contact_depth_mm);
}

nlohmann::json RestRemovalReport::ToJson() const {
  nlohmann::json j = {{"method", method},
                      {"found", found},
                      {"points_in", points_in},
                      {"removed", removed},
                      {"kept_touching", kept_touching},
                      {"seconds", seconds}};
  if (found && method != "plane") j["box"] = box.ToJson();
  if (method == "fit") j["inliers"] = top_inliers, j["inside"] = inside;
  if (method == "plane" && !found)
    j["best_level_plane"] = {{"inliers", best_plane_inliers},
                             {"width_mm", best_plane_width},
                             {"fraction_above", best_plane_fraction_above}};
  if (method == "plane" && found) {
    j["top_inliers"] = top_inliers;
    j["top_normal"] = {top_normal.x(), top_normal.y(), top_normal.z()};
    j["top_offset_mm"] = top_offset;
    j["footprint_mm"] = {{"along_arm", {footprint[0], footprint[1]}}, {"across", {footprint[2], footprint[3]}}};
  }
  return j;
}

namespace {

// The rest's known shape (options.shape, axis-aligned in the rig frame) placed
// where the points say: each point whose normal is within normal_tolerance of
// an axis direction may lie on the face of the block with that outward normal,
// which fixes the block's centre along that axis; one such point per axis (three
// faces of different axes) is a hypothesis, scored by the points on the block's
// surface with agreeing normals, less those deep inside it (no seen surface is
// inside the rest). The best is refined per axis by the median over its inliers.
std::optional<RestBox> FitRestBox(const PointCloud& points, const RestRemovalOptions& options, RestRemovalReport& report) {
  const int n = points.NumPoints();
  if (!points.HasNormals() || n == 0) return std::nullopt;
  const Eigen::Vector3d along = options.arm_direction.normalized();
  std::vector<double> s(n);
  for (int i = 0; i < n; ++i) s[i] = points.positions.row(i).dot(along);
  const double s_lo = Quantile(s, 0.01), s_hi = Quantile(s, 0.99);
  const double s_min = s_hi - options.proximal_fraction * (s_hi - s_lo);
  const double cos_normal = std::cos(options.normal_tolerance_degrees * kPi / 180);
  // Candidates per face: axis k, sign (outward normal +-e_k).
  std::vector<int> face[3][2];
  std::vector<int> proximal;
  for (int i = 0; i < n; ++i) {
    if (s[i] < s_min) continue;
    proximal.push_back(i);
    for (int k = 0; k < 3; ++k) {
      const double c = points.normals(i, k);
      if (c > cos_normal) face[k][1].push_back(i);
      if (-c > cos_normal) face[k][0].push_back(i);
    }
  }
  RestBox box;
  box.half_extents = options.shape_half_extents;
  box.corner_radius = options.shape_corner_radius;
  const Eigen::Vector3d& h = box.half_extents;
  // Score: inliers on the surface minus 10 x points deep inside.
  auto score = [&](const Eigen::Vector3d& centre, std::vector<int>* inliers, int* inside_out) {
    box.centre = centre;
    int on = 0, inside = 0;
    for (int i : proximal) {
      const Eigen::Vector3d p = points.positions.row(i).transpose();
      const Eigen::Vector3d d = (p - centre).cwiseAbs() - h;
      if (d.maxCoeff() > options.margin_mm + options.inlier_mm) continue;
      const double e = box.SignedDistance(p);
      if (e < -options.contact_depth_mm - 1.0) {
        ++inside;
      } else if (std::abs(e) < options.inlier_mm && points.normals.row(i).dot(box.Outward(p)) > cos_normal) {
        ++on;
        if (inliers) inliers->push_back(i);
      }
    }
    if (inside_out) *inside_out = inside;
    return on - 10 * inside;
  };
  std::mt19937_64 rng(options.seed);
  int best = -1;
  Eigen::Vector3d best_centre = Eigen::Vector3d::Zero();
  for (int it = 0; it < options.iterations; ++it) {
    Eigen::Vector3d centre;
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      const size_t n0 = face[k][0].size(), n1 = face[k][1].size();
      if (n0 + n1 == 0) {
        ok = false;
        break;
      }
      const size_t pick = std::uniform_int_distribution<size_t>(0, n0 + n1 - 1)(rng);
      const int sign = pick < n0 ? 0 : 1;
      const int i = sign == 0 ? face[k][0][pick] : face[k][1][pick - n0];
      centre[k] = points.positions(i, k) - (sign ? 1.0 : -1.0) * h[k];
    }
    if (!ok) break;
    const int sc = score(centre, nullptr, nullptr);
    if (sc > best) best = sc, best_centre = centre;
  }
  if (best < 0) return std::nullopt;
  // Refine: per axis the median centre over the inliers on that axis's faces.
  for (int round = 0; round < 2; ++round) {
    std::vector<int> in;
    score(best_centre, &in, nullptr);
    box.centre = best_centre;
    for (int k = 0; k < 3; ++k) {
      std::vector<double> c;
      for (int i : in) {
        const double nk = points.normals(i, k);
        const Eigen::Vector3d p = points.positions.row(i).transpose();
        const Eigen::Vector3d d = (p - best_centre).cwiseAbs() - h + Eigen::Vector3d::Constant(box.corner_radius);
        if (std::abs(nk) > cos_normal && d[k] > 0 && d[(k + 1) % 3] <= 0 && d[(k + 2) % 3] <= 0)  // on the flat face
          c.push_back(points.positions(i, k) - (nk > 0 ? 1.0 : -1.0) * h[k]);
      }
      if (c.size() >= 10) best_centre[k] = Quantile(c, 0.5);
    }
  }
  std::vector<int> in;
  int inside = 0;
  score(best_centre, &in, &inside);
  report.top_inliers = static_cast<int>(in.size());
  report.inside = inside;
  box.centre = best_centre;
  if (static_cast<int>(in.size()) < options.min_inliers || inside > options.max_inside_fraction * in.size())
    return std::nullopt;
  return box;
}

}  // namespace

PointCloud RemoveHandRest(const PointCloud& points, const RestRemovalOptions& options, RestRemovalReport* report_out) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  RestRemovalReport report;
  report.method = ToString(options.method);
  const int n = points.NumPoints();
  report.points_in = n;
  const bool normals = points.HasNormals();
  std::vector<char> remove(n, 0);

  // height(i): signed distance of point i from the rest's surface (< 0 inside);
  // outward(i): the rest's outward normal there. Set per method below.
  auto remove_box = [&](const RestBox& box) {
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d p = points.positions.row(i).transpose();
      const double e = box.SignedDistance(p);
      if (e >= options.margin_mm) continue;
      const bool faces_rest = normals && points.normals.row(i).dot(box.Outward(p)) < -0.5;
      if (e > -options.contact_depth_mm && faces_rest) ++report.kept_touching;
      else remove[i] = 1;
    }
  };
  if (options.method == RestRemovalMethod::kKnown) {
    report.found = true;
    report.box = *options.known;
    remove_box(*options.known);
  } else if (options.method == RestRemovalMethod::kFit && n > 0) {
    if (const auto box = FitRestBox(points, options, report)) {
      report.found = true;
      report.box = *box;
      // The block's height and its place along the arm are fixed by its top, bottom,
      // distal and proximal faces; across the arm only its side faces fix it, and
      // they are often outside the working volume (seen on sim-50: 38 mm off). Below
      // the arm between those faces there is nothing but the rest, so the removal
      // spans across the arm.
      RestBox zone = *box;
      int across = 0;
      for (int k = 0; k < 3; ++k)
        if (std::abs(options.down.normalized()[k]) < 0.5 && std::abs(options.arm_direction.normalized()[k]) < 0.5) across = k;
      zone.half_extents[across] += 1000;
      remove_box(zone);
    }
  } else if (options.method == RestRemovalMethod::kPlane && n > 0) {
    const Eigen::Vector3d up = -options.down.normalized();
    Eigen::Vector3d along = options.arm_direction - options.arm_direction.dot(up) * up;
    along.normalize();
    const Eigen::Vector3d across = up.cross(along);
    // Candidates for the top: proximal points facing up.
    std::vector<double> s(n);
    for (int i = 0; i < n; ++i) s[i] = points.positions.row(i).dot(along);
    const double s_lo = Quantile(s, 0.01), s_hi = Quantile(s, 0.99);
    const double s_min = s_hi - options.proximal_fraction * (s_hi - s_lo);
    const double cos_facing = std::cos((options.max_tilt_degrees + options.normal_tolerance_degrees) * kPi / 180);
    std::vector<int> candidates;
    for (int i = 0; i < n; ++i)
      if (s[i] >= s_min && (!normals || points.normals.row(i).dot(up) > cos_facing)) candidates.push_back(i);
    const double cos_tilt = std::cos(options.max_tilt_degrees * kPi / 180);
    const double cos_normal = std::cos(options.normal_tolerance_degrees * kPi / 180);
    auto inliers_of = [&](const Eigen::Vector3d& nrm, double off, std::vector<int>* out) {
      int count = 0;
      for (int i : candidates) {
        if (std::abs(points.positions.row(i).dot(nrm) - off) > options.inlier_mm) continue;
        if (normals && points.normals.row(i).dot(nrm) < cos_normal) continue;
        ++count;
        if (out) out->push_back(i);
      }
      return count;
    };
    // A level plane is the rest's top only if the rest's shape says so: its top is
    // seen on both sides of the arm (the inliers span min_top_width_mm across), and
    // the arm and hand lie on it (most of the cloud is above it). The back of a hand
    // or forearm is level and flat enough to gather many inliers, but is narrower
    // and has the hand below it.
    auto is_top = [&](const Eigen::Vector3d& nrm, double off) {
      std::vector<int> in;
      const int count = inliers_of(nrm, off, &in);
      std::vector<double> v;
      for (int i : in) v.push_back(points.positions.row(i).dot(across));
      const double width = v.size() < 3 ? 0.0 : Quantile(v, 0.98) - Quantile(v, 0.02);
      int above = 0;
      for (int i = 0; i < n; ++i) above += points.positions.row(i).dot(nrm) - off > options.margin_mm;
      const double fraction = static_cast<double>(above) / n;
      if (count > report.best_plane_inliers)
        report.best_plane_inliers = count, report.best_plane_width = width, report.best_plane_fraction_above = fraction;
      return width >= options.min_top_width_mm && fraction >= options.min_fraction_above;
    };
    int best = 0;
    Eigen::Vector3d best_n = up;
    double best_off = 0;
    if (static_cast<int>(candidates.size()) >= options.min_inliers) {
      std::mt19937_64 rng(options.seed);
      std::uniform_int_distribution<size_t> pick(0, candidates.size() - 1);
      for (int it = 0; it < options.iterations; ++it) {
        const Eigen::Vector3d a = points.positions.row(candidates[pick(rng)]).transpose();
        const Eigen::Vector3d b = points.positions.row(candidates[pick(rng)]).transpose();
        const Eigen::Vector3d c = points.positions.row(candidates[pick(rng)]).transpose();
        Eigen::Vector3d nrm = (b - a).cross(c - a);
        if (nrm.norm() < 1e-6) continue;
        nrm.normalize();
        if (nrm.dot(up) < 0) nrm = -nrm;
        if (nrm.dot(up) < cos_tilt) continue;
        const double off = nrm.dot(a);
        const int count = inliers_of(nrm, off, nullptr);
        if (count > best && count >= options.min_inliers && is_top(nrm, off)) best = count, best_n = nrm, best_off = off;
      }
    }
    if (best >= options.min_inliers) {
      // Least squares on the inliers, then the inliers of that plane.
      std::vector<int> in;
      inliers_of(best_n, best_off, &in);
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int i : in) mean += points.positions.row(i).transpose();
      mean /= static_cast<double>(in.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int i : in) {
        const Eigen::Vector3d d = points.positions.row(i).transpose() - mean;
        cov += d * d.transpose();
      }
      Eigen::Vector3d nrm = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(0);
      if (nrm.dot(up) < 0) nrm = -nrm;
      if (nrm.dot(up) >= cos_tilt) best_n = nrm, best_off = nrm.dot(mean);
      in.clear();
      report.top_inliers = inliers_of(best_n, best_off, &in);
      if (report.top_inliers >= options.min_inliers && is_top(best_n, best_off)) {
        report.found = true;
        report.top_normal = best_n;
        report.top_offset = best_off;
        std::vector<double> u, v;
        for (int i : in) {
          u.push_back(points.positions.row(i).dot(along));
          v.push_back(points.positions.row(i).dot(across));
        }
        const double m = options.footprint_margin_mm;
        report.footprint[0] = Quantile(u, 0.002) - m, report.footprint[1] = Quantile(u, 0.998) + m;
        report.footprint[2] = Quantile(v, 0.002) - m, report.footprint[3] = Quantile(v, 0.998) + m;
        for (int i = 0; i < n; ++i) {
          const Eigen::Vector3d p = points.positions.row(i).transpose();
          const double pu = p.dot(along), pv = p.dot(across);
          if (pu < report.footprint[0] || pu > report.footprint[1] || pv < report.footprint[2] || pv > report.footprint[3])
            continue;
          const double e = p.dot(best_n) - best_off;  // height above the top
          if (e >= options.margin_mm) continue;
          const bool faces_rest = normals && points.normals.row(i).dot(best_n) < -0.5;
          if (e > -options.contact_depth_mm && faces_rest) ++report.kept_touching;
          else remove[i] = 1;
        }
      }
    }
  }

  int kept = 0;
  for (int i = 0; i < n; ++i) kept += !remove[i];
  report.removed = n - kept;
  PointCloud out;
  out.positions.resize(kept, 3);
  if (normals) out.normals.resize(kept, 3);
  const bool colours = points.HasColors();
  if (colours) out.colors.resize(kept, 3);
  for (int i = 0, k = 0; i < n; ++i) {
    if (remove[i]) continue;
    out.positions.row(k) = points.positions.row(i);
    if (normals) out.normals.row(k) = points.normals.row(i);
    if (colours) out.colors.row(k) = points.colors.row(i);
    ++k;
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (report_out) *report_out = report;
  return out;
}

}  // namespace hs::reconstruct
