#include "register/spherical_correspondence.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <numeric>

#include "core/error.h"
#include "core/surface_distance.h"
#include "core/timing.h"

namespace hs::registration {

namespace {

constexpr double kPi = std::numbers::pi;

Eigen::Matrix3Xd FibonacciSphere(int n) {
  Eigen::Matrix3Xd P(3, n);
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    P.col(i) << r * std::cos(golden * i), r * std::sin(golden * i), z;
  }
  return P;
}

double RotationAngle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return std::acos(std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0));
}

// Per-vertex signals interpolated at points of a sphere mesh.
class SphereSampler {
 public:
  SphereSampler(const Vertices& sphere, const Faces& F, const Eigen::MatrixXd& signals)
      : F_(F), signals_(signals), query_(TriangleMesh{sphere, F, {}, {}, {}}) {}
  SurfaceQuery::Hit Locate(const Eigen::Vector3d& p) const { return query_.Closest(p); }
  Eigen::VectorXd Signal(const SurfaceQuery::Hit& h) const {
    Eigen::VectorXd s = Eigen::VectorXd::Zero(signals_.cols());
    for (int k = 0; k < 3; ++k) s += h.barycentric(k) * signals_.row(F_(h.face, k)).transpose();
    return s;
  }

 private:
  const Faces& F_;
  const Eigen::MatrixXd& signals_;
  SurfaceQuery query_;
};

// The scan's signals on a latitude-longitude grid, standardised per channel over the sphere's
// area, for constant-time bilinear look-ups while scoring rotations.
class SignalRaster {
 public:
  SignalRaster(const SphereSampler& sampler, int channels, int height)
      : h_(height), w_(2 * height), c_(channels), values_(static_cast<size_t>(h_) * w_ * c_) {
    std::vector<double> weights(h_);
#pragma omp parallel for schedule(dynamic, 4)
    for (int i = 0; i < h_; ++i) {
      const double theta = (i + 0.5) * kPi / h_;
      weights[i] = std::sin(theta);
      for (int j = 0; j < w_; ++j) {
        const double phi = (j + 0.5) * 2.0 * kPi / w_;
        const Eigen::Vector3d d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
        const Eigen::VectorXd s = sampler.Signal(sampler.Locate(d));
        for (int c = 0; c < c_; ++c) At(i, j, c) = static_cast<float>(s(c));
      }
    }
    for (int c = 0; c < c_; ++c) {
      double sw = 0, s1 = 0, s2 = 0;
      for (int i = 0; i < h_; ++i)
        for (int j = 0; j < w_; ++j) {
          sw += weights[i];
          s1 += weights[i] * At(i, j, c);
          s2 += weights[i] * At(i, j, c) * At(i, j, c);
        }
      const double mean = s1 / sw, sd = std::sqrt(std::max(s2 / sw - mean * mean, 1e-24));
      for (int i = 0; i < h_; ++i)
        for (int j = 0; j < w_; ++j) At(i, j, c) = static_cast<float>((At(i, j, c) - mean) / sd);
    }
  }
  // Sum over channels of t(c) times the raster at direction d (unit).
  double Dot(const Eigen::Vector3d& d, const float* t) const {
    const double theta = std::acos(std::clamp(d.z(), -1.0, 1.0));
    double phi = std::atan2(d.y(), d.x());
    if (phi < 0) phi += 2.0 * kPi;
    const double fi = std::clamp(theta / kPi * h_ - 0.5, 0.0, h_ - 1.0);
    const double fj = phi / (2.0 * kPi) * w_ - 0.5;
    const int i0 = std::min(static_cast<int>(fi), h_ - 2), j0f = static_cast<int>(std::floor(fj));
    const double a = fi - i0, b = fj - j0f;
    const int j0 = (j0f % w_ + w_) % w_, j1 = (j0 + 1) % w_;
    double sum = 0;
    for (int c = 0; c < c_; ++c) {
      const double v = (1 - a) * ((1 - b) * At(i0, j0, c) + b * At(i0, j1, c)) +
                       a * ((1 - b) * At(i0 + 1, j0, c) + b * At(i0 + 1, j1, c));
      sum += v * t[c];
    }
    return sum;
  }

 private:
  float& At(int i, int j, int c) { return values_[(static_cast<size_t>(i) * w_ + j) * c_ + c]; }
  float At(int i, int j, int c) const { return values_[(static_cast<size_t>(i) * w_ + j) * c_ + c]; }
  int h_, w_, c_;
  std::vector<float> values_;
};

// Template signals at sphere samples, standardised per channel.
struct Samples {
  Eigen::Matrix3Xd points;
  std::vector<float> values;  // #points x channels, row-major
  int channels = 0;
};

Samples SampleTemplate(const SphereSampler& sampler, int n, int channels) {
  Samples s;
  s.points = FibonacciSphere(n);
  s.channels = channels;
  s.values.resize(static_cast<size_t>(n) * channels);
  Eigen::MatrixXd v(n, channels);
#pragma omp parallel for
  for (int i = 0; i < n; ++i) v.row(i) = sampler.Signal(sampler.Locate(s.points.col(i))).transpose();
  for (int c = 0; c < channels; ++c) {
    const double mean = v.col(c).mean();
    const double sd = std::sqrt(std::max((v.col(c).array() - mean).square().mean(), 1e-24));
    v.col(c) = (v.col(c).array() - mean) / sd;
  }
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < channels; ++c) s.values[static_cast<size_t>(i) * channels + c] = static_cast<float>(v(i, c));
  return s;
}

double Score(const SignalRaster& raster, const Samples& s, const Eigen::Matrix3d& R) {
  double sum = 0;
  for (Eigen::Index i = 0; i < s.points.cols(); ++i)
    sum += raster.Dot(R * s.points.col(i), &s.values[static_cast<size_t>(i) * s.channels]);
  return sum / (static_cast<double>(s.points.cols()) * s.channels);
}

// Pattern search over small rotations about the three axes, halving the step when no
// neighbour improves.
Eigen::Matrix3d Refine(const SignalRaster& raster, const Samples& s, Eigen::Matrix3d R, double step,
                       double final_step, double& score) {
  score = Score(raster, s, R);
  while (step >= final_step) {
    bool improved = false;
    for (int axis = 0; axis < 3; ++axis)
      for (double sign : {-1.0, 1.0}) {
        const Eigen::Matrix3d candidate =
            Eigen::AngleAxisd(sign * step, Eigen::Vector3d::Unit(axis)).toRotationMatrix() * R;
        const double c = Score(raster, s, candidate);
        if (c > score) {
          score = c;
          R = candidate;
          improved = true;
        }
      }
    if (!improved) step *= 0.5;
  }
  return R;
}

}  // namespace

void SphericalCorrespondenceOptions::Check() const {
  parameterization.Check();
  flow.Check();
  HS_CHECK(!parameterization.hks_times.empty(), "the rotation search needs signals: hks_times is empty");
  HS_CHECK(rotation_grid_size >= 1, "rotation_grid_size ", rotation_grid_size);
  HS_CHECK(grid_samples >= 10 && refine_samples >= 10, "samples ", grid_samples, ", ", refine_samples);
  HS_CHECK(refine_candidates >= 1, "refine_candidates ", refine_candidates);
  HS_CHECK(refine_final_step_degrees > 0, "refine_final_step_degrees ", refine_final_step_degrees);
  HS_CHECK(raster_height >= 8, "raster_height ", raster_height);
}

std::vector<Eigen::Quaterniond> SuperFibonacciRotations(int n) {
  HS_CHECK(n >= 1, "n ", n);
  const double phi = std::sqrt(2.0), psi = 1.533751168755204288118041;
  std::vector<Eigen::Quaterniond> q(n);
  for (int i = 0; i < n; ++i) {
    const double s = i + 0.5, r = std::sqrt(s / n), R = std::sqrt(1.0 - s / n);
    const double alpha = 2.0 * kPi * s / phi, beta = 2.0 * kPi * s / psi;
    q[i] = Eigen::Quaterniond(R * std::cos(beta), r * std::sin(alpha), r * std::cos(alpha), R * std::sin(beta));
  }
  return q;
}

SphericalCorrespondenceResult ComputeSphericalCorrespondence(const TriangleMesh& template_mesh,
                                                             const TriangleMesh& scan,
                                                             const SphericalCorrespondenceOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  CheckSphericalInput(template_mesh, "template");
  CheckSphericalInput(scan, "scan");
  const SphericalParameterization t =
      ComputeSphericalParameterization(template_mesh, options.parameterization, "template");
  const double template_seconds = SecondsSince(start);
  SphericalCorrespondenceResult r = ComputeSphericalCorrespondence(template_mesh, t, scan, options);
  r.template_seconds = template_seconds;
  r.total_seconds += template_seconds;
  return r;
}

SphericalCorrespondenceResult ComputeSphericalCorrespondence(const TriangleMesh& template_mesh,
                                                             const SphericalParameterization& tsp,
                                                             const TriangleMesh& scan,
                                                             const SphericalCorrespondenceOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  CheckSphericalInput(template_mesh, "template");
  const int channels = static_cast<int>(options.parameterization.hks_times.size());
  HS_CHECK(tsp.sphere.rows() == template_mesh.V.rows() && tsp.signals.rows() == template_mesh.V.rows() &&
               tsp.signals.cols() == channels,
           "template parameterisation does not match: ", tsp.sphere.rows(), " sphere rows, ", tsp.signals.rows(),
           " x ", tsp.signals.cols(), " signals, for ", template_mesh.V.rows(), " vertices and ", channels, " times");
  SphericalCorrespondenceResult r;
  r.template_distortion = tsp.distortion;
  r.template_flipped_faces = tsp.flipped_faces;
  r.warnings = tsp.warnings;

  auto stage = std::chrono::steady_clock::now();
  r.scan_parameterization = ComputeSphericalParameterization(scan, options.parameterization, "scan");
  const SphericalParameterization& ssp = r.scan_parameterization;
  r.warnings.insert(r.warnings.end(), ssp.warnings.begin(), ssp.warnings.end());
  r.scan_seconds = SecondsSince(stage);

  stage = std::chrono::steady_clock::now();
  const SphereSampler template_sampler(tsp.sphere, template_mesh.F, tsp.signals);
  const SphereSampler scan_sampler(ssp.sphere, scan.F, ssp.signals);
  const SignalRaster raster(scan_sampler, channels, options.raster_height);
  const Samples coarse = SampleTemplate(template_sampler, options.grid_samples, channels);
  const Samples fine = SampleTemplate(template_sampler, options.refine_samples, channels);
  const std::vector<Eigen::Quaterniond> grid = SuperFibonacciRotations(options.rotation_grid_size);
  std::vector<double> grid_score(grid.size());
#pragma omp parallel for schedule(dynamic, 64)
  for (int g = 0; g < static_cast<int>(grid.size()); ++g) grid_score[g] = Score(raster, coarse, grid[g].toRotationMatrix());
  std::vector<int> order(grid.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return grid_score[a] > grid_score[b]; });
  // Spacing of the grid: the volume of SO(3) (pi^2 in the angle metric's units, times 8) shared out.
  const double spacing = std::cbrt(8.0 * kPi * kPi / static_cast<double>(grid.size()));
  std::vector<Eigen::Matrix3d> seeds;
  for (int g : order) {
    const Eigen::Matrix3d R = grid[g].toRotationMatrix();
    bool distinct = true;
    for (const auto& s : seeds) distinct = distinct && RotationAngle(R, s) > 20.0 * kPi / 180.0;
    if (distinct) seeds.push_back(R);
    if (static_cast<int>(seeds.size()) >= options.refine_candidates) break;
  }
  std::vector<Eigen::Matrix3d> refined(seeds.size());
  std::vector<double> refined_score(seeds.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (int s = 0; s < static_cast<int>(seeds.size()); ++s)
    refined[s] = Refine(raster, fine, seeds[s], 0.5 * spacing, options.refine_final_step_degrees * kPi / 180.0,
                        refined_score[s]);
  const int best = static_cast<int>(std::max_element(refined_score.begin(), refined_score.end()) - refined_score.begin());
  r.scan_sphere_from_template_sphere = refined[best];
  r.correlation = refined_score[best];
  r.runner_up_correlation = -1.0;
  for (size_t s = 0; s < refined.size(); ++s)
    if (RotationAngle(refined[s], refined[best]) > 30.0 * kPi / 180.0)
      r.runner_up_correlation = std::max(r.runner_up_correlation, refined_score[s]);
  if (r.runner_up_correlation > r.correlation - 0.05)
    r.warnings.push_back(Concat("scan: ambiguous rotation, correlation ", r.correlation, " vs ",
                                r.runner_up_correlation, " for a rotation at least 30 degrees away"));
  r.rotation_seconds = SecondsSince(stage);

  stage = std::chrono::steady_clock::now();
  Vertices moved = tsp.sphere * r.scan_sphere_from_template_sphere.transpose();
  if (options.refine_by_flow) {
    r.flow = RefineBySphericalFlow(moved, template_mesh.F, tsp.signals, ssp.sphere, scan.F, ssp.signals, options.flow);
    moved = r.flow.sphere;
    if (r.flow.flipped_faces > r.flow.flipped_faces_before)
      r.warnings.push_back(Concat("template: the spherical flow inverted ",
                                  r.flow.flipped_faces - r.flow.flipped_faces_before, " sphere triangles"));
  }
  r.flow_seconds = SecondsSince(stage);

  // Confidence: agreement of the signals at the matched points (standardised units), times
  // the scan map's linear shrink factor where it is above 1 (a small error on the sphere is a
  // large one on the surface there), zero on inverted sphere triangles.
  stage = std::chrono::steady_clock::now();
  const int n = template_mesh.NumVertices();
  r.vertices.resize(n, 3);
  r.confidence.resize(n);
  const double scan_area = [&] {
    double a = 0;
    for (Eigen::Index f = 0; f < scan.F.rows(); ++f)
      a += (scan.V.row(scan.F(f, 1)) - scan.V.row(scan.F(f, 0)))
               .cross(scan.V.row(scan.F(f, 2)) - scan.V.row(scan.F(f, 0)))
               .norm();
    return 0.5 * a;
  }();
#pragma omp parallel for schedule(dynamic, 256)
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d q = moved.row(i).transpose();
    const SurfaceQuery::Hit h = scan_sampler.Locate(q);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    Eigen::Vector3d s[3];
    Eigen::Vector3d x[3];
    for (int k = 0; k < 3; ++k) {
      const int v = scan.F(h.face, k);
      x[k] = scan.V.row(v).transpose();
      s[k] = ssp.sphere.row(v).transpose();
      p += h.barycentric(k) * x[k];
    }
    r.vertices.row(i) = p.transpose();
    const Eigen::Vector3d sphere_normal = (s[1] - s[0]).cross(s[2] - s[0]);
    const double sphere_share = 0.5 * sphere_normal.norm() / (4.0 * kPi);
    const double surface_share = 0.5 * (x[1] - x[0]).cross(x[2] - x[0]).norm() / scan_area;
    const double stretch = std::sqrt(surface_share / std::max(sphere_share, 1e-300));
    const double disagreement =
        (scan_sampler.Signal(h) - tsp.signals.row(i).transpose()).squaredNorm() / static_cast<double>(channels);
    const bool flipped = sphere_normal.dot(s[0] + s[1] + s[2]) <= 0;
    r.confidence(i) = flipped ? 0.0 : std::exp(-disagreement) * std::min(1.0, 1.0 / stretch);
  }
  r.mapping_seconds = SecondsSince(stage);
  r.total_seconds = SecondsSince(start);
  return r;
}

}  // namespace hs::registration
