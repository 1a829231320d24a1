#include "register/spherical_flow.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.h"
#include "core/surface_distance.h"
#include "core/timing.h"
#include "model/laplacian.h"
#include "register/spherical_parameterization.h"

namespace hs::registration {

namespace {

using FlowSparse = Eigen::SparseMatrix<double>;
using FlowSolver = Eigen::CholmodSupernodalLLT<FlowSparse>;

// Heat diffusion of per-vertex signals on a sphere mesh, (M + t K) S' = M S.
Eigen::MatrixXd FlowSmoothSignals(const Vertices& sphere, const Faces& F, const Eigen::MatrixXd& S, double t) {
  const Eigen::VectorXd m = model::LumpedMass(sphere, F, model::MassType::kBarycentric);
  FlowSparse A = t * ScaleFreeCotangentStiffness(sphere, F);
  for (Eigen::Index i = 0; i < A.rows(); ++i) A.coeffRef(i, i) += m(i);
  FlowSolver solver(A);
  HS_CHECK(solver.info() == Eigen::Success, "signal smoothing factorisation failed, t ", t);
  return solver.solve(Eigen::MatrixXd(m.asDiagonal() * S));
}

// Both signal sets standardised with the template's per-channel mean and sd (mass-weighted)
// and scaled by the channel weights: one affine map for both, so that a channel keeps its
// meaning (coordinates stay comparable).
void FlowStandardise(const Vertices& template_sphere, const Faces& template_F, Eigen::MatrixXd& T,
                     Eigen::MatrixXd& S, const std::vector<double>& weights) {
  const Eigen::VectorXd m = model::LumpedMass(template_sphere, template_F, model::MassType::kBarycentric);
  for (Eigen::Index c = 0; c < T.cols(); ++c) {
    const double mean = m.dot(T.col(c)) / m.sum();
    const double sd = std::sqrt(m.dot((T.col(c).array() - mean).square().matrix()) / m.sum());
    const double w = static_cast<size_t>(c) < weights.size() ? weights[c] : 1.0;
    T.col(c) = w * (T.col(c).array() - mean) / std::max(sd, 1e-12);
    S.col(c) = w * (S.col(c).array() - mean) / std::max(sd, 1e-12);
  }
}

// Per face of the scan's sphere mesh: the tangent gradient of each channel (C x 3 row-major in
// a #F x 3C matrix), of the linear interpolant.
Eigen::MatrixXd FlowFaceGradients(const Vertices& X, const Faces& F, const Eigen::MatrixXd& S) {
  const int C = static_cast<int>(S.cols());
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(F.rows(), 3 * C);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d p0 = X.row(F(f, 0)), p1 = X.row(F(f, 1)), p2 = X.row(F(f, 2));
    const Eigen::Vector3d normal = (p1 - p0).cross(p2 - p0);
    const double double_area = normal.norm();
    if (!(double_area > 0)) continue;
    const Eigen::Vector3d unit = normal / double_area;
    const Eigen::Vector3d g1 = unit.cross(p0 - p2) / double_area, g2 = unit.cross(p1 - p0) / double_area;
    for (int c = 0; c < C; ++c) {
      const Eigen::Vector3d g = (S(F(f, 1), c) - S(F(f, 0), c)) * g1 + (S(F(f, 2), c) - S(F(f, 0), c)) * g2;
      G.block<1, 3>(f, 3 * c) = g.transpose();
    }
  }
  return G;
}

struct FlowSample {
  Eigen::MatrixXd residual;  // #V x C
  std::vector<int> face;
  double misfit = 0;         // mass-weighted mean squared residual per channel
};

FlowSample FlowEvaluate(const Vertices& Q, const SurfaceQuery& scan_query, const Faces& scan_F,
                        const Eigen::MatrixXd& scan_signals, const Eigen::MatrixXd& template_signals,
                        const Eigen::VectorXd& weight) {
  const int n = static_cast<int>(Q.rows()), C = static_cast<int>(scan_signals.cols());
  FlowSample s;
  s.residual.resize(n, C);
  s.face.resize(n);
#pragma omp parallel for schedule(dynamic, 256)
  for (int i = 0; i < n; ++i) {
    const SurfaceQuery::Hit h = scan_query.Closest(Q.row(i).transpose());
    s.face[i] = h.face;
    Eigen::RowVectorXd v = Eigen::RowVectorXd::Zero(C);
    for (int k = 0; k < 3; ++k) v += h.barycentric(k) * scan_signals.row(scan_F(h.face, k));
    s.residual.row(i) = v - template_signals.row(i);
  }
  s.misfit = weight.dot(s.residual.rowwise().squaredNorm()) / (weight.sum() * C);
  return s;
}

Vertices FlowMove(const Vertices& Q, const Vertices& step) {
  Vertices out = Q + step;
  for (Eigen::Index i = 0; i < out.rows(); ++i) out.row(i).normalize();
  return out;
}

}  // namespace

void SphericalFlowOptions::Check() const {
  HS_CHECK(!smoothing_times.empty(), "the spherical flow needs at least one level");
  for (double t : smoothing_times) HS_CHECK(t > 0 && std::isfinite(t), "smoothing time ", t);
  for (double l : step_smoothing) HS_CHECK(l >= 0 && std::isfinite(l), "step smoothing ", l);
  HS_CHECK(iterations_per_level >= 0, "iterations_per_level ", iterations_per_level);
  HS_CHECK(max_step > 0, "max_step ", max_step);
  HS_CHECK(damping > 0, "damping ", damping);
  for (double w : channel_weights) HS_CHECK(w >= 0 && std::isfinite(w), "channel weight ", w);
}

SphericalFlowResult RefineBySphericalFlow(const Vertices& template_sphere, const Faces& template_faces,
                                          const Eigen::MatrixXd& template_signals, const Vertices& scan_sphere,
                                          const Faces& scan_faces, const Eigen::MatrixXd& scan_signals,
                                          const SphericalFlowOptions& o) {
  o.Check();
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(template_sphere.rows()), C = static_cast<int>(template_signals.cols());
  HS_CHECK(template_signals.rows() == n && scan_signals.rows() == scan_sphere.rows() && scan_signals.cols() == C,
           "signal shapes: template ", template_signals.rows(), " x ", C, " for ", n, " points, scan ",
           scan_signals.rows(), " x ", scan_signals.cols(), " for ", scan_sphere.rows());
  SphericalFlowResult r;
  r.sphere = template_sphere;
  r.flipped_faces_before = CountFlippedFaces(template_sphere, template_faces);
  const SurfaceQuery scan_query(TriangleMesh{scan_sphere, scan_faces, {}, {}, {}});
  // The template's sphere mesh as it was rotated: mass and stiffness of the smoothness term.
  const Eigen::VectorXd mass = model::LumpedMass(template_sphere, template_faces, model::MassType::kBarycentric);
  const FlowSparse K = ScaleFreeCotangentStiffness(template_sphere, template_faces);
  const std::vector<char> was_flipped = InvertedFaces(template_sphere, template_faces);
  const std::vector<std::vector<int>> neighbours = model::VertexNeighbours(n, template_faces);

  for (size_t level = 0; level < o.smoothing_times.size(); ++level) {
    const double t = o.smoothing_times[level];
    const double lambda = level < o.step_smoothing.size() ? o.step_smoothing[level] : 2.0 * t;
    Eigen::MatrixXd scan_s = FlowSmoothSignals(scan_sphere, scan_faces, scan_signals, t);
    Eigen::MatrixXd tpl_s = FlowSmoothSignals(template_sphere, template_faces, template_signals, t);
    FlowStandardise(template_sphere, template_faces, tpl_s, scan_s, o.channel_weights);
    const Eigen::MatrixXd grad = FlowFaceGradients(scan_sphere, scan_faces, scan_s);
    FlowSparse A = lambda * K;
    for (int i = 0; i < n; ++i) A.coeffRef(i, i) += mass(i);
    const FlowSolver smoother(A);
    HS_CHECK(smoother.info() == Eigen::Success, "flow smoothing factorisation failed");
    FlowSample current = FlowEvaluate(r.sphere, scan_query, scan_faces, scan_s, tpl_s, mass);
    for (int it = 0; it < o.iterations_per_level; ++it) {
      // Per-point Gauss-Newton steps in the tangent plane.
      double mean_j2 = 0;
      for (int i = 0; i < n; ++i) mean_j2 += grad.row(current.face[i]).squaredNorm();
      mean_j2 /= n;
      const double alpha = o.damping * mean_j2 / 2.0 + 1e-12;
      Vertices step(n, 3);
#pragma omp parallel for schedule(static)
      for (int i = 0; i < n; ++i) {
        Eigen::MatrixXd J(C, 3);
        for (int c = 0; c < C; ++c) J.row(c) = grad.block<1, 3>(current.face[i], 3 * c);
        const Eigen::Vector3d q = r.sphere.row(i).transpose();
        const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - q * q.transpose();
        J = J * P;
        const Eigen::Matrix3d H = J.transpose() * J + alpha * P + q * q.transpose();
        Eigen::Vector3d d = -H.ldlt().solve(J.transpose() * current.residual.row(i).transpose());
        d = P * d;
        if (!d.allFinite()) d.setZero();
        if (d.norm() > o.max_step) d *= o.max_step / d.norm();
        step.row(i) = d.transpose();
      }
      // The smoothness term: the steps diffused on the template's sphere mesh.
      Vertices smooth = smoother.solve(Eigen::MatrixXd(mass.asDiagonal() * step));
      for (int i = 0; i < n; ++i) {
        const Eigen::Vector3d q = r.sphere.row(i).transpose();
        Eigen::Vector3d d = smooth.row(i).transpose();
        d -= d.dot(q) * q;
        if (d.norm() > o.max_step) d *= o.max_step / d.norm();
        smooth.row(i) = d.transpose();
      }
      bool accepted = false;
      for (int halving = 0; halving < 4 && !accepted; ++halving, smooth *= 0.5) {
        Vertices Q = FlowMove(r.sphere, smooth);
        const int flips = UntangleSphereMap(Q, template_faces, was_flipped, neighbours, 200);
        if (flips > 0) continue;
        FlowSample next = FlowEvaluate(Q, scan_query, scan_faces, scan_s, tpl_s, mass);
        if (next.misfit >= current.misfit) continue;
        r.sphere = Q;
        current = std::move(next);
        accepted = true;
        ++r.iterations;
      }
      if (!accepted) break;
    }
    if (level + 1 == o.smoothing_times.size()) {
      r.final_misfit = current.misfit;
      // The initial misfit at the finest level's smoothing, for a like-for-like comparison.
      r.initial_misfit = FlowEvaluate(template_sphere, scan_query, scan_faces, scan_s, tpl_s, mass).misfit;
    }
  }
  r.flipped_faces = CountFlippedFaces(r.sphere, template_faces);
  r.seconds = SecondsSince(start);
  return r;
}

}  // namespace hs::registration
