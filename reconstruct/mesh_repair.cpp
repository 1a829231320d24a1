#include "reconstruct/mesh_repair.h"

#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/repair_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/triangulate_hole.h>

#include <algorithm>
#include <array>
#include <limits>
#include <numeric>
#include <queue>
#include <vector>

#include "core/cgal_surface_mesh.h"
#include "core/error.h"
#include "core/mesh_measures.h"

namespace hs::reconstruct {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using cgal::Kernel;
using cgal::SurfaceMesh;
using cgal::FromSurfaceMesh;

// merge_duplicates off: vertices at the same place stay apart (the two sides of a cut).
SurfaceMesh ToSurfaceMesh(const TriangleMesh& input, bool merge_duplicates = true) {
  std::vector<Kernel::Point_3> points;
  std::vector<std::vector<std::size_t>> polygons;
  cgal::ToPolygonSoup(input, points, polygons);
  if (merge_duplicates) PMP::repair_polygon_soup(points, polygons);
  PMP::orient_polygon_soup(points, polygons);
  SurfaceMesh mesh;
  PMP::polygon_soup_to_polygon_mesh(points, polygons, mesh);
  return mesh;
}


// Edges of a closed manifold mesh: each undirected edge with its two faces, and
// per vertex its neighbours with the edge leading there.
struct EdgeGraph {
  std::vector<std::array<int, 2>> ends;   // edge -> (a, b), a < b
  std::vector<std::array<int, 2>> faces;  // edge -> its two faces
  std::vector<double> length;
  std::vector<int> first;                 // vertex -> its range in `neighbour` and `edge_to` (CSR)
  std::vector<int> neighbour, edge_to;

  explicit EdgeGraph(const TriangleMesh& mesh) {
    struct HalfEdge { int a, b, face; };
    std::vector<HalfEdge> halves;
    halves.reserve(3 * mesh.F.rows());
    for (int f = 0; f < mesh.F.rows(); ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = mesh.F(f, k), b = mesh.F(f, (k + 1) % 3);
        halves.push_back({std::min(a, b), std::max(a, b), f});
      }
    std::sort(halves.begin(), halves.end(), [](const HalfEdge& x, const HalfEdge& y) {
      return x.a != y.a ? x.a < y.a : x.b < y.b;
    });
    for (size_t i = 0; i + 1 < halves.size(); i += 2) {  // watertight: every edge twice
      ends.push_back({halves[i].a, halves[i].b});
      faces.push_back({halves[i].face, halves[i + 1].face});
      length.push_back((mesh.V.row(halves[i].a) - mesh.V.row(halves[i].b)).norm());
    }
    const int n = static_cast<int>(mesh.V.rows());
    first.assign(n + 1, 0);
    for (const auto& [a, b] : ends) ++first[a + 1], ++first[b + 1];
    std::partial_sum(first.begin(), first.end(), first.begin());
    neighbour.resize(first[n]);
    edge_to.resize(first[n]);
    std::vector<int> fill(first.begin(), first.end() - 1);
    for (int e = 0; e < static_cast<int>(ends.size()); ++e) {
      const auto [a, b] = ends[e];
      neighbour[fill[a]] = b, edge_to[fill[a]++] = e;
      neighbour[fill[b]] = a, edge_to[fill[b]++] = e;
    }
  }
};

struct ShortestPathTree {
  std::vector<double> distance;
  std::vector<int> parent, parent_edge, depth;
};

ShortestPathTree Dijkstra(const EdgeGraph& graph, int source) {
  const int n = static_cast<int>(graph.first.size()) - 1;
  ShortestPathTree tree{std::vector<double>(n, std::numeric_limits<double>::infinity()), std::vector<int>(n, -1),
                        std::vector<int>(n, -1), std::vector<int>(n, 0)};
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  tree.distance[source] = 0;
  queue.emplace(0.0, source);
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > tree.distance[v]) continue;
    for (int k = graph.first[v]; k < graph.first[v + 1]; ++k) {
      const int w = graph.neighbour[k], e = graph.edge_to[k];
      const double dw = d + graph.length[e];
      if (dw < tree.distance[w]) {
        tree.distance[w] = dw, tree.parent[w] = v, tree.parent_edge[w] = e, tree.depth[w] = tree.depth[v] + 1;
        queue.emplace(dw, w);
      }
    }
  }
  return tree;
}

int FindRoot(std::vector<int>& set, int i) {
  while (set[i] != i) i = set[i] = set[set[i]];
  return i;
}

// A simple closed loop of vertices (consecutive ones share an edge, the last the first).
struct Loop {
  std::vector<int> vertices;
  double length = std::numeric_limits<double>::infinity();
};

// The shortest non-separating cycle of the form "tree path, edge, tree path" in
// the shortest-path tree from `base`. Tree-cotree: the non-tree edges that a
// dual spanning tree over them cannot take are the 2g leftover
// edges; the loop of a non-tree edge e is non-separating exactly when e is a
// leftover edge or lies on the dual cycle a leftover edge closes in the cotree
// (the loop's only non-tree edge is e, so its crossings with those dual cycles,
// a basis of the cohomology, are the memberships of e).
Loop ShortestNonSeparatingLoop(const EdgeGraph& graph, const ShortestPathTree& tree, int base, int num_faces) {
  const int num_edges = static_cast<int>(graph.ends.size());
  std::vector<char> in_tree(num_edges, 0);
  for (int e : tree.parent_edge)
    if (e >= 0) in_tree[e] = 1;
  std::vector<int> others;
  for (int e = 0; e < num_edges; ++e)
    if (!in_tree[e]) others.push_back(e);
  const auto through_base = [&](int e) {
    return tree.distance[graph.ends[e][0]] + tree.distance[graph.ends[e][1]] + graph.length[e];
  };
  std::vector<int> set(num_faces);
  std::iota(set.begin(), set.end(), 0);
  std::vector<std::vector<std::pair<int, int>>> cotree(num_faces);  // face -> (face, edge)
  std::vector<int> leftover;
  for (int e : others) {
    const int f = graph.faces[e][0], g = graph.faces[e][1];
    const int rf = FindRoot(set, f), rg = FindRoot(set, g);
    if (rf == rg) {
      leftover.push_back(e);
      continue;
    }
    set[rf] = rg;
    cotree[f].emplace_back(g, e);
    cotree[g].emplace_back(f, e);
  }
  // Root the cotree; each leftover edge's dual cycle is its edge and the cotree path between its faces.
  std::vector<int> parent_face(num_faces, -1), parent_edge(num_faces, -1), depth(num_faces, -1);
  std::vector<int> stack{0};
  depth[0] = 0;
  while (!stack.empty()) {
    const int f = stack.back();
    stack.pop_back();
    for (const auto& [g, e] : cotree[f])
      if (depth[g] < 0) depth[g] = depth[f] + 1, parent_face[g] = f, parent_edge[g] = e, stack.push_back(g);
  }
  std::vector<char> non_separating(num_edges, 0);
  for (int l : leftover) {
    non_separating[l] = 1;
    int f = graph.faces[l][0], g = graph.faces[l][1];
    while (f != g) {
      int& deeper = depth[f] >= depth[g] ? f : g;
      non_separating[parent_edge[deeper]] = 1;
      deeper = parent_face[deeper];
    }
  }
  // The apex of each candidate's loop (where its two tree paths meet) by binary lifting.
  const int n = static_cast<int>(tree.parent.size());
  std::vector<std::vector<int>> up{tree.parent};
  up[0][base] = base;
  for (int level = 1; (1 << level) <= *std::max_element(tree.depth.begin(), tree.depth.end()); ++level) {
    std::vector<int> next(n);
    for (int i = 0; i < n; ++i) next[i] = up[level - 1][up[level - 1][i]];
    up.push_back(std::move(next));
  }
  const auto apex_of = [&](int u, int v) {
    if (tree.depth[u] < tree.depth[v]) std::swap(u, v);
    for (int level = static_cast<int>(up.size()) - 1; level >= 0; --level)
      if (tree.depth[u] - (1 << level) >= tree.depth[v]) u = up[level][u];
    if (u == v) return u;
    for (int level = static_cast<int>(up.size()) - 1; level >= 0; --level)
      if (up[level][u] != up[level][v]) u = up[level][u], v = up[level][v];
    return tree.parent[u];
  };
  int best_edge = -1;
  double best_length = std::numeric_limits<double>::infinity();
  for (int e : others) {
    if (!non_separating[e]) continue;
    const int apex = apex_of(graph.ends[e][0], graph.ends[e][1]);
    const double length = through_base(e) - 2 * tree.distance[apex];  // without the stem from the base
    if (length < best_length) best_length = length, best_edge = e;
  }
  Loop best;
  if (best_edge < 0) return best;
  const int u = graph.ends[best_edge][0], v = graph.ends[best_edge][1], apex = apex_of(u, v);
  std::vector<int> from_v;
  for (int w = u; w != apex; w = tree.parent[w]) best.vertices.push_back(w);
  best.vertices.push_back(apex);
  std::reverse(best.vertices.begin(), best.vertices.end());                       // apex ... u
  for (int w = v; w != apex; w = tree.parent[w]) best.vertices.push_back(w);      // v ... (back to the apex)
  best.length = best_length;
  return best;
}

Loop ShortestNonSeparatingLoop(const EdgeGraph& graph, int base, int num_faces) {
  return ShortestNonSeparatingLoop(graph, Dijkstra(graph, base), base, num_faces);
}

// The shortest loop found from `count` bases spread over the surface: vertex 0,
// then each time the vertex farthest (along edges) from the bases so far, their
// shortest-path trees serving both the spreading and the loop search.
Loop ShortestLoopFromSpreadBases(const EdgeGraph& graph, int count, int num_faces) {
  const int n = static_cast<int>(graph.first.size()) - 1;
  std::vector<double> nearest(n, std::numeric_limits<double>::infinity());
  Loop best;
  int base = 0;
  for (int j = 0; j < std::min(count, n); ++j) {
    const ShortestPathTree tree = Dijkstra(graph, base);
    Loop candidate = ShortestNonSeparatingLoop(graph, tree, base, num_faces);
    if (candidate.length < best.length) best = std::move(candidate);
    for (int i = 0; i < n; ++i) nearest[i] = std::min(nearest[i], tree.distance[i]);
    base = static_cast<int>(std::max_element(nearest.begin(), nearest.end()) - nearest.begin());
  }
  return best;
}

// Cuts the mesh open along a simple non-separating loop: every loop vertex gets a
// copy, used by the faces on the loop's left side.
void CutAlong(TriangleMesh& mesh, const EdgeGraph& graph, const Loop& loop) {
  const int k = static_cast<int>(loop.vertices.size());
  const Faces original = mesh.F;  // the sides are found on the uncut faces
  const auto edge_between = [&](int a, int b) {
    for (int j = graph.first[a]; j < graph.first[a + 1]; ++j)
      if (graph.neighbour[j] == b) return graph.edge_to[j];
    return -1;
  };
  const auto has_half_edge = [&](int f, int a, int b) {
    for (int c = 0; c < 3; ++c)
      if (original(f, c) == a && original(f, (c + 1) % 3) == b) return true;
    return false;
  };
  std::vector<char> on_loop(graph.ends.size(), 0);
  std::vector<int> edges(k);
  for (int i = 0; i < k; ++i) {
    edges[i] = edge_between(loop.vertices[i], loop.vertices[(i + 1) % k]);
    HS_CHECK(edges[i] >= 0);
    on_loop[edges[i]] = 1;
  }
  const auto left_face = [&](int i) {  // of the loop edge i -> i + 1, walked in the loop's direction
    const int e = edges[i], a = loop.vertices[i], b = loop.vertices[(i + 1) % k];
    return has_half_edge(graph.faces[e][0], a, b) ? graph.faces[e][0] : graph.faces[e][1];
  };
  Vertices V(mesh.V.rows() + k, 3);
  V.topRows(mesh.V.rows()) = mesh.V;
  for (int i = 0; i < k; ++i) {
    const int c = loop.vertices[i], copy = static_cast<int>(mesh.V.rows()) + i;
    V.row(copy) = mesh.V.row(c);
    // The left side of c's fan: from the left faces of its two loop edges, across
    // c's other edges.
    std::vector<int> stack{left_face(i), left_face((i + k - 1) % k)}, left;
    while (!stack.empty()) {
      const int f = stack.back();
      stack.pop_back();
      if (std::find(left.begin(), left.end(), f) != left.end()) continue;
      left.push_back(f);
      for (int corner = 0; corner < 3; ++corner) {
        const int w = original(f, corner);
        if (w == c) continue;
        const int e = edge_between(c, w);
        if (on_loop[e]) continue;
        stack.push_back(graph.faces[e][0] == f ? graph.faces[e][1] : graph.faces[e][0]);
      }
    }
    for (int f : left)
      for (int corner = 0; corner < 3; ++corner)
        if (original(f, corner) == c) mesh.F(f, corner) = copy;
  }
  mesh.V = std::move(V);
}

int FillAllHoles(TriangleMesh& input, bool merge_duplicates) {
  SurfaceMesh mesh = ToSurfaceMesh(input, merge_duplicates);
  std::vector<SurfaceMesh::Halfedge_index> borders;
  for (auto h : mesh.halfedges())
    if (mesh.is_border(h)) borders.push_back(h);
  int filled = 0;
  std::vector<bool> done(mesh.number_of_halfedges(), false);
  for (auto h : borders) {
    if (done[h.idx()] || !mesh.is_border(h)) continue;
    for (auto g : halfedges_around_face(h, mesh)) done[g.idx()] = true;
    std::vector<SurfaceMesh::Face_index> patch_faces;
    std::vector<SurfaceMesh::Vertex_index> patch_vertices;
    const bool ok = std::get<0>(PMP::triangulate_refine_and_fair_hole(
        mesh, h, std::back_inserter(patch_faces), std::back_inserter(patch_vertices)));
    if (ok) ++filled;
  }
  input = FromSurfaceMesh(mesh);
  return filled;
}

}  // namespace

TriangleMesh LargestComponent(const TriangleMesh& mesh) {
  if (mesh.F.rows() == 0) return mesh;
  int count = 0;
  const std::vector<int> component = FaceComponents(mesh, &count);
  if (count <= 1) return mesh;
  const Eigen::VectorXd areas = FaceAreas(mesh);
  std::vector<double> area(count, 0);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) area[component[f]] += areas[f];
  const int best = static_cast<int>(std::max_element(area.begin(), area.end()) - area.begin());
  std::vector<int> remap(mesh.V.rows(), -1);
  TriangleMesh out;
  std::vector<Eigen::Vector3i> faces;
  std::vector<Eigen::Vector3d> vertices;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    if (component[f] != best) continue;
    Eigen::Vector3i face;
    for (int k = 0; k < 3; ++k) {
      int& r = remap[mesh.F(f, k)];
      if (r < 0) {
        r = static_cast<int>(vertices.size());
        vertices.push_back(mesh.V.row(mesh.F(f, k)).transpose());
      }
      face[k] = r;
    }
    faces.push_back(face);
  }
  out.V.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) out.V.row(i) = vertices[i].transpose();
  out.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i) out.F.row(i) = faces[i].transpose();
  return out;
}

int FillHoles(TriangleMesh& input) { return FillAllHoles(input, /*merge_duplicates=*/true); }

int RemoveSpikes(TriangleMesh& mesh, double factor) {
  const int n = static_cast<int>(mesh.V.rows());
  std::vector<std::vector<int>> ring(n);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      ring[mesh.F(f, k)].push_back(mesh.F(f, (k + 1) % 3));
      ring[mesh.F(f, k)].push_back(mesh.F(f, (k + 2) % 3));
    }
  const Eigen::VectorXd lengths = EdgeLengths(mesh);
  const double edge = lengths.size() ? lengths.mean() : 0.0;
  int moved = 0;
  Vertices V = mesh.V;
  for (int i = 0; i < n; ++i) {
    auto& r = ring[i];
    std::sort(r.begin(), r.end());
    r.erase(std::unique(r.begin(), r.end()), r.end());
    if (r.size() < 3) continue;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int j : r) centroid += mesh.V.row(j).transpose();
    centroid /= r.size();
    if ((mesh.V.row(i).transpose() - centroid).norm() > factor * edge) {
      V.row(i) = centroid.transpose();
      ++moved;
    }
  }
  mesh.V = V;
  return moved;
}

HandleRemovalReport RemoveHandles(TriangleMesh& mesh, int max_handles) {
  constexpr int kSpreadBases = 8, kTighteningBases = 6;
  HandleRemovalReport report;
  MeshTopologyReport topology = AnalyzeTopology(mesh);
  report.genus_before = report.genus_after = topology.genus;
  while (topology.genus > 0 && static_cast<int>(report.loop_lengths_mm.size()) < max_handles) {
    const EdgeGraph graph(mesh);
    const int num_faces = static_cast<int>(mesh.F.rows());
    Loop loop = ShortestLoopFromSpreadBases(graph, kSpreadBases, num_faces);
    // The shortest non-separating loop through a vertex of the shortest one is that
    // loop itself (two shortest paths and an edge): search again from vertices of
    // the best loop so far until it stops getting shorter.
    for (int round = 0; round < 4 && !loop.vertices.empty(); ++round) {
      Loop best = loop;
      const int k = static_cast<int>(loop.vertices.size());
      for (int j = 0; j < kTighteningBases; ++j) {
        Loop candidate = ShortestNonSeparatingLoop(graph, loop.vertices[j * k / kTighteningBases], num_faces);
        if (candidate.length < best.length) best = std::move(candidate);
      }
      if (!(best.length < loop.length - 1e-6)) break;
      loop = std::move(best);
    }
    if (loop.vertices.size() < 3) break;
    TriangleMesh cut = mesh;
    CutAlong(cut, graph, loop);
    FillAllHoles(cut, /*merge_duplicates=*/false);
    const MeshTopologyReport after = AnalyzeTopology(cut);
    if (!after.watertight || after.genus != topology.genus - 1) break;  // leave the mesh as it was
    mesh = std::move(cut);
    topology = after;
    report.genus_after = topology.genus;
    report.loop_lengths_mm.push_back(loop.length);
  }
  return report;
}

}  // namespace hs::reconstruct
