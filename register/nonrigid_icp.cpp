#include "register/nonrigid_icp.h"

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCore>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <queue>
#include <unordered_map>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/timing.h"

namespace hs::reg {

namespace {

using Clock = std::chrono::steady_clock;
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
  HS_CHECK(node_spacing_mm >= 0, "node_spacing_mm ", node_spacing_mm);
  HS_CHECK(fine_iterations >= 0 && fine_stiffness > 0, "fine stage ", fine_iterations, " ", fine_stiffness);
  HS_CHECK(max_distance_mm > 0, "max_distance_mm ", max_distance_mm);
  HS_CHECK(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180, "max_normal_angle_deg ", max_normal_angle_deg);
  HS_CHECK(reverse_weight >= 0, "reverse_weight ", reverse_weight);
  HS_CHECK(landmark_weight >= 0, "landmark_weight ", landmark_weight);
}

nlohmann::json NicpResult::ToJson() const {
  return {{"iterations", iterations}, {"num_nodes", num_nodes}, {"fitness", fitness}, {"inlier_rmse_mm", inlier_rmse},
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

namespace {

// The deformation graph: nodes, their edges and every vertex's blend weights.
struct DeformationGraph {
  int num_nodes = 0;
  std::vector<std::pair<int, int>> edges;                   // node pairs
  std::vector<std::vector<std::pair<int, double>>> blend;   // per vertex: (node, weight), weights sum 1
};

DeformationGraph BuildGraph(const Vertices& V, const Faces& F, double spacing) {
  const int n = static_cast<int>(V.rows());
  DeformationGraph g;
  if (spacing <= 0) {
    g.num_nodes = n;
    g.edges = UniqueEdges(F);
    g.blend.resize(n);
    for (int i = 0; i < n; ++i) g.blend[i] = {{i, 1.0}};
    return g;
  }
  // Poisson-disk nodes over a hash grid of cell size `spacing`.
  std::unordered_map<std::int64_t, std::vector<int>> grid;
  auto key = [&](int x, int y, int z) {
    return (static_cast<std::int64_t>(x) * 73856093) ^ (static_cast<std::int64_t>(y) * 19349663) ^
           (static_cast<std::int64_t>(z) * 83492791);
  };
  std::vector<int> node_vertex;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = V.row(i).transpose();
    const int cx = static_cast<int>(std::floor(p.x() / spacing)), cy = static_cast<int>(std::floor(p.y() / spacing)),
              cz = static_cast<int>(std::floor(p.z() / spacing));
    bool near = false;
    for (int dx = -1; dx <= 1 && !near; ++dx)
      for (int dy = -1; dy <= 1 && !near; ++dy)
        for (int dz = -1; dz <= 1 && !near; ++dz) {
          auto it = grid.find(key(cx + dx, cy + dy, cz + dz));
          if (it == grid.end()) continue;
          for (int k : it->second)
            if ((V.row(node_vertex[k]) - V.row(i)).squaredNorm() < spacing * spacing) {
              near = true;
              break;
            }
        }
    if (near) continue;
    grid[key(cx, cy, cz)].push_back(static_cast<int>(node_vertex.size()));
    node_vertex.push_back(i);
  }
  g.num_nodes = static_cast<int>(node_vertex.size());
  // Nearest node along the surface (multi-source Dijkstra over the edges).
  std::vector<std::vector<std::pair<int, double>>> adj(n);
  for (const auto& [a, b] : UniqueEdges(F)) {
    const double len = (V.row(a) - V.row(b)).norm();
    adj[a].push_back({b, len});
    adj[b].push_back({a, len});
  }
  std::vector<double> dist(n, std::numeric_limits<double>::infinity());
  std::vector<int> owner(n, -1);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  for (int k = 0; k < g.num_nodes; ++k) {
    dist[node_vertex[k]] = 0;
    owner[node_vertex[k]] = k;
    queue.push({0.0, node_vertex[k]});
  }
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > dist[v]) continue;
    for (const auto& [u, len] : adj[v])
      if (d + len < dist[u]) {
        dist[u] = d + len;
        owner[u] = owner[v];
        queue.push({dist[u], u});
      }
  }
  std::vector<std::vector<int>> node_neighbours(g.num_nodes);
  for (int v = 0; v < n; ++v)
    for (const auto& [u, len] : adj[v])
      if (owner[u] >= 0 && owner[v] >= 0 && owner[u] != owner[v]) node_neighbours[owner[v]].push_back(owner[u]);
  for (int k = 0; k < g.num_nodes; ++k) {
    auto& nb = node_neighbours[k];
    std::sort(nb.begin(), nb.end());
    nb.erase(std::unique(nb.begin(), nb.end()), nb.end());
    for (int l : nb)
      if (k < l) g.edges.emplace_back(k, l);
  }
  // Blend weights: own node and its graph neighbours, (1 - d / R)^2 with R = 2 spacing.
  const double R = 2.0 * spacing;
  g.blend.resize(n);
  for (int v = 0; v < n; ++v) {
    const int k = owner[v];
    HS_CHECK(k >= 0, "vertex ", v, " is not connected to any deformation node");
    auto weight = [&](int node) {
      const double d = (V.row(node_vertex[node]) - V.row(v)).norm() / R;
      return d < 1 ? (1 - d) * (1 - d) : 0.0;
    };
    std::vector<std::pair<int, double>> b = {{k, std::max(weight(k), 1e-3)}};
    for (int l : node_neighbours[k]) {
      const double w = weight(l);
      if (w > 0) b.push_back({l, w});
    }
    double sum = 0;
    for (const auto& e : b) sum += e.second;
    for (auto& e : b) e.second /= sum;
    g.blend[v] = std::move(b);
  }
  return g;
}

Vertices FaceNormalsOfMesh(const Vertices& V, const Faces& F) {
  Vertices N(F.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const Eigen::Vector3d nn = (b - a).cross(c - a);
    N.row(f) = nn.norm() > 0 ? Eigen::RowVector3d(nn.normalized().transpose()) : Eigen::RowVector3d::Zero();
  }
  return N;
}

// The coarse stage's normal equations A(w, alpha) = C^T W C + alpha^2 S (C: vertex i's
// position sum_k b_ik [v_i 1] X_k; S: the node graph's Laplacian (x) G^2), assembled
// straight into the values of a fixed pattern. A vertex adds
// w_i b_ik b_il [v_i 1]^T [v_i 1] to the 4 x 4 block of each pair of its blend nodes, so
// one pass over the vertices' node pairs replaces the sparse product C^T W C, which
// rebuilt the pattern in every iteration.
class CoarseNormalEquations {
 public:
  CoarseNormalEquations(const DeformationGraph& graph, const Vertices& V0, const Eigen::Vector4d& G2) {
    const int n = static_cast<int>(V0.rows());
    std::unordered_map<std::int64_t, int> pair_id;
    auto pair_of = [&](int k, int l) {  // block row k >= block column l
      const std::int64_t key = static_cast<std::int64_t>(k) * graph.num_nodes + l;
      const auto [it, added] = pair_id.emplace(key, static_cast<int>(pairs_.size()));
      if (added) pairs_.emplace_back(k, l);
      return it->second;
    };
    vertex_offsets_.assign(n + 1, 0);
    for (int i = 0; i < n; ++i) {
      for (const auto& [k, bk] : graph.blend[i])
        for (const auto& [l, bl] : graph.blend[i])
          if (k >= l) {
            vertex_pairs_.push_back(pair_of(k, l));
            vertex_coefficients_.push_back(bk * bl);
          }
      vertex_offsets_[i + 1] = static_cast<int>(vertex_pairs_.size());
    }
    std::vector<std::pair<int, int>> stiffness_entries;  // (pair, diagonal sign)
    for (const auto& [a, b] : graph.edges) {
      stiffness_entries.emplace_back(pair_of(a, a), 1);
      stiffness_entries.emplace_back(pair_of(b, b), 1);
      stiffness_entries.emplace_back(pair_of(std::max(a, b), std::min(a, b)), -1);
    }
    stiffness_blocks_.assign(16 * pairs_.size(), 0.0);
    for (const auto& [p, sign] : stiffness_entries)
      for (int r = 0; r < 4; ++r) stiffness_blocks_[16 * p + 5 * r] += sign * G2(r);
    vertex_outer_.resize(n);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector4d v(V0(i, 0), V0(i, 1), V0(i, 2), 1.0);
      vertex_outer_[i] = v * v.transpose();
    }
    // The pattern (both triangles, as CHOLMOD was given C^T W C before); each value's
    // source is its block entry 16 pair + 4 r + c (the blocks are symmetric).
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(32 * pairs_.size());
    for (int p = 0; p < static_cast<int>(pairs_.size()); ++p) {
      const auto [k, l] = pairs_[p];
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) {
          const double source = 16 * p + 4 * r + c;
          t.emplace_back(4 * k + r, 4 * l + c, source);
          if (k != l) t.emplace_back(4 * l + c, 4 * k + r, source);
        }
    }
    A_.resize(4 * graph.num_nodes, 4 * graph.num_nodes);
    A_.setFromTriplets(t.begin(), t.end());
    A_.makeCompressed();
    value_source_.resize(A_.nonZeros());
    for (Eigen::Index e = 0; e < A_.nonZeros(); ++e) value_source_[e] = static_cast<int>(A_.valuePtr()[e]);
  }

  // A for the per-vertex data weights w (#V) and stiffness alpha.
  const Eigen::SparseMatrix<double>& Assemble(const Eigen::VectorXd& w, double alpha) {
    std::vector<double> blocks(stiffness_blocks_.size());
    const double a2 = alpha * alpha;
    for (size_t e = 0; e < blocks.size(); ++e) blocks[e] = a2 * stiffness_blocks_[e];
    for (int i = 0; i < static_cast<int>(vertex_outer_.size()); ++i) {
      const Eigen::Matrix4d wv = w(i) * vertex_outer_[i];
      for (int j = vertex_offsets_[i]; j < vertex_offsets_[i + 1]; ++j) {
        Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> block(&blocks[16 * vertex_pairs_[j]]);
        block.noalias() += vertex_coefficients_[j] * wv;
      }
    }
    double* values = A_.valuePtr();
    for (size_t e = 0; e < value_source_.size(); ++e) values[e] = blocks[value_source_[e]];
    return A_;
  }

 private:
  std::vector<std::pair<int, int>> pairs_;      // node blocks (k >= l) of the lower triangle
  std::vector<int> vertex_offsets_;             // #V + 1, into vertex_pairs_ / vertex_coefficients_
  std::vector<int> vertex_pairs_;               // per vertex: the pairs of its blend nodes ...
  std::vector<double> vertex_coefficients_;     // ... and b_ik b_il
  std::vector<Eigen::Matrix4d> vertex_outer_;   // [v 1]^T [v 1] (rest, normalised)
  std::vector<double> stiffness_blocks_;        // 16 per pair: S's block, row-major
  std::vector<int> value_source_;               // per nonzero of A_: 16 pair + 4 r + c
  Eigen::SparseMatrix<double> A_;
};

}  // namespace

NicpResult NonRigidIcp(const Vertices& V0_mm, const Faces& F, const TriangleMesh& scan, const TriangleTree& query,
                       const NicpOptions& o, const NicpTemplateRegions& regions,
                       const std::vector<NicpLandmark>& landmarks) {
  o.Check();
  const auto start = Clock::now();
  const int n = static_cast<int>(V0_mm.rows());
  HS_CHECK(n > 0 && F.rows() > 0, "empty template");
  const std::vector<bool>& excluded = regions.excluded;
  HS_CHECK(excluded.empty() || static_cast<int>(excluded.size()) == n, "excluded size ", excluded.size());
  for (const NicpLandmark& l : landmarks) HS_CHECK(l.vertex >= 0 && l.vertex < n, "landmark vertex ", l.vertex);
  for (int v : regions.wrist_ring) HS_CHECK(v >= 0 && v < n, "wrist ring vertex ", v);
  for (int v : regions.palm_centre) HS_CHECK(v >= 0 && v < n, "palm centre vertex ", v);

  NicpResult result;
  const Vertices scan_face_normals = FaceNormalsOfMesh(scan.V, scan.F);
  TriangleMesh scan_copy;
  scan_copy.V = scan.V;
  scan_copy.F = scan.F;
  const Vertices scan_vertex_normals = VertexNormals(scan_copy);
  const BoundaryTest boundary(scan);
  std::vector<bool> excluded_face(F.rows(), false);
  if (!excluded.empty())
    for (int f = 0; f < F.rows(); ++f)
      excluded_face[f] = excluded[F(f, 0)] || excluded[F(f, 1)] || excluded[F(f, 2)];
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);

  // Data weights and targets (mm) of every vertex for the current surface V (mm):
  // template -> scan closest points, plus the mean of the scan vertices that pull it.
  Eigen::VectorXd weight(n);
  Vertices target(n, 3);
  std::vector<bool> forward_match(n, false);
  // Kept between iterations: per vertex its last scan face and per scan vertex its last
  // template face (the searches' hints), and the template's tree (refitted).
  std::vector<int> scan_hint(n, -1), template_hint(scan.NumVertices(), -1);
  std::optional<TriangleTree> template_tree;
  // Both query sets in spatial order (coherent queries, triangle_tree.h).
  const std::vector<int> vertex_order = SpatialOrder(V0_mm);
  const int scan_stride = o.reverse_samples > 0 ? std::max(1, scan.NumVertices() / o.reverse_samples) : 1;
  const std::vector<int> sample_order =
      SpatialSampleOrder(scan.V, (scan.NumVertices() + scan_stride - 1) / scan_stride, scan_stride);
  auto Correspond = [&](const Vertices& V) {
    TriangleMesh current;
    current.V = V;
    current.F = F;
    const Vertices normals = VertexNormals(current);
#pragma omp parallel for schedule(static)
    for (int k = 0; k < n; ++k) {
      const int i = vertex_order[k];
      weight(i) = 0.0;
      forward_match[i] = false;
      target.row(i).setZero();
      if (!excluded.empty() && excluded[i]) continue;
      const TriangleTree::Hit h = query.Closest(V.row(i).transpose(), scan_hint[i], o.max_distance_mm);
      if (h.face < 0) continue;
      scan_hint[i] = h.face;
      if (h.distance > o.max_distance_mm) continue;
      if (normals.row(i).dot(scan_face_normals.row(h.face)) < cos_max) continue;
      if (o.reject_boundary && boundary.OnBoundary(h.face, h.barycentric)) continue;
      weight(i) = 1.0;
      target.row(i) = h.point.transpose();
      forward_match[i] = true;
    }
    if (o.reverse_weight <= 0) return;
    if (template_tree) {
      template_tree->Refit(V);
    } else {
      template_tree.emplace(V, F);
    }
    const TriangleTree& template_query = *template_tree;
    const Vertices template_face_normals = FaceNormalsOfMesh(V, F);
    bool has_plane = !regions.wrist_ring.empty() && !regions.palm_centre.empty();
    Eigen::Vector3d wrist = Eigen::Vector3d::Zero(), axis = Eigen::Vector3d::UnitY();
    if (has_plane) {
      for (int v : regions.wrist_ring) wrist += V.row(v).transpose();
      wrist /= regions.wrist_ring.size();
      Eigen::Vector3d palm = Eigen::Vector3d::Zero();
      for (int v : regions.palm_centre) palm += V.row(v).transpose();
      palm /= regions.palm_centre.size();
      axis = (palm - wrist).normalized();
    }
    const int ns = scan.NumVertices();
    std::vector<int> pulled(ns, -1);
#pragma omp parallel for schedule(static)
    for (int k = 0; k < static_cast<int>(sample_order.size()); ++k) {
      const int s = sample_order[k] * scan_stride;
      const Eigen::Vector3d p = scan.V.row(s).transpose();
      if (has_plane && (p - wrist).dot(axis) < 0) continue;
      const TriangleTree::Hit h = template_query.Closest(p, template_hint[s], o.max_distance_mm);
      if (h.face < 0) continue;
      template_hint[s] = h.face;
      if (h.distance > o.max_distance_mm || excluded_face[h.face]) continue;
      if (scan_vertex_normals.row(s).dot(template_face_normals.row(h.face)) < cos_max) continue;
      int corner;
      h.barycentric.maxCoeff(&corner);
      pulled[s] = F(h.face, corner);
    }
    for (int s = 0; s < ns; ++s) {
      const int i = pulled[s];
      if (i < 0) continue;
      weight(i) += o.reverse_weight * scan_stride;
      target.row(i) += o.reverse_weight * scan_stride * scan.V.row(s);
    }
    for (int i = 0; i < n; ++i)
      if (weight(i) > 0) target.row(i) /= weight(i);
  };

  // Coarse stage: affine maps on the deformation graph, in normalised coordinates
  // (centred, unit RMS radius) so that alpha does not depend on the hand's size.
  const Eigen::RowVector3d centre = V0_mm.colwise().mean();
  const double unit = std::sqrt((V0_mm.rowwise() - centre).rowwise().squaredNorm().mean());
  HS_CHECK(unit > 0, "degenerate template");
  const Vertices V0 = (V0_mm.rowwise() - centre) / unit;
  const DeformationGraph graph = BuildGraph(V0_mm, F, o.node_spacing_mm);
  const int m = graph.num_nodes;
  result.num_nodes = m;
  // C (#V x 4m): x_i = sum_k b_ik [v_i 1] X_k.
  Eigen::SparseMatrix<double, Eigen::RowMajor> C(n, 4 * m);
  {
    std::vector<Eigen::Triplet<double>> t;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector4d v(V0(i, 0), V0(i, 1), V0(i, 2), 1.0);
      for (const auto& [k, b] : graph.blend[i])
        for (int r = 0; r < 4; ++r) t.emplace_back(i, 4 * k + r, b * v(r));
    }
    C.setFromTriplets(t.begin(), t.end());
  }
  CoarseNormalEquations normal_equations(graph, V0, Eigen::Vector4d(1, 1, 1, o.gamma * o.gamma));
  Eigen::VectorXd landmark_w = Eigen::VectorXd::Zero(n);
  Vertices landmark_p = Vertices::Zero(n, 3);
  for (const NicpLandmark& l : landmarks) {
    const double b2 = o.landmark_weight * o.landmark_weight;
    landmark_w(l.vertex) += b2;
    landmark_p.row(l.vertex) += b2 * l.point.transpose();
  }

  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> coarse_solver;
  bool analysed = false;
  Vertices V = V0_mm;
  for (double alpha : o.stiffness) {
    for (int it = 0; it < o.max_iterations_per_stiffness; ++it) {
      Correspond(V);
      const auto solve_start = Clock::now();
      // Tiny weights keep A positive definite where a node has no data (a whole hole).
      Eigen::VectorXd w = (weight + landmark_w).cwiseMax(1e-9);
      Vertices T(n, 3);
      for (int i = 0; i < n; ++i) {
        const Eigen::RowVector3d p = weight(i) * target.row(i) + landmark_p.row(i);
        T.row(i) = (p / w(i) - centre) / unit;
      }
      const Eigen::SparseMatrix<double>& A = normal_equations.Assemble(w, alpha);
      const Eigen::MatrixXd B = Eigen::MatrixXd(C.transpose() * (w.asDiagonal() * T));
      if (!analysed) {
        coarse_solver.analyzePattern(A);
        analysed = true;
      }
      coarse_solver.factorize(A);
      HS_CHECK(coarse_solver.info() == Eigen::Success, "NICP normal equations not positive definite (alpha ", alpha, ")");
      const Eigen::MatrixXd X = coarse_solver.solve(B);
      result.solve_seconds += SecondsSince(solve_start);
      ++result.iterations;
      const Vertices V_new = (Vertices(C * X) * unit).rowwise() + centre;
      const double moved = (V_new - V).rowwise().norm().maxCoeff();
      V = V_new;
      if (moved < o.convergence_mm) break;
    }
  }

  // Fine stage: per-vertex displacements with a membrane term (mm).
  if (o.fine_iterations > 0) {
    const auto edges = UniqueEdges(F);
    Eigen::SparseMatrix<double> L(n, n);
    {
      std::vector<Eigen::Triplet<double>> t;
      for (const auto& [a, b] : edges) {
        t.emplace_back(a, a, 1.0);
        t.emplace_back(b, b, 1.0);
        t.emplace_back(a, b, -1.0);
        t.emplace_back(b, a, -1.0);
      }
      for (int i = 0; i < n; ++i) t.emplace_back(i, i, 0.0);
      L.setFromTriplets(t.begin(), t.end());
    }
    const double l2 = o.fine_stiffness * o.fine_stiffness;
    Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> fine_solver;
    bool fine_analysed = false;
    for (int it = 0; it < o.fine_iterations; ++it) {
      Correspond(V);
      const auto solve_start = Clock::now();
      const Eigen::VectorXd w = weight + landmark_w;
      Vertices R(n, 3);
      for (int i = 0; i < n; ++i) {
        const Eigen::RowVector3d p = weight(i) * target.row(i) + landmark_p.row(i);
        R.row(i) = p - w(i) * V.row(i);
      }
      Eigen::SparseMatrix<double> A = l2 * L;
      A += Eigen::SparseMatrix<double>(w.asDiagonal());
      // A vertex set without any data (a whole part in a hole) would be singular.
      for (int i = 0; i < n; ++i) A.coeffRef(i, i) += 1e-8;
      if (!fine_analysed) {
        fine_solver.analyzePattern(A);
        fine_analysed = true;
      }
      fine_solver.factorize(A);
      HS_CHECK(fine_solver.info() == Eigen::Success, "NICP fine stage not positive definite");
      const Eigen::MatrixXd D = fine_solver.solve(Eigen::MatrixXd(R));
      result.solve_seconds += SecondsSince(solve_start);
      ++result.iterations;
      V += Vertices(D);
    }
  }

  Correspond(V);
  result.V = V;
  result.matched = forward_match;
  result.residual.resize(n);
#pragma omp parallel for schedule(static)
  for (int k = 0; k < n; ++k) {
    const int i = vertex_order[k];
    result.residual(i) = query.Closest(result.V.row(i).transpose(), scan_hint[i]).distance;
  }
  double sq = 0;
  int matched = 0;
  for (int i = 0; i < n; ++i)
    if (forward_match[i]) {
      ++matched;
      sq += result.residual(i) * result.residual(i);
    }
  result.fitness = static_cast<double>(matched) / n;
  result.inlier_rmse = matched > 0 ? std::sqrt(sq / matched) : 0.0;
  result.seconds = SecondsSince(start);
  return result;
}

}  // namespace hs::reg
