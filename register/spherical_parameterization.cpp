#include "register/spherical_parameterization.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Dense>
#include <Spectra/SymEigsShiftSolver.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <numeric>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/timing.h"
#include "model/laplacian.h"

namespace hs::registration {

namespace {

using SparseMatrix = Eigen::SparseMatrix<double>;
using Solver = Eigen::CholmodSupernodalLLT<SparseMatrix>;
using Quad = __float128;  // GCC's software quadruple precision (113-bit mantissa)
constexpr double kFourPi = 4.0 * std::numbers::pi;

Eigen::VectorXd TriangleAreas(const Vertices& V, const Faces& F) {
  Eigen::VectorXd a(F.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d p0 = V.row(F(f, 0)), p1 = V.row(F(f, 1)), p2 = V.row(F(f, 2));
    a(f) = 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  return a;
}

// Centre at the area-weighted centroid and scale to area 4 pi.
void NormaliseArea(Vertices& X, const Faces& F) {
  const Eigen::VectorXd m = model::LumpedMass(X, F, model::MassType::kBarycentric);
  const double area = m.sum();
  const Eigen::RowVector3d c = (m.transpose() * X) / area;
  X.rowwise() -= c;
  X *= std::sqrt(kFourPi / area);
}

void NormaliseRows(Vertices& X) {
  for (Eigen::Index i = 0; i < X.rows(); ++i) X.row(i).normalize();
}

Eigen::Vector3d WeightedCentroid(const Vertices& X, const Eigen::VectorXd& w) {
  return (w.transpose() * X).transpose();
}

// Newton iterations on the centre of mass (Baden, Crane, Kazhdan 2018): a translation by c
// moves x to first order by 2 (I - x x^T) c, so c = -(2 J)^-1 mu with J = sum w (I - x x^T).
double MoebiusCentre(Vertices& X, const Eigen::VectorXd& w, const SphericalParameterizationOptions& o) {
  Eigen::Vector3d mu = WeightedCentroid(X, w);
  for (int it = 0; it < o.centring_max_iterations && mu.norm() > o.centring_tolerance; ++it) {
    Eigen::Matrix3d J = Eigen::Matrix3d::Identity() * w.sum() - X.transpose() * w.asDiagonal() * X;
    Eigen::Vector3d c = -0.5 * J.ldlt().solve(mu);
    if (!c.allFinite()) break;
    if (c.norm() > 0.5) c *= 0.5 / c.norm();
    X = MoebiusTranslate(X, c);
    mu = WeightedCentroid(X, w);
  }
  return mu.norm();
}

// Shift-invert operator (D K D - sigma I)^-1 for Spectra with D = M^-1/2: the generalised
// problem K phi = lambda M phi with lumped M in standard form, solved by CHOLMOD.
class ShiftInvertOp {
 public:
  using Scalar = double;
  explicit ShiftInvertOp(const SparseMatrix& A) : A_(A) {}
  Eigen::Index rows() const { return A_.rows(); }
  Eigen::Index cols() const { return A_.cols(); }
  void set_shift(double sigma) {
    SparseMatrix S = A_;
    for (Eigen::Index i = 0; i < S.rows(); ++i) S.coeffRef(i, i) -= sigma;
    solver_.compute(S);
    HS_CHECK(solver_.info() == Eigen::Success, "shift-invert factorisation failed, sigma ", sigma);
  }
  void perform_op(const double* x_in, double* y_out) const {
    Eigen::Map<const Eigen::VectorXd> x(x_in, A_.rows());
    Eigen::Map<Eigen::VectorXd> y(y_out, A_.rows());
    y = solver_.solve(x);
  }

 private:
  const SparseMatrix& A_;
  Solver solver_;
};

// Log heat kernel signature at each time, standardised per column (mass-weighted).
Eigen::MatrixXd HeatKernelSignatures(const Vertices& X, const Faces& F, const SphericalParameterizationOptions& o,
                                     const std::string& name, std::vector<std::string>& warnings) {
  const int n = static_cast<int>(X.rows());
  const int nev = std::min(o.hks_eigenpairs, n - 2);
  const SparseMatrix K = ScaleFreeCotangentStiffness(X, F);
  const Eigen::VectorXd m = model::LumpedMass(X, F, model::MassType::kBarycentric);
  const Eigen::VectorXd d = m.cwiseSqrt().cwiseInverse();
  const SparseMatrix A = d.asDiagonal() * K * d.asDiagonal();
  ShiftInvertOp op(A);
  const int ncv = std::min(n, 2 * nev + 1);
  Spectra::SymEigsShiftSolver<ShiftInvertOp> eigs(op, nev, ncv, -1e-3);
  eigs.init();
  eigs.compute(Spectra::SortRule::LargestMagn, 1000, 1e-8);
  if (eigs.info() != Spectra::CompInfo::Successful)
    throw InputError(Concat(name, ": the Laplace-Beltrami eigenproblem for the heat kernel signatures did not converge"));
  const Eigen::VectorXd lambda = eigs.eigenvalues().cwiseMax(0.0);
  const Eigen::MatrixXd phi = d.asDiagonal() * eigs.eigenvectors();  // M-orthonormal
  const double lambda_max = lambda.maxCoeff();
  Eigen::MatrixXd S(n, o.hks_times.size());
  const Eigen::MatrixXd phi2 = phi.array().square();
  for (size_t j = 0; j < o.hks_times.size(); ++j) {
    const double t = o.hks_times[j];
    if (lambda_max * t < 4.0)
      warnings.push_back(Concat(name, ": heat kernel signature at t = ", t, " is truncated (", nev,
                                " eigenpairs, largest eigenvalue ", lambda_max, ")"));
    const Eigen::VectorXd weights = (-t * lambda.array()).exp();
    Eigen::VectorXd h = (phi2 * weights).array().max(1e-300).log();
    const double mean = m.dot(h) / m.sum();
    const double sd = std::sqrt(m.dot((h.array() - mean).square().matrix()) / m.sum());
    S.col(j) = (h.array() - mean) / std::max(sd, 1e-12);
  }
  return S;
}

// Per face: log(sphere area share / surface area share) and the sphere areas.
double LogAreaRatios(const Vertices& X, const Faces& F, const Eigen::VectorXd& surface_face_share,
                     Eigen::VectorXd& sphere_area, Eigen::VectorXd& log_ratio) {
  sphere_area = TriangleAreas(X, F);
  const double total = sphere_area.sum();
  log_ratio.resize(F.rows());
  double mean_abs = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    log_ratio(f) = std::log(std::max(sphere_area(f) / total, 1e-300) / surface_face_share(f));
    mean_abs += surface_face_share(f) * std::abs(log_ratio(f));
  }
  return mean_abs / std::numbers::ln2;  // area-weighted mean |log2 ratio|
}

// Authalic evolution: a density-equalising flow on the sphere in log-density space. With
// d = log(sphere area share / surface area share) per face, the velocity v = grad(psi) with
// Delta psi = -(d - mean d) changes log areas at the rate div v = -(d - mean d): every region
// relaxes towards its share at a rate independent of its size, so a fingertip shrunk by 2^25
// grows as fast, relative to its own size, as the palm shrinks (the velocity of a small region
// scales with the region). Explicit steps X + tau v, re-projected; tau adapts (grows after a
// clean step, halved while triangles would fold). It runs for a fixed flow time (the sum of the
// taus), so that the template and a scan stop at comparable maps. Returns the iterations taken;
// keeps the best map.
int AuthalicEvolution(Vertices& X, const Faces& F, const Eigen::VectorXd& surface_face_share,
                      const SphericalParameterizationOptions& o) {
  const int n = static_cast<int>(X.rows());
  Solver solver;
  bool analysed = false;
  Eigen::VectorXd sphere_area, d;
  double best = LogAreaRatios(X, F, surface_face_share, sphere_area, d);
  Vertices best_X = X;
  double tau = o.authalic_step;
  int stalled = 0, it = 0;
  double elapsed = 0;  // flow time integrated so far
  const std::vector<std::vector<int>> neighbours = model::VertexNeighbours(n, F);
  for (; it < o.authalic_iterations && best > o.authalic_tolerance && elapsed < o.authalic_time; ++it) {
    const std::vector<char> was_flipped = InvertedFaces(X, F);
    const double total = sphere_area.sum();
    double mean_d = 0;
    for (Eigen::Index f = 0; f < F.rows(); ++f) mean_d += sphere_area(f) * d(f);
    mean_d /= total;
    // On fingertip triangles (edges of 1e-9 on the sphere after the conformal map) psi varies
    // by 1e-16 against values of order 1: below double precision. Mixed-precision iterative
    // refinement: psi and the residuals in quadruple precision (residuals in difference form,
    // sum_j w_ij (psi_i - psi_j)), corrections from the double Cholesky factor of K plus a
    // small diagonal (K alone is singular).
    const SparseMatrix K = ScaleFreeCotangentStiffness(X, F);
    SparseMatrix A = K;
    for (int i = 0; i < n; ++i) A.coeffRef(i, i) += 1e-8;
    if (!analysed) {
      solver.analyzePattern(A);
      analysed = true;
    }
    solver.factorize(A);
    if (solver.info() != Eigen::Success) break;
    // Weak form of Delta psi = -(d - mean d), i.e. div(grad psi) = -(d - mean d):
    // K psi = int (d - mean d) phi_i (K = -Delta, scale-free cotangents).
    std::vector<Quad> psi_q(n, 0), rhs_q(n, 0);
    {
      Quad sum = 0, weight_sum = 0;
      std::vector<Quad> vertex_area(n, 0);
      for (Eigen::Index f = 0; f < F.rows(); ++f)
        for (int k = 0; k < 3; ++k) {
          rhs_q[F(f, k)] += Quad(sphere_area(f)) * Quad(d(f) - mean_d) / 3;
          vertex_area[F(f, k)] += Quad(sphere_area(f)) / 3;
        }
      for (int i = 0; i < n; ++i) sum += rhs_q[i], weight_sum += vertex_area[i];
      for (int i = 0; i < n; ++i) rhs_q[i] -= sum * vertex_area[i] / weight_sum;  // exactly consistent
    }
    Eigen::VectorXd residual(n);
    for (int i = 0; i < n; ++i) residual(i) = static_cast<double>(rhs_q[i]);
    for (int refine = 0; refine <= o.authalic_refinements; ++refine) {
      const Eigen::VectorXd delta = solver.solve(residual);
      for (int i = 0; i < n; ++i) psi_q[i] += delta(i);
#pragma omp parallel for schedule(static)
      for (int i = 0; i < n; ++i) {
        Quad sum = 0;
        for (SparseMatrix::InnerIterator e(K, i); e; ++e)
          if (e.row() != i) sum -= Quad(e.value()) * (psi_q[i] - psi_q[e.row()]);
        residual(i) = static_cast<double>(rhs_q[i] - sum);
      }
    }
    // Differences of psi to vertex 0 of each face, exact in double after the subtraction.
    auto psi_difference = [&](int i, int j) { return static_cast<double>(psi_q[i] - psi_q[j]); };

    Vertices velocity = Vertices::Zero(n, 3);
    Eigen::VectorXd weight = Eigen::VectorXd::Zero(n);
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      const int idx[3] = {F(f, 0), F(f, 1), F(f, 2)};
      const Eigen::Vector3d p[3] = {X.row(idx[0]), X.row(idx[1]), X.row(idx[2])};
      const Eigen::Vector3d normal = (p[1] - p[0]).cross(p[2] - p[0]);
      const double double_area = normal.norm();
      if (!(double_area > 0)) continue;
      const Eigen::Vector3d unit = normal / double_area;
      // Differences of psi, not psi itself, times the edge normals (they sum to zero).
      const Eigen::Vector3d g = (psi_difference(idx[1], idx[0]) * unit.cross(p[0] - p[2]) +
                                 psi_difference(idx[2], idx[0]) * unit.cross(p[1] - p[0])) /
                                double_area;
      for (int k = 0; k < 3; ++k) {
        velocity.row(idx[k]) += 0.5 * double_area * g.transpose();
        weight(idx[k]) += 0.5 * double_area;
      }
    }
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3d v = velocity.row(i).transpose() / std::max(weight(i), 1e-300);
      const Eigen::Vector3d x = X.row(i).transpose();
      v -= v.dot(x) * x;
      if (!v.allFinite()) v.setZero();
      velocity.row(i) = v.transpose();
    }
    // Backtracking: tau is halved until the step, followed by a local untangling of the few
    // triangles it folds (slivers and long thin sphere triangles fold under almost any
    // motion), leaves no triangle inverted. The next step starts from the tau that worked,
    // grown by 1.5.
    const double max_speed = velocity.rowwise().norm().maxCoeff();
    if (max_speed > 0) tau = std::min(tau, o.authalic_max_move / max_speed);
    tau = std::min(tau, o.authalic_time - elapsed);
    Vertices Y;
    int halvings = 0;
    bool moved = false;
    for (; halvings < 40 && !moved; ++halvings, tau *= 0.5) {
      Y = X + tau * velocity;
      NormaliseRows(Y);
      const int bad = UntangleSphereMap(Y, F, was_flipped, neighbours, o.authalic_local_folds);
      moved = bad == 0;
      if (moved) break;
    }
    if (!moved) break;
    elapsed += tau;
    X = std::move(Y);
    const double current = LogAreaRatios(X, F, surface_face_share, sphere_area, d);
    tau = std::min(o.authalic_step, 1.5 * tau);
    const bool improved = current < best - o.authalic_min_improvement;
    if (current < best) {
      best = current;
      best_X = X;
    }
    stalled = improved ? 0 : stalled + 1;
    if (stalled >= 3 || tau < 1e-5) {
      ++it;
      break;
    }
  }
  X = std::move(best_X);
  return it;
}

}  // namespace

// Cotangent stiffness with a degeneracy test relative to the edge lengths: on the sphere the
// conformal map shrinks fingertip triangles to areas far below model::CotangentStiffness's
// absolute threshold, and cotangents do not depend on scale.
Eigen::SparseMatrix<double> ScaleFreeCotangentStiffness(const Vertices& V, const Faces& F) {
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(static_cast<size_t>(F.rows()) * 12);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int c = F(f, k), i = F(f, (k + 1) % 3), j = F(f, (k + 2) % 3);
      const Eigen::Vector3d a = V.row(i) - V.row(c), b = V.row(j) - V.row(c);
      const double sin_area = a.cross(b).norm();
      if (sin_area <= 1e-14 * a.norm() * b.norm()) continue;
      const double w = 0.5 * a.dot(b) / sin_area;
      t.emplace_back(i, j, -w);
      t.emplace_back(j, i, -w);
      t.emplace_back(i, i, w);
      t.emplace_back(j, j, w);
    }
  Eigen::SparseMatrix<double> K(V.rows(), V.rows());
  K.setFromTriplets(t.begin(), t.end());
  return K;
}

int UntangleSphereMap(Vertices& Y, const Faces& F, const std::vector<char>& ignore,
                      const std::vector<std::vector<int>>& neighbours, int max_folds, int rounds) {
  const int n = static_cast<int>(Y.rows());
  std::vector<char> fix(n, 0);
  int bad = 0;
  for (int round = 0; round <= rounds; ++round) {
    bad = 0;
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      if (!ignore[f] && FaceInverted(Y, F, f)) {
        ++bad;
        for (int k = 0; k < 3; ++k) fix[F(f, k)] = 1;
      }
    if (bad == 0 || bad > max_folds || round == rounds) break;
    if (round % 5 == 4) {
      const std::vector<char> region = fix;
      for (int i = 0; i < n; ++i)
        if (region[i])
          for (int j : neighbours[i]) fix[j] = 1;
    }
    const Vertices before = Y;
    for (int i = 0; i < n; ++i) {
      if (!fix[i]) continue;
      Eigen::Vector3d m = Eigen::Vector3d::Zero();
      for (int j : neighbours[i]) m += before.row(j).transpose();
      Y.row(i) = m.normalized().transpose();
    }
  }
  return bad;
}

void SphericalParameterizationOptions::Check() const {
  HS_CHECK(flow_time_step > 0 && std::isfinite(flow_time_step), "flow_time_step ", flow_time_step);
  HS_CHECK(flow_max_steps >= 1, "flow_max_steps ", flow_max_steps);
  HS_CHECK(flow_tolerance > 0, "flow_tolerance ", flow_tolerance);
  HS_CHECK(centring_max_iterations >= 0, "centring_max_iterations ", centring_max_iterations);
  HS_CHECK(centring_tolerance > 0, "centring_tolerance ", centring_tolerance);
  HS_CHECK(authalic_iterations >= 0, "authalic_iterations ", authalic_iterations);
  HS_CHECK(authalic_step > 0 && std::isfinite(authalic_step), "authalic_step ", authalic_step);
  HS_CHECK(authalic_tolerance >= 0, "authalic_tolerance ", authalic_tolerance);
  HS_CHECK(authalic_time > 0, "authalic_time ", authalic_time);
  HS_CHECK(authalic_min_improvement >= 0, "authalic_min_improvement ", authalic_min_improvement);
  HS_CHECK(authalic_max_move > 0, "authalic_max_move ", authalic_max_move);
  HS_CHECK(authalic_local_folds >= 0, "authalic_local_folds ", authalic_local_folds);
  HS_CHECK(authalic_refinements >= 0, "authalic_refinements ", authalic_refinements);
  for (double t : hks_times) HS_CHECK(t > 0 && std::isfinite(t), "hks time ", t);
  HS_CHECK(hks_times.empty() || hks_eigenpairs >= 2, "hks_eigenpairs ", hks_eigenpairs);
}

void CheckSphericalInput(const TriangleMesh& mesh, const std::string& name) {
  if (mesh.NumVertices() == 0 || mesh.NumFaces() == 0)
    throw InputError(Concat(name, ": empty mesh (", mesh.NumVertices(), " vertices, ", mesh.NumFaces(),
                            " faces); a spherical map needs a closed genus-0 surface"));
  if (!mesh.V.allFinite()) throw InputError(Concat(name, ": non-finite vertex coordinates"));
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (mesh.F(f, k) < 0 || mesh.F(f, k) >= mesh.NumVertices())
        throw InputError(Concat(name, ": face ", f, " names vertex ", mesh.F(f, k), " of ", mesh.NumVertices()));
  const MeshTopologyReport t = AnalyzeTopology(mesh);
  if (t.num_components != 1)
    throw InputError(Concat(name, ": ", t.num_components, " connected components; a spherical map needs one"));
  if (!t.watertight)
    throw InputError(Concat(name, ": not watertight (", t.num_boundary_edges, " boundary edges in ",
                            t.num_boundary_loops, " loops, ", t.num_nonmanifold_edges, " non-manifold edges, ",
                            t.num_nonmanifold_vertices, " non-manifold vertices, ", t.num_inconsistent_edges,
                            " inconsistently oriented edges); close holes first"));
  if (t.genus != 0)
    throw InputError(Concat(name, ": genus ", t.genus, " (", t.genus,
                            " handle(s), e.g. fused fingers); a spherical map needs genus 0"));
  if (t.num_unreferenced_vertices > 0)
    throw InputError(Concat(name, ": ", t.num_unreferenced_vertices, " vertices belong to no face; remove them first"));
}

Vertices MoebiusTranslate(const Vertices& X, const Eigen::Vector3d& c) {
  HS_CHECK(c.norm() < 1, "Moebius translation needs |c| < 1, got ", c.norm());
  Vertices Y(X.rows(), 3);
  const double c2 = c.squaredNorm();
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    const Eigen::Vector3d x = X.row(i).transpose();
    const double cx = c.dot(x);
    const Eigen::Vector3d y = ((1 - c2) * x + 2 * (1 + cx) * c) / (1 + 2 * cx + c2);
    Y.row(i) = y.normalized().transpose();
  }
  return Y;
}

bool FaceInverted(const Vertices& sphere, const Faces& F, Eigen::Index f) {
  const Eigen::Vector3d p0 = sphere.row(F(f, 0)), p1 = sphere.row(F(f, 1)), p2 = sphere.row(F(f, 2));
  return (p1 - p0).cross(p2 - p0).dot(p0 + p1 + p2) <= 0;
}

std::vector<char> InvertedFaces(const Vertices& sphere, const Faces& F) {
  std::vector<char> inverted(F.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) inverted[f] = FaceInverted(sphere, F, f);
  return inverted;
}

int CountFlippedFaces(const Vertices& sphere, const Faces& F) {
  const std::vector<char> inverted = InvertedFaces(sphere, F);
  return static_cast<int>(std::count(inverted.begin(), inverted.end(), 1));
}

AreaDistortion MeasureAreaDistortion(const Vertices& V, const Vertices& sphere, const Faces& F) {
  HS_CHECK(V.rows() == sphere.rows(), "vertex counts differ: ", V.rows(), " vs ", sphere.rows());
  AreaDistortion d;
  if (F.rows() == 0) return d;
  const Eigen::VectorXd a = TriangleAreas(V, F), s = TriangleAreas(sphere, F);
  const double total_a = a.sum(), total_s = s.sum();
  std::vector<std::pair<double, double>> logs(F.rows());  // |log2 ratio|, surface share
  d.min_ratio = std::numeric_limits<double>::infinity();
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const double share_a = a(f) / total_a, share_s = s(f) / total_s;
    const double ratio = share_a > 0 ? share_s / share_a : 1.0;
    const double l = std::abs(std::log2(std::max(ratio, 1e-300)));
    logs[f] = {l, share_a};
    d.mean_abs_log2 += share_a * l;
    d.max_abs_log2 = std::max(d.max_abs_log2, l);
    if (l <= 1.0) d.fraction_within_2x += share_a;
    if (share_a > 0) d.min_ratio = std::min(d.min_ratio, ratio);
  }
  std::sort(logs.begin(), logs.end());
  double acc = 0;
  for (const auto& [l, w] : logs) {
    acc += w;
    if (acc >= 0.95) {
      d.p95_abs_log2 = l;
      break;
    }
  }
  return d;
}

SphericalParameterization ComputeSphericalParameterization(const TriangleMesh& mesh,
                                                           const SphericalParameterizationOptions& o,
                                                           const std::string& name) {
  o.Check();
  CheckSphericalInput(mesh, name);
  const Faces& F = mesh.F;
  const int n = mesh.NumVertices();
  SphericalParameterization r;

  auto start = std::chrono::steady_clock::now();
  Vertices X0 = mesh.V;
  NormaliseArea(X0, F);
  const SparseMatrix K0 = ScaleFreeCotangentStiffness(X0, F);
  Vertices X = X0;
  Solver solver;
  {
    SparseMatrix A = K0;
    for (int i = 0; i < n; ++i) A.coeffRef(i, i) += 1.0;
    solver.analyzePattern(A);
  }
  for (r.flow_steps = 0; r.flow_steps < o.flow_max_steps;) {
    const Eigen::VectorXd m = model::LumpedMass(X, F, model::MassType::kBarycentric);
    SparseMatrix A = o.flow_time_step * K0;
    for (int i = 0; i < n; ++i) A.coeffRef(i, i) += m(i);
    solver.factorize(A);
    if (solver.info() != Eigen::Success)
      throw InputError(Concat(name, ": the curvature flow's system could not be factorised at step ", r.flow_steps,
                              " (degenerate triangles?)"));
    X = solver.solve(Eigen::MatrixXd(m.asDiagonal() * X));
    ++r.flow_steps;
    if (!X.allFinite()) throw InputError(Concat(name, ": the curvature flow diverged at step ", r.flow_steps));
    NormaliseArea(X, F);
    const Eigen::VectorXd radius = X.rowwise().norm();
    r.flow_radial_deviation = (radius.array() / radius.mean() - 1.0).abs().maxCoeff();
    if (r.flow_radial_deviation < o.flow_tolerance) break;
  }
  if (r.flow_radial_deviation >= o.flow_tolerance)
    r.warnings.push_back(Concat(name, ": the curvature flow stopped after ", r.flow_steps,
                                " steps with radial deviation ", r.flow_radial_deviation));
  NormaliseRows(X);
  r.flow_seconds = SecondsSince(start);

  start = std::chrono::steady_clock::now();
  Eigen::VectorXd share = model::LumpedMass(X0, F, model::MassType::kBarycentric);
  share /= share.sum();
  r.conformal_centroid_norm = MoebiusCentre(X, share, o);
  r.conformal_flipped_faces = CountFlippedFaces(X, F);
  r.conformal_distortion = MeasureAreaDistortion(X0, X, F);
  r.centring_seconds = SecondsSince(start);

  start = std::chrono::steady_clock::now();
  if (o.authalic_iterations > 0) {
    Eigen::VectorXd face_share = TriangleAreas(X0, F);
    face_share /= face_share.sum();
    r.authalic_iterations = AuthalicEvolution(X, F, face_share, o);
    if (o.authalic_recentre) {
      // A Moebius map is conformal, but it can invert a few tiny triangles numerically: those
      // are untangled; if that fails, the evolved map is kept as it was (unless it has
      // inverted triangles itself).
      Vertices Y = X;
      MoebiusCentre(Y, share, o);
      const std::vector<char> none(F.rows(), 0);
      if (CountFlippedFaces(X, F) > 0 || UntangleSphereMap(Y, F, none, model::VertexNeighbours(n, F), 1000) == 0)
        X = std::move(Y);
    }
  }
  r.centroid_norm = WeightedCentroid(X, share).norm();
  r.flipped_faces = CountFlippedFaces(X, F);
  r.distortion = MeasureAreaDistortion(X0, X, F);
  if (r.flipped_faces > 0)
    r.warnings.push_back(Concat(name, ": ", r.flipped_faces, " of ", F.rows(), " faces are inverted on the sphere"));
  r.authalic_seconds = SecondsSince(start);
  r.sphere = std::move(X);

  start = std::chrono::steady_clock::now();
  if (!o.hks_times.empty()) r.signals = HeatKernelSignatures(X0, F, o, name, r.warnings);
  r.hks_seconds = SecondsSince(start);
  return r;
}

}  // namespace hs::registration
