#include "model/bbw.h"

#include <Eigen/SparseCholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/error.h"
#include "core/geometry.h"
#include "model/skeleton.h"

namespace hs::model {

using SparseMat = Eigen::SparseMatrix<double>;
using SparseRow = Eigen::SparseMatrix<double, Eigen::RowMajor>;

void BbwOptions::Check() const {
  HS_CHECK(handle_margin_mm >= 0.0, "handle_margin_mm ", handle_margin_mm);
  HS_CHECK(max_margin_fraction > 0.0 && max_margin_fraction < 1.0, "max_margin_fraction ", max_margin_fraction);
  HS_CHECK(max_active_set_iterations > 0, "max_active_set_iterations ", max_active_set_iterations);
  HS_CHECK(prune_threshold >= 0.0 && prune_threshold < 0.5, "prune_threshold ", prune_threshold);
}

nlohmann::json BbwOptions::ToJson() const {
  return {{"method", "bounded biharmonic weights (Jacobson 2011), primal-dual active set per free component"},
          {"handle_margin_mm", handle_margin_mm},
          {"max_margin_fraction", max_margin_fraction},
          {"rigid_palm", rigid_palm},
          {"mass_type", mass_type == MassType::kVoronoi ? "voronoi" : "barycentric"},
          {"max_active_set_iterations", max_active_set_iterations},
          {"prune_threshold", prune_threshold}};
}

nlohmann::json BbwReport::ToJson() const {
  return {{"num_vertices", num_vertices},
          {"num_handle_vertices", num_handle_vertices},
          {"num_free_vertices", num_free_vertices},
          {"num_components", num_components},
          {"largest_component", largest_component},
          {"num_orphan_vertices", num_orphan_vertices},
          {"num_qp_solves", num_qp_solves},
          {"num_bounded_solves", num_bounded_solves},
          {"total_active_set_iterations", total_active_set_iterations},
          {"max_active_set_iterations", max_active_set_iterations},
          {"converged", converged},
          {"worst_unconstrained_violation", worst_unconstrained_violation},
          {"seconds", seconds},
          {"max_partition_error", stats.max_partition_error},
          {"min_weight", stats.min_weight},
          {"max_weight", stats.max_weight},
          {"mean_bones_per_vertex", stats.mean_bones_per_vertex}};
}

namespace {

struct BoxQpResult {
  Eigen::VectorXd w;
  int iterations = 0;
  bool bounded = false;
  bool converged = true;
  double violation = 0.0;
};

SparseMat Restrict(const SparseMat& H, const std::vector<int>& keep_local, const std::vector<int>& map_to_sub) {
  std::vector<Eigen::Triplet<double>> t;
  for (int c : keep_local)
    for (SparseMat::InnerIterator it(H, c); it; ++it) {
      const int r = map_to_sub[it.row()];
      if (r >= 0) t.emplace_back(r, map_to_sub[c], it.value());
    }
  SparseMat out(static_cast<Eigen::Index>(keep_local.size()), static_cast<Eigen::Index>(keep_local.size()));
  out.setFromTriplets(t.begin(), t.end());
  return out;
}

// min 1/2 w^T H w + g^T w subject to 0 <= w <= 1, H SPD; w0 = the unconstrained minimiser.
BoxQpResult SolveBoxQp(const SparseMat& H, const Eigen::VectorXd& g, Eigen::VectorXd w0, int max_iterations) {
  BoxQpResult r;
  const int n = static_cast<int>(g.size());
  r.violation = std::max(0.0, std::max(-w0.minCoeff(), w0.maxCoeff() - 1.0));
  constexpr double kTol = 1e-10;
  if (r.violation <= kTol) {
    r.w = w0.cwiseMax(0.0).cwiseMin(1.0);
    return r;
  }
  r.bounded = true;
  const double c = H.diagonal().mean();
  Eigen::VectorXd w = std::move(w0);
  Eigen::VectorXd lambda = Eigen::VectorXd::Zero(n);  // lambda = -(H w + g)
  std::vector<signed char> state(n, 2), previous;    // -1 lower, 0 inactive, +1 upper
  r.converged = false;
  for (int iter = 0; iter < max_iterations; ++iter) {
    previous = state;
    for (int i = 0; i < n; ++i) {
      const double s = w(i) + lambda(i) / c;
      state[i] = s < 0.0 ? -1 : (s > 1.0 ? 1 : 0);
    }
    if (state == previous) {
      r.converged = true;
      break;
    }
    ++r.iterations;
    std::vector<int> inactive, map(n, -1);
    Eigen::VectorXd wa = Eigen::VectorXd::Zero(n);
    for (int i = 0; i < n; ++i) {
      if (state[i] == 0) {
        map[i] = static_cast<int>(inactive.size());
        inactive.push_back(i);
      } else if (state[i] == 1) {
        wa(i) = 1.0;
      }
    }
    Eigen::VectorXd rhs_full = -(g + H * wa);
    w = wa;
    if (!inactive.empty()) {
      const SparseMat Hii = Restrict(H, inactive, map);
      Eigen::SimplicialLDLT<SparseMat> ldlt(Hii);
      HS_CHECK(ldlt.info() == Eigen::Success, "BBW: factorisation of an inactive block failed");
      Eigen::VectorXd rhs(inactive.size());
      for (size_t k = 0; k < inactive.size(); ++k) rhs(k) = rhs_full(inactive[k]);
      const Eigen::VectorXd wi = ldlt.solve(rhs);
      for (size_t k = 0; k < inactive.size(); ++k) w(inactive[k]) = wi(k);
    }
    lambda = -(H * w + g);
    for (int i = 0; i < n; ++i)
      if (state[i] == 0) lambda(i) = 0.0;
  }
  // Exact at convergence; otherwise a feasible approximation.
  r.w = w.cwiseMax(0.0).cwiseMin(1.0);
  return r;
}

}  // namespace

SparseRow RawBoundedBiharmonicWeights(const Vertices& V, const Faces& F, const std::vector<int>& handle_bone,
                                      int num_bones, const BbwOptions& options, BbwReport* report) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const int nv = static_cast<int>(V.rows());
  HS_CHECK(static_cast<int>(handle_bone.size()) == nv, "", handle_bone.size(), " handle entries for ", nv, " vertices");
  HS_CHECK(num_bones > 0, "num_bones ", num_bones);
  BbwReport rep;
  rep.num_vertices = nv;
  for (int b : handle_bone) {
    HS_CHECK(b >= -1 && b < num_bones, "handle bone ", b);
    if (b >= 0) ++rep.num_handle_vertices;
  }
  rep.num_free_vertices = nv - rep.num_handle_vertices;

  const SparseMat K = CotangentStiffness(V, F);
  const Eigen::VectorXd mass = LumpedMass(V, F, options.mass_type);
  const double mean_mass = mass.sum() / std::max(1, nv);
  Eigen::VectorXd inv_mass(nv);
  for (int i = 0; i < nv; ++i) inv_mass(i) = 1.0 / std::max(mass(i), 1e-8 * mean_mass + 1e-300);
  const SparseMat Q = (K * inv_mass.asDiagonal() * K).pruned();

  // Components of free vertices over the sparsity graph of Q_ff.
  std::vector<int> component(nv, -1);
  std::vector<std::vector<int>> components;
  for (int s = 0; s < nv; ++s) {
    if (handle_bone[s] >= 0 || component[s] >= 0) continue;
    const int id = static_cast<int>(components.size());
    components.emplace_back();
    std::vector<int> stack{s};
    component[s] = id;
    while (!stack.empty()) {
      const int v = stack.back();
      stack.pop_back();
      components[id].push_back(v);
      for (SparseMat::InnerIterator it(Q, v); it; ++it) {
        const int u = static_cast<int>(it.row());
        if (handle_bone[u] < 0 && component[u] < 0) {
          component[u] = id;
          stack.push_back(u);
        }
      }
    }
  }
  rep.num_components = static_cast<int>(components.size());
  for (const auto& c : components) rep.largest_component = std::max(rep.largest_component, static_cast<int>(c.size()));

  std::vector<Eigen::Triplet<double>> triplets;
  for (int i = 0; i < nv; ++i)
    if (handle_bone[i] >= 0) triplets.emplace_back(i, handle_bone[i], 1.0);

  const int nc = static_cast<int>(components.size());
  std::vector<std::vector<Eigen::Triplet<double>>> local_triplets(nc);
  std::vector<BbwReport> local_reports(nc);
#pragma omp parallel for schedule(dynamic)
  for (int ci = 0; ci < nc; ++ci) {
    const std::vector<int>& verts = components[ci];
    const int n = static_cast<int>(verts.size());
    std::vector<int> local;  // local index -> vertex
    SparseMat H;
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(n, num_bones);  // Q_{C,h} * handle indicator of each bone
    {
      std::vector<int> to_local_sorted(verts);
      std::sort(to_local_sorted.begin(), to_local_sorted.end());
      auto local_of = [&](int g) {
        return static_cast<int>(std::lower_bound(to_local_sorted.begin(), to_local_sorted.end(), g) -
                                to_local_sorted.begin());
      };
      std::vector<Eigen::Triplet<double>> ht;
      for (int k = 0; k < n; ++k) {
        const int v = to_local_sorted[k];
        for (SparseMat::InnerIterator it(Q, v); it; ++it) {
          const int u = static_cast<int>(it.row());
          if (handle_bone[u] >= 0) {
            G(k, handle_bone[u]) += it.value();
          } else {
            ht.emplace_back(local_of(u), k, it.value());
          }
        }
      }
      H.resize(n, n);
      H.setFromTriplets(ht.begin(), ht.end());
      local = std::move(to_local_sorted);
    }
    BbwReport& r = local_reports[ci];
    std::vector<int> bones;
    for (int b = 0; b < num_bones; ++b)
      if (G.col(b).cwiseAbs().maxCoeff() > 0.0) bones.push_back(b);
    if (bones.empty()) {
      r.num_orphan_vertices = n;
      for (int k = 0; k < n; ++k) local_triplets[ci].emplace_back(local[k], 0, 1.0);
      continue;
    }
    Eigen::SimplicialLDLT<SparseMat> ldlt(H);
    HS_CHECK(ldlt.info() == Eigen::Success, "BBW: factorisation of a free component failed (", n, " vertices)");
    for (int b : bones) {
      const Eigen::VectorXd g = G.col(b);
      BoxQpResult qp = SolveBoxQp(H, g, ldlt.solve(-g), options.max_active_set_iterations);
      ++r.num_qp_solves;
      if (qp.bounded) ++r.num_bounded_solves;
      r.total_active_set_iterations += qp.iterations;
      r.max_active_set_iterations = std::max(r.max_active_set_iterations, qp.iterations);
      r.converged = r.converged && qp.converged;
      r.worst_unconstrained_violation = std::max(r.worst_unconstrained_violation, qp.violation);
      for (int k = 0; k < n; ++k)
        if (qp.w(k) > 0.0) local_triplets[ci].emplace_back(local[k], b, qp.w(k));
    }
  }
  for (int ci = 0; ci < nc; ++ci) {
    triplets.insert(triplets.end(), local_triplets[ci].begin(), local_triplets[ci].end());
    const BbwReport& r = local_reports[ci];
    rep.num_orphan_vertices += r.num_orphan_vertices;
    rep.num_qp_solves += r.num_qp_solves;
    rep.num_bounded_solves += r.num_bounded_solves;
    rep.total_active_set_iterations += r.total_active_set_iterations;
    rep.max_active_set_iterations = std::max(rep.max_active_set_iterations, r.max_active_set_iterations);
    rep.converged = rep.converged && r.converged;
    rep.worst_unconstrained_violation = std::max(rep.worst_unconstrained_violation, r.worst_unconstrained_violation);
  }
  SparseRow W(nv, num_bones);
  W.setFromTriplets(triplets.begin(), triplets.end());
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (report) *report = rep;
  return W;
}

SparseRow BoundedBiharmonicWeights(const Vertices& V, const Faces& F, const std::vector<int>& handle_bone,
                                   int num_bones, const BbwOptions& options, BbwReport* report) {
  const auto start = std::chrono::steady_clock::now();
  BbwReport rep;
  SparseRow W = RawBoundedBiharmonicWeights(V, F, handle_bone, num_bones, options, &rep);
  // Partition of unity, then sparsity (a row whose entries all fall below keeps its largest).
  W = PruneWeights(W, std::max(options.prune_threshold, 1e-300));
  rep.stats = ComputeWeightStats(W);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (report) *report = rep;
  return W;
}

int BoneOfPart(int part) {
  HS_CHECK(part >= 0 && part < kNumParts, "part ", part);
  if (part == kPalm) return 0;
  for (int b = 0; b < kNumBones; ++b)
    if (kBones[b].part == part) return b;
  HS_CHECK(false, "no bone moves part ", part);
  return -1;
}

std::vector<int> SkinningHandles(const HandTemplate& t, const BbwOptions& options) {
  options.Check();
  const TriangleMesh& mesh = t.mesh;
  const int nv = mesh.NumVertices();
  if (!mesh.HasLabels()) throw InputError(Concat("template ", t.id, " has no part labels"));
  // Region of each vertex: the bone that moves it rigidly when it is a handle.
  std::vector<int> region(nv);
  std::vector<int> palm_bones;
  for (int b = 0; b < kNumBones; ++b)
    if (kBones[b].part == kPalm) palm_bones.push_back(b);
  const Skeleton skeleton = options.rigid_palm ? Skeleton{} : EstimateSkeleton(t, mesh.V);
  for (int i = 0; i < nv; ++i) {
    const int part = mesh.labels[i];
    region[i] = BoneOfPart(part);
    if (part == kPalm && !options.rigid_palm) {
      double best = std::numeric_limits<double>::infinity();
      for (int b : palm_bones) {
        const double d = PointSegmentDistance(mesh.V.row(i).transpose(), skeleton.Origin(b), skeleton.End(b));
        if (d < best) best = d, region[i] = b;
      }
    }
  }
  const auto neighbours = VertexNeighbours(nv, mesh.F);
  std::vector<int> boundary;
  for (int i = 0; i < nv; ++i)
    for (int n : neighbours[i])
      if (region[n] != region[i]) {
        boundary.push_back(i);
        break;
      }
  const Eigen::VectorXd d = EdgeDistances(mesh.V, neighbours, boundary);
  std::vector<double> max_d(kNumBones, 0.0);
  for (int i = 0; i < nv; ++i)
    if (std::isfinite(d(i))) max_d[region[i]] = std::max(max_d[region[i]], d(i));
  std::vector<int> handle(nv, -1);
  std::vector<int> count(kNumBones, 0);
  for (int i = 0; i < nv; ++i) {
    const double margin = std::min(options.handle_margin_mm, options.max_margin_fraction * max_d[region[i]]);
    if (d(i) >= margin && d(i) > 0.0) {
      handle[i] = region[i];
      ++count[region[i]];
    }
  }
  for (int b = 0; b < kNumBones; ++b)
    if (count[b] == 0 && (BoneOfPart(kBones[b].part) == b || (!options.rigid_palm && kBones[b].part == kPalm)))
      throw InputError(Concat("template ", t.id, ": bone ", b, " (part ", kPartNames[kBones[b].part],
                              ") gets no handle vertices; the part is too small for the handle margin"));
  return handle;
}

SkinningWeights ComputeSkinningWeights(const HandTemplate& t, const BbwOptions& options, BbwReport* report) {
  const std::vector<int> handles = SkinningHandles(t, options);
  SkinningWeights w;
  BbwReport rep;
  w.W = BoundedBiharmonicWeights(t.mesh.V, t.mesh.F, handles, kNumBones, options, &rep);
  if (t.id.empty()) throw InputError("template has no id (HandTemplate::id): weights must name their template");
  w.template_id = t.id;
  w.rigid_palm = options.rigid_palm;
  w.parameters = options.ToJson();
  w.parameters["report"] = rep.ToJson();
  w.provenance = "handstation model skinning-weights";
  if (report) *report = rep;
  return w;
}

}  // namespace hs::model
