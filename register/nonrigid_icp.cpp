#include "register/nonrigid_icp.h"

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCore>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.h"
#include "core/mesh_measures.h"

namespace hs::reg {

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::vector<std::pair<int, int>> UniqueEdges(const Faces& F) {
  std::vector<std::pair<int, int>> e;
  e.reserve(3 * F.rows());
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      e.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(e.begin(), e.end());
  e.erase(std::unique(e.begin(), e.end()), e.end());
  return e;
}

}  // namespace

void NicpOptions::Check() const {
  HS_CHECK(!stiffness.empty(), "empty stiffness schedule");
  for (double a : stiffness) HS_CHECK(a > 0 && std::isfinite(a), "stiffness ", a);
  HS_CHECK(max_iterations_per_stiffness >= 1, "max_iterations_per_stiffness ", max_iterations_per_stiffness);
  HS_CHECK(convergence_mm >= 0, "convergence_mm ", convergence_mm);
  HS_CHECK(gamma > 0, "gamma ", gamma);
  HS_CHECK(max_distance_mm > 0, "max_distance_mm ", max_distance_mm);
  HS_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180, "max_normal_angle_deg ", max_normal_angle_deg);
  HS_CHECK(landmark_weight >= 0, "landmark_weight ", landmark_weight);
}

nlohmann::json NicpResult::ToJson() const {
  return {{"iterations", iterations}, {"fitness", fitness}, {"inlier_rmse_mm", inlier_rmse},
          {"seconds", seconds}, {"solve_seconds", solve_seconds}};
}

BoundaryTest::BoundaryTest(const TriangleMesh& mesh) {
  const int nf = mesh.NumFaces();
  struct E {
    int a, b, face, corner;
  };
  std::vector<E> edges;
  edges.reserve(3 * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.F(f, (k + 1) % 3), b = mesh.F(f, (k + 2) % 3);
      edges.push_back({std::min(a, b), std::max(a, b), f, k});
    }
  std::sort(edges.begin(), edges.end(), [](const E& x, const E& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
  face_edge_mask_.assign(nf, 0);
  face_vertex_mask_.assign(nf, 0);
  std::vector<bool> boundary_vertex(mesh.NumVertices(), false);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].a == edges[i].a && edges[j].b == edges[i].b) ++j;
    if (j - i == 1) {
      face_edge_mask_[edges[i].face] |= 1u << edges[i].corner;
      boundary_vertex[edges[i].a] = boundary_vertex[edges[i].b] = true;
      ++num_boundary_edges_;
    }
    i = j;
  }
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      if (boundary_vertex[mesh.F(f, k)]) face_vertex_mask_[f] |= 1u << k;
}

bool BoundaryTest::OnBoundary(int face, const Eigen::Vector3d& bary) const {
  constexpr double kEps = 1e-4;
  for (int k = 0; k < 3; ++k) {
    if ((face_edge_mask_[face] >> k) & 1u && bary(k) < kEps) return true;
    if ((face_vertex_mask_[face] >> k) & 1u && bary(k) > 1.0 - kEps) return true;
  }
  return false;
}

NicpResult NonRigidIcp(const Vertices& V0_mm, const Faces& F, const TriangleMesh& scan, const SurfaceQuery& query,
                       const NicpOptions& o, const std::vector<bool>& excluded,
                       const std::vector<NicpLandmark>& landmarks) {
  o.Check();
  const auto start = Clock::now();
  const int n = static_cast<int>(V0_mm.rows());
  HS_CHECK(n > 0 && F.rows() > 0, "empty template");
  HS_CHECK(excluded.empty() || static_cast<int>(excluded.size()) == n, "excluded size ", excluded.size());
  for (const NicpLandmark& l : landmarks) HS_CHECK(l.vertex >= 0 && l.vertex < n, "landmark vertex ", l.vertex);

  // Normalised coordinates: centred, unit RMS radius.
  const Eigen::RowVector3d centre = V0_mm.colwise().mean();
  const double unit = std::sqrt((V0_mm.rowwise() - centre).rowwise().squaredNorm().mean());
  HS_CHECK(unit > 0, "degenerate template");
  const Vertices V0 = (V0_mm.rowwise() - centre) / unit;

  Vertices scan_normals(scan.NumFaces(), 3);
  for (int f = 0; f < scan.NumFaces(); ++f) {
    const Eigen::Vector3d a = scan.V.row(scan.F(f, 0)), b = scan.V.row(scan.F(f, 1)), c = scan.V.row(scan.F(f, 2));
    const Eigen::Vector3d nn = (b - a).cross(c - a);
    scan_normals.row(f) = nn.norm() > 0 ? (nn.normalized()).transpose() : Eigen::RowVector3d::Zero();
  }
  const BoundaryTest boundary(scan);

  const auto edges = UniqueEdges(F);
  std::vector<int> degree(n, 0);
  for (const auto& [a, b] : edges) ++degree[a], ++degree[b];
  const Eigen::Vector4d G2(1, 1, 1, o.gamma * o.gamma);

  std::vector<double> landmark_weight(n, 0.0);
  Eigen::MatrixXd landmark_rhs = Eigen::MatrixXd::Zero(4 * n, 3);
  for (const NicpLandmark& l : landmarks) {
    const double b2 = o.landmark_weight * o.landmark_weight;
    landmark_weight[l.vertex] += b2;
    const Eigen::Vector4d v(V0(l.vertex, 0), V0(l.vertex, 1), V0(l.vertex, 2), 1.0);
    const Eigen::RowVector3d p = (l.point.transpose() - centre) / unit;
    landmark_rhs.middleRows<4>(4 * l.vertex) += b2 * v * p;
  }

  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(4 * n, 3);
  for (int i = 0; i < n; ++i) X.block<3, 3>(4 * i, 0).setIdentity();
  auto Apply = [&](const Eigen::MatrixXd& Xm) {
    Vertices V(n, 3);
    for (int i = 0; i < n; ++i) {
      const Eigen::RowVector4d v(V0(i, 0), V0(i, 1), V0(i, 2), 1.0);
      V.row(i) = v * Xm.middleRows<4>(4 * i);
    }
    return V;
  };

  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> solver;
  bool analysed = false;
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(16 * n + 8 * edges.size());

  NicpResult result;
  Vertices V = V0;
  Eigen::VectorXd w(n);
  Vertices U(n, 3);
  const double max_distance = o.max_distance_mm / unit;
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);
  TriangleMesh current;
  current.F = F;
  for (double alpha : o.stiffness) {
    for (int it = 0; it < o.max_iterations_per_stiffness; ++it) {
      // Correspondences for the current surface.
      current.V = V;
      const Vertices normals = VertexNormals(current);
#pragma omp parallel for schedule(static)
      for (int i = 0; i < n; ++i) {
        w(i) = 0.0;
        if (!excluded.empty() && excluded[i]) continue;
        const Eigen::Vector3d p = V.row(i).transpose() * unit + centre.transpose();
        const SurfaceQuery::Hit h = query.Closest(p);
        U.row(i) = (h.point.transpose() - centre) / unit;
        if (h.distance / unit > max_distance) continue;
        if (normals.row(i).dot(scan_normals.row(h.face)) < cos_max) continue;
        if (o.reject_boundary && boundary.OnBoundary(h.face, h.barycentric)) continue;
        w(i) = 1.0;
      }
      // Normal equations A X = B.
      const auto solve_start = Clock::now();
      triplets.clear();
      const double a2 = alpha * alpha;
      Eigen::MatrixXd B = landmark_rhs;
      for (int i = 0; i < n; ++i) {
        const Eigen::Vector4d v(V0(i, 0), V0(i, 1), V0(i, 2), 1.0);
        const double wd = w(i) + landmark_weight[i];
        const Eigen::Matrix4d block = wd * v * v.transpose();
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c <= r; ++c)
            triplets.emplace_back(4 * i + r, 4 * i + c, block(r, c) + (r == c ? a2 * degree[i] * G2(r) : 0.0));
        if (w(i) > 0) B.middleRows<4>(4 * i) += w(i) * v * U.row(i);
      }
      for (const auto& [a, b] : edges)
        for (int r = 0; r < 4; ++r) triplets.emplace_back(4 * b + r, 4 * a + r, -a2 * G2(r));
      Eigen::SparseMatrix<double> A(4 * n, 4 * n);
      A.setFromTriplets(triplets.begin(), triplets.end());
      if (!analysed) {
        solver.analyzePattern(A);
        analysed = true;
      }
      solver.factorize(A);
      HS_CHECK(solver.info() == Eigen::Success, "NICP normal equations not positive definite (alpha ", alpha, ")");
      const Eigen::MatrixXd X_new = solver.solve(B);
      result.solve_seconds += Since(solve_start);
      ++result.iterations;
      const Vertices V_new = Apply(X_new);
      const double moved = (V_new - V).rowwise().norm().maxCoeff() * unit;
      X = X_new;
      V = V_new;
      if (moved < o.convergence_mm) break;
    }
  }

  result.V = (V * unit).rowwise() + centre;
  result.matched.assign(n, false);
  result.residual = query.Distances(result.V);
  double sq = 0;
  int matched = 0;
  for (int i = 0; i < n; ++i)
    if (w(i) > 0) {
      result.matched[i] = true;
      ++matched;
      sq += result.residual(i) * result.residual(i);
    }
  result.fitness = static_cast<double>(matched) / n;
  result.inlier_rmse = matched > 0 ? std::sqrt(sq / matched) : 0.0;
  result.seconds = Since(start);
  return result;
}

}  // namespace hs::reg
