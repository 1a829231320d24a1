#include "register/scan_digits.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_map>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/timing.h"
#include "model/laplacian.h"

namespace hs::reg {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

int Find(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

// The scan's vertices merged per connected cell: node positions, adjacency, and the node
// of every vertex.
struct Graph {
  Vertices P;
  std::vector<std::vector<int>> neighbours;
  std::vector<int> node_of_vertex;
  std::vector<int> vertex_of_node;  // one vertex of each node
  int NumNodes() const { return static_cast<int>(P.rows()); }
};

Graph BuildGraph(const TriangleMesh& scan, double cell) {
  const int nv = scan.NumVertices();
  std::vector<long long> key(nv);
  for (int i = 0; i < nv; ++i) {
    const Eigen::Vector3d c = (scan.V.row(i).transpose() / cell).array().floor();
    key[i] = (static_cast<long long>(c.x()) & 0x1FFFFF) << 42 | (static_cast<long long>(c.y()) & 0x1FFFFF) << 21 |
             (static_cast<long long>(c.z()) & 0x1FFFFF);
  }
  std::vector<int> parent(nv);
  std::iota(parent.begin(), parent.end(), 0);
  for (int f = 0; f < scan.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = scan.F(f, k), b = scan.F(f, (k + 1) % 3);
      if (key[a] == key[b]) parent[Find(parent, a)] = Find(parent, b);
    }
  Graph g;
  g.node_of_vertex.assign(nv, -1);
  std::vector<int> node_of_root(nv, -1);
  for (int i = 0; i < nv; ++i) {
    const int r = Find(parent, i);
    if (node_of_root[r] < 0) {
      node_of_root[r] = static_cast<int>(g.vertex_of_node.size());
      g.vertex_of_node.push_back(i);
    }
    g.node_of_vertex[i] = node_of_root[r];
  }
  const int nn = static_cast<int>(g.vertex_of_node.size());
  g.P = Vertices::Zero(nn, 3);
  std::vector<int> count(nn, 0);
  for (int i = 0; i < nv; ++i) {
    g.P.row(g.node_of_vertex[i]) += scan.V.row(i);
    ++count[g.node_of_vertex[i]];
  }
  for (int n = 0; n < nn; ++n) g.P.row(n) /= std::max(1, count[n]);
  g.neighbours.assign(nn, {});
  for (int f = 0; f < scan.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = g.node_of_vertex[scan.F(f, k)], b = g.node_of_vertex[scan.F(f, (k + 1) % 3)];
      if (a != b) {
        g.neighbours[a].push_back(b);
        g.neighbours[b].push_back(a);
      }
    }
  for (auto& n : g.neighbours) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return g;
}

struct Branch {
  int tip = -1;                // node
  double persistence = kInf;   // tip value less the level it died at (the global maximum: inf)
  double web = -kInf;          // level of its first merge with another persistent branch
};

// The persistent maxima of d over the graph (0-dimensional persistence of its superlevel
// sets): nodes in decreasing d join the components of their processed neighbours; where two
// meet, the one with the lower maximum dies. Longest-lived first.
std::vector<Branch> PersistentBranches(const Eigen::VectorXd& d, const std::vector<std::vector<int>>& neighbours,
                                       double min_persistence) {
  const int n = static_cast<int>(d.size());
  std::vector<int> order;
  order.reserve(n);
  for (int i = 0; i < n; ++i)
    if (std::isfinite(d(i))) order.push_back(i);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return d(a) > d(b); });
  std::vector<int> parent(n, -1), tip(n, -1);
  std::unordered_map<int, Branch> branch_of_tip;  // persistent branches by tip node
  std::vector<double> web_level(n, -kInf);  // per tip: its first significant merge
  std::vector<int> roots;
  for (const int u : order) {
    roots.clear();
    for (const int v : neighbours[u])
      if (parent[v] >= 0) roots.push_back(Find(parent, v));
    std::sort(roots.begin(), roots.end());
    roots.erase(std::unique(roots.begin(), roots.end()), roots.end());
    parent[u] = u;
    if (roots.empty()) {
      tip[u] = u;
      continue;
    }
    int oldest = roots[0];
    for (const int r : roots)
      if (d(tip[r]) > d(tip[oldest])) oldest = r;
    for (const int r : roots) {
      if (r == oldest) continue;
      const double persistence = d(tip[r]) - d(u);
      if (persistence > min_persistence) {
        Branch& b = branch_of_tip.try_emplace(tip[r], Branch{tip[r]}).first->second;
        b.persistence = persistence;
        if (web_level[tip[r]] == -kInf) web_level[tip[r]] = d(u);
        if (web_level[tip[oldest]] == -kInf) web_level[tip[oldest]] = d(u);
      }
      parent[r] = oldest;
    }
    parent[u] = oldest;
  }
  if (order.empty()) return {};
  const int top = tip[Find(parent, order.front())];
  branch_of_tip.try_emplace(top, Branch{top}).first->second.persistence = kInf;
  std::vector<Branch> out;
  for (auto& [t, b] : branch_of_tip) {
    b.web = web_level[t];
    out.push_back(b);
  }
  std::sort(out.begin(), out.end(), [](const Branch& a, const Branch& b) { return a.persistence > b.persistence; });
  return out;
}

// Nodes connected to `tip` through nodes with d > level.
std::vector<int> RegionAbove(const Eigen::VectorXd& d, const std::vector<std::vector<int>>& neighbours, int tip,
                             double level) {
  std::vector<int> region = {tip}, stack = {tip};
  std::vector<bool> seen(d.size(), false);
  seen[tip] = true;
  while (!stack.empty()) {
    const int u = stack.back();
    stack.pop_back();
    for (const int v : neighbours[u])
      if (!seen[v] && d(v) > level) {
        seen[v] = true;
        region.push_back(v);
        stack.push_back(v);
      }
  }
  return region;
}

Eigen::Vector3d MeanOf(const Vertices& P, const std::vector<int>& rows) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const int r : rows) m += P.row(r).transpose();
  return rows.empty() ? m : Eigen::Vector3d(m / static_cast<double>(rows.size()));
}

}  // namespace

void ScanDigitOptions::Check() const {
  HS_CHECK(cell_mm > 0, "cell_mm ", cell_mm);
  HS_CHECK(min_persistence_mm > 0 && min_persistence_fraction >= 0, "persistence ", min_persistence_mm, " ",
           min_persistence_fraction);
  HS_CHECK(min_wrist_loop_mm > 0, "min_wrist_loop_mm ", min_wrist_loop_mm);
}

ScanDigits FindScanDigits(const TriangleMesh& scan, const ScanDigitOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  HS_CHECK(scan.NumVertices() > 0 && scan.NumFaces() > 0, "empty scan");
  ScanDigits out;
  out.digit_of_vertex.assign(scan.NumVertices(), -1);
  const Graph g = BuildGraph(scan, options.cell_mm);
  const double diagonal = BoundingBox(scan.V).diagonal().norm();
  const double min_persistence = std::max(options.min_persistence_mm, options.min_persistence_fraction * diagonal);
  auto finish = [&](const std::string& reason) {
    out.reason = reason;
    out.seconds = SecondsSince(start);
    return out;
  };

  // The wrist: an open loop long enough to be a cut, else the thickest extremity.
  std::vector<int> sources;
  double best_loop = 0;
  for (const std::vector<int>& loop : BoundaryLoops(scan)) {
    double length = 0;
    for (size_t k = 0; k < loop.size(); ++k)
      length += (scan.V.row(loop[k]) - scan.V.row(loop[(k + 1) % loop.size()])).norm();
    if (length >= options.min_wrist_loop_mm && length > best_loop) {
      best_loop = length;
      sources.clear();
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (const int v : loop) {
        sources.push_back(g.node_of_vertex[v]);
        c += scan.V.row(v).transpose();
      }
      out.wrist = c / static_cast<double>(loop.size());
      out.wrist_is_cut = true;
      out.wrist_loop = loop;
    }
  }
  if (sources.empty()) {
    const Eigen::Vector3d centroid = g.P.colwise().mean().transpose();
    int centre = 0;
    (g.P.rowwise() - centroid.transpose()).rowwise().squaredNorm().minCoeff(&centre);
    const Eigen::VectorXd d0 = model::EdgeDistances(g.P, g.neighbours, {centre});
    int a = 0;
    (d0.array().isFinite()).select(d0, -1.0).maxCoeff(&a);
    const Eigen::VectorXd da = model::EdgeDistances(g.P, g.neighbours, {a});
    std::vector<int> extremities = {a};
    for (const Branch& b : PersistentBranches(da, g.neighbours, min_persistence)) extremities.push_back(b.tip);
    if (extremities.size() < 3) return finish(Concat("the scan has ", extremities.size(), " extremities, not a hand"));
    // The wrist end is the thickest: 20 to 26 mm from a fingertip is a phalanx (radius 6 to
    // 11 mm), from the end of a forearm, a wrist cap or a cut it is the forearm's breadth.
    double best_radius = -1;
    int wrist = a;
    for (const int e : extremities) {
      const Eigen::VectorXd de = model::EdgeDistances(g.P, g.neighbours, {e});
      std::vector<int> ring;
      for (int n = 0; n < g.NumNodes(); ++n)
        if (de(n) >= 20.0 && de(n) <= 26.0) ring.push_back(n);
      const Eigen::Vector3d c = MeanOf(g.P, ring);
      double radius = 0;
      for (const int n : ring) radius += (g.P.row(n).transpose() - c).norm() / ring.size();
      if (radius > best_radius) {
        best_radius = radius;
        wrist = e;
      }
    }
    sources = {wrist};
    out.wrist = g.P.row(wrist).transpose();
  }

  const Eigen::VectorXd d = model::EdgeDistances(g.P, g.neighbours, sources);
  std::vector<Branch> branches = PersistentBranches(d, g.neighbours, min_persistence);
  out.num_branches = static_cast<int>(branches.size());
  if (branches.size() < 5)
    return finish(Concat("found ", branches.size(), " digit tips, not 5 (fingers touching each other or the palm, "
                         "or fused by the scan?)"));
  branches.resize(5);  // the longest-lived
  for (const Branch& b : branches)
    if (!std::isfinite(b.web)) return finish("a digit without a web (one digit only?)");

  std::array<ScanDigit, 5> found;
  std::array<std::vector<int>, 5> regions;
  for (int k = 0; k < 5; ++k) {
    const Branch& b = branches[k];
    ScanDigit& digit = found[k];
    regions[k] = RegionAbove(d, g.neighbours, b.tip, b.web);
    digit.tip_vertex = g.vertex_of_node[b.tip];
    digit.tip = g.P.row(b.tip).transpose();
    digit.web_distance_mm = b.web;
    digit.length_mm = d(b.tip) - b.web;
    std::vector<int> band, girth;
    const double band_top = b.web + std::min(5.0, 0.25 * digit.length_mm);
    const double girth_hi = d(b.tip) - std::min(10.0, 0.3 * digit.length_mm);
    const double girth_lo = d(b.tip) - std::min(20.0, 0.6 * digit.length_mm);
    for (const int n : regions[k]) {
      if (d(n) <= band_top) band.push_back(n);
      if (d(n) >= girth_lo && d(n) <= girth_hi) girth.push_back(n);
    }
    digit.base = MeanOf(g.P, band.empty() ? regions[k] : band);
    const Eigen::Vector3d c = MeanOf(g.P, girth);
    double r = 0;
    for (const int n : girth) r += (g.P.row(n).transpose() - c).norm();
    digit.radius_mm = girth.empty() ? 0.0 : r / girth.size();
  }

  // The thumb leaves the palm nearest the wrist; where two webs are close, the thicker one.
  std::array<int, 5> by_web;
  std::iota(by_web.begin(), by_web.end(), 0);
  std::sort(by_web.begin(), by_web.end(),
            [&](int a, int b) { return found[a].web_distance_mm < found[b].web_distance_mm; });
  int thumb = by_web[0];
  out.thumb_margin_mm = found[by_web[1]].web_distance_mm - found[by_web[0]].web_distance_mm;
  constexpr double kCloseWebs = 8.0;  // mm
  if (out.thumb_margin_mm < kCloseWebs && found[by_web[1]].radius_mm > found[by_web[0]].radius_mm) thumb = by_web[1];
  out.thumb_thickest = true;
  for (int k = 0; k < 5; ++k) out.thumb_thickest = out.thumb_thickest && found[k].radius_mm <= found[thumb].radius_mm;
  std::vector<int> fingers;
  for (int k = 0; k < 5; ++k)
    if (k != thumb) fingers.push_back(k);
  // The finger webs lie along the knuckles: ordered along the line through them, from the
  // end nearer the thumb.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const int k : fingers) mean += found[k].base / 4.0;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const int k : fingers) scatter += (found[k].base - mean) * (found[k].base - mean).transpose();
  Eigen::Vector3d line = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvectors().col(2);
  if ((found[thumb].base - mean).dot(line) < 0) line = -line;
  std::sort(fingers.begin(), fingers.end(),
            [&](int a, int b) { return (found[a].base - mean).dot(line) > (found[b].base - mean).dot(line); });
  const std::array<int, 5> order = {thumb, fingers[0], fingers[1], fingers[2], fingers[3]};
  std::vector<int> digit_of_node(g.NumNodes(), -1);
  for (int k = 0; k < 5; ++k) {
    out.digits[k] = found[order[k]];
    for (const int n : regions[order[k]]) digit_of_node[n] = k;
  }
  for (int i = 0; i < scan.NumVertices(); ++i) out.digit_of_vertex[i] = digit_of_node[g.node_of_vertex[i]];
  out.found = true;
  return finish("");
}

nlohmann::json ScanDigits::ToJson() const {
  static constexpr std::array<const char*, 5> kNames = {"thumb", "index", "middle", "ring", "little"};
  nlohmann::json j = {{"found", found},
                      {"num_branches", num_branches},
                      {"wrist", {wrist.x(), wrist.y(), wrist.z()}},
                      {"wrist_is_cut", wrist_is_cut},
                      {"thumb_margin_mm", thumb_margin_mm},
                      {"thumb_thickest", thumb_thickest},
                      {"seconds", seconds}};
  if (!found) j["reason"] = reason;
  if (found) {
    nlohmann::json list = nlohmann::json::array();
    for (int k = 0; k < 5; ++k) {
      const ScanDigit& s = digits[k];
      list.push_back({{"digit", kNames[k]},
                      {"tip", {s.tip.x(), s.tip.y(), s.tip.z()}},
                      {"base", {s.base.x(), s.base.y(), s.base.z()}},
                      {"web_distance_mm", s.web_distance_mm},
                      {"length_mm", s.length_mm},
                      {"radius_mm", s.radius_mm}});
    }
    j["digits"] = list;
  }
  return j;
}

}  // namespace hs::reg
