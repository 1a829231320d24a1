#include "register/triangle_tree.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

#include "core/error.h"

namespace hs::reg {

namespace {

constexpr int kLeafSize = 4;

// x rounded to single precision, moved outwards by two units in the last place (the
// rounding moves it by at most half a unit; the absolute term covers zero): the box still
// holds the triangle.
float Down(double x) {
  const float f = static_cast<float>(x);
  return f - std::abs(f) * 2.4e-7f - 1e-30f;
}
float Up(double x) {
  const float f = static_cast<float>(x);
  return f + std::abs(f) * 2.4e-7f + 1e-30f;
}

// Squared distance from p to the box (0 inside): a lower bound of the distance to anything in it.
template <typename Box>
double BoxDistance2(const Eigen::Vector3d& p, const Box& b) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double below = static_cast<double>(b.lo[a]) - p(a), above = p(a) - static_cast<double>(b.hi[a]);
    const double d = std::max(std::max(below, above), 0.0);
    d2 += d * d;
  }
  return d2;
}

// Closest point on segment ab to p: squared distance, the point and its weight t on b.
double SegmentDistance2(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                        Eigen::Vector3d* point, double* t) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  *t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  *point = a + *t * ab;
  return (p - *point).squaredNorm();
}

// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection, 5.1.5), with
// the barycentric weights of a, b, c. A degenerate triangle is its closest side.
double TriangleDistance2(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                         const Eigen::Vector3d& c, Eigen::Vector3d* point, Eigen::Vector3d* bary) {
  const Eigen::Vector3d ab = b - a, ac = c - a;
  const Eigen::Vector3d n = ab.cross(ac);
  const double n2 = n.squaredNorm();
  if (!(n2 > 1e-24 * ab.squaredNorm() * ac.squaredNorm()) || n2 == 0) {
    // Degenerate: the nearest of the three sides.
    const std::array<const Eigen::Vector3d*, 3> corner = {&a, &b, &c};
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 3; ++i) {
      const int j = (i + 1) % 3;
      Eigen::Vector3d q;
      double t;
      const double d2 = SegmentDistance2(p, *corner[i], *corner[j], &q, &t);
      if (d2 < best) {
        best = d2;
        *point = q;
        bary->setZero();
        (*bary)(i) = 1 - t;
        (*bary)(j) += t;
      }
    }
    return best;
  }
  const Eigen::Vector3d ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    *point = a;
    *bary = Eigen::Vector3d(1, 0, 0);
    return ap.squaredNorm();
  }
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    *point = b;
    *bary = Eigen::Vector3d(0, 1, 0);
    return bp.squaredNorm();
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    *point = a + v * ab;
    *bary = Eigen::Vector3d(1 - v, v, 0);
    return (p - *point).squaredNorm();
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    *point = c;
    *bary = Eigen::Vector3d(0, 0, 1);
    return cp.squaredNorm();
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    *point = a + w * ac;
    *bary = Eigen::Vector3d(1 - w, 0, w);
    return (p - *point).squaredNorm();
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *point = b + w * (c - b);
    *bary = Eigen::Vector3d(0, 1 - w, w);
    return (p - *point).squaredNorm();
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  *point = a + v * ab + w * ac;
  *bary = Eigen::Vector3d(1 - v - w, v, w);
  return (p - *point).squaredNorm();
}

}  // namespace

TriangleTree::TriangleTree(const Vertices& V, const Faces& F) {
  if (F.rows() == 0) throw InputError("closest points: the surface has no faces");
  HS_CHECK(F.minCoeff() >= 0 && F.maxCoeff() < V.rows(), "face indices out of range for ", V.rows(), " vertices");
  HS_CHECK(V.allFinite(), "surface has non-finite vertex coordinates");
  const int nf = static_cast<int>(F.rows());
  num_vertices_ = static_cast<int>(V.rows());
  face_of_slot_.resize(nf);
  std::vector<Eigen::Vector3d> centroids(nf);
  for (int f = 0; f < nf; ++f) {
    face_of_slot_[f] = f;
    centroids[f] = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))).transpose() / 3.0;
  }
  nodes_.reserve(2 * (nf / kLeafSize + 1));
  Build(0, nf, centroids);
  slot_of_face_.resize(nf);
  corners_.resize(nf);
  triangles_.resize(nf);
  for (int s = 0; s < nf; ++s) {
    const int f = face_of_slot_[s];
    slot_of_face_[f] = s;
    corners_[s] = {F(f, 0), F(f, 1), F(f, 2)};
  }
  Refit(V);
}

// Slots [begin, end): median split of the centroids along their longest extent.
int TriangleTree::Build(int begin, int end, std::vector<Eigen::Vector3d>& centroids) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  if (end - begin <= kLeafSize) {
    nodes_[index].first = begin;
    nodes_[index].count = end - begin;
    return index;
  }
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (int s = begin; s < end; ++s) {
    lo = lo.cwiseMin(centroids[face_of_slot_[s]]);
    hi = hi.cwiseMax(centroids[face_of_slot_[s]]);
  }
  int axis;
  (hi - lo).maxCoeff(&axis);
  const int mid = begin + (end - begin) / 2;
  std::nth_element(face_of_slot_.begin() + begin, face_of_slot_.begin() + mid, face_of_slot_.begin() + end,
                   [&](int x, int y) { return centroids[x](axis) < centroids[y](axis); });
  Build(begin, mid, centroids);
  const int second = Build(mid, end, centroids);
  nodes_[index].first = second;
  nodes_[index].count = 0;
  return index;
}

void TriangleTree::FitLeaf(Node& node) const {
  node.box = slot_boxes_[node.first];
  for (int s = node.first + 1; s < node.first + node.count; ++s)
    for (int a = 0; a < 3; ++a) {
      node.box.lo[a] = std::min(node.box.lo[a], slot_boxes_[s].lo[a]);
      node.box.hi[a] = std::max(node.box.hi[a], slot_boxes_[s].hi[a]);
    }
}

void TriangleTree::Refit(const Vertices& V) {
  HS_CHECK(V.rows() == num_vertices_, "refit with ", V.rows(), " vertices, the tree has ", num_vertices_);
  HS_CHECK(V.allFinite(), "surface has non-finite vertex coordinates");
  const int nf = NumFaces();
  slot_boxes_.resize(nf);
  for (int s = 0; s < nf; ++s) {
    for (int k = 0; k < 3; ++k) triangles_[s][k] = V.row(corners_[s][k]).transpose();
    for (int a = 0; a < 3; ++a) {
      slot_boxes_[s].lo[a] = Down(std::min({triangles_[s][0](a), triangles_[s][1](a), triangles_[s][2](a)}));
      slot_boxes_[s].hi[a] = Up(std::max({triangles_[s][0](a), triangles_[s][1](a), triangles_[s][2](a)}));
    }
  }
  // Children come after their parent in nodes_: bottom-up is the reverse order.
  for (int i = static_cast<int>(nodes_.size()) - 1; i >= 0; --i) {
    Node& node = nodes_[i];
    if (node.count > 0) {
      FitLeaf(node);
      continue;
    }
    const Node& l = nodes_[i + 1];
    const Node& r = nodes_[node.first];
    for (int a = 0; a < 3; ++a) {
      node.box.lo[a] = std::min(l.box.lo[a], r.box.lo[a]);
      node.box.hi[a] = std::max(l.box.hi[a], r.box.hi[a]);
    }
  }
}

double TriangleTree::SlotDistance2(const Eigen::Vector3d& p, int slot, Eigen::Vector3d* point,
                                   Eigen::Vector3d* bary) const {
  const auto& t = triangles_[slot];
  return TriangleDistance2(p, t[0], t[1], t[2], point, bary);
}

TriangleTree::Hit TriangleTree::Closest(const Eigen::Vector3d& p, int hint_face, double max_distance) const {
  HS_CHECK(p.allFinite(), "query point ", p.transpose(), " is not finite");
  HS_CHECK(!nodes_.empty(), "query on an empty tree");
  const auto box_distance2 = [&p](const Node& n) { return BoxDistance2(p, n.box); };
  // Anything at most max_distance away counts (the bound a hair above its square).
  double best = std::isfinite(max_distance) ? max_distance * max_distance * (1 + 1e-12)
                                            : std::numeric_limits<double>::infinity();
  int best_slot = -1;
  Eigen::Vector3d best_point = p, best_bary(1, 0, 0), q, w;
  if (hint_face >= 0 && hint_face < NumFaces()) {
    const int slot = slot_of_face_[hint_face];
    const double e = SlotDistance2(p, slot, &q, &w);
    if (e < best) {
      best = e;
      best_slot = slot;
      best_point = q;
      best_bary = w;
    }
  }
  std::array<std::pair<int, double>, 128> stack;
  int top = 0;
  stack[top++] = {0, box_distance2(nodes_[0])};
  while (top > 0) {
    const auto [index, d2] = stack[--top];
    if (d2 >= best) continue;
    const Node& node = nodes_[index];
    if (node.count > 0) {
      for (int s = node.first; s < node.first + node.count; ++s) {
        if (BoxDistance2(p, slot_boxes_[s]) >= best) continue;  // the triangle lies in its box: no nearer than that
        const double e = SlotDistance2(p, s, &q, &w);
        if (e < best) {
          best = e;
          best_slot = s;
          best_point = q;
          best_bary = w;
        }
      }
      continue;
    }
    const int l = index + 1, r = node.first;
    const double dl = box_distance2(nodes_[l]), dr = box_distance2(nodes_[r]);
    HS_CHECK(top + 2 <= static_cast<int>(stack.size()), "closest point tree too deep");
    // The nearer child is visited first (pushed last).
    if (dl <= dr) {
      if (dr < best) stack[top++] = {r, dr};
      if (dl < best) stack[top++] = {l, dl};
    } else {
      if (dl < best) stack[top++] = {l, dl};
      if (dr < best) stack[top++] = {r, dr};
    }
  }
  Hit hit;
  hit.point = best_point;
  hit.barycentric = best_bary;
  if (best_slot < 0 || (p - best_point).norm() > max_distance) {
    hit.point = p;
    hit.face = -1;
    hit.distance = std::numeric_limits<double>::infinity();
    return hit;
  }
  hit.face = face_of_slot_[best_slot];
  hit.distance = std::sqrt(best);
  return hit;
}

bool TriangleTree::Within(const Eigen::Vector3d& p, double r) const {
  HS_CHECK(p.allFinite(), "query point ", p.transpose(), " is not finite");
  HS_CHECK(!nodes_.empty(), "query on an empty tree");
  if (!(r > 0)) return false;
  const double r2 = r * r;
  const auto box_distance2 = [&p](const Node& n) { return BoxDistance2(p, n.box); };
  Eigen::Vector3d q, w;
  std::array<int, 128> stack;
  int top = 0;
  if (box_distance2(nodes_[0]) >= r2) return false;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (node.count > 0) {
      for (int s = node.first; s < node.first + node.count; ++s)
        if (BoxDistance2(p, slot_boxes_[s]) < r2 && std::sqrt(SlotDistance2(p, s, &q, &w)) < r) return true;
      continue;
    }
    const int l = &node - nodes_.data() + 1, rr = node.first;
    const double dl = box_distance2(nodes_[l]), dr = box_distance2(nodes_[rr]);
    HS_CHECK(top + 2 <= static_cast<int>(stack.size()), "closest point tree too deep");
    if (dl <= dr) {
      if (dr < r2) stack[top++] = rr;
      if (dl < r2) stack[top++] = l;
    } else {
      if (dl < r2) stack[top++] = l;
      if (dr < r2) stack[top++] = rr;
    }
  }
  return false;
}

namespace {

// The bits of x (21 of them) spread out to every third bit.
std::uint64_t Spread3(std::uint64_t x) {
  x &= 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}

}  // namespace

std::vector<int> SpatialOrder(const Vertices& P, const std::vector<int>& rows) {
  if (rows.empty()) return {};
  Eigen::RowVector3d lo = P.row(rows[0]), hi = lo;
  for (int i : rows) {
    lo = lo.cwiseMin(P.row(i));
    hi = hi.cwiseMax(P.row(i));
  }
  const double extent = std::max((hi - lo).maxCoeff(), 1e-12);
  const double cells = static_cast<double>((1 << 21) - 1);
  std::vector<std::pair<std::uint64_t, int>> keyed(rows.size());
  for (size_t k = 0; k < rows.size(); ++k) {
    std::uint64_t code = 0;
    for (int a = 0; a < 3; ++a) {
      const double u = std::clamp((P(rows[k], a) - lo(a)) / extent, 0.0, 1.0);
      code |= Spread3(static_cast<std::uint64_t>(u * cells)) << a;
    }
    keyed[k] = {code, rows[k]};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<int> order(rows.size());
  for (size_t k = 0; k < rows.size(); ++k) order[k] = keyed[k].second;
  return order;
}

std::vector<int> SpatialSampleOrder(const Vertices& P, int count, int stride) {
  std::vector<int> rows(count);
  for (int k = 0; k < count; ++k) rows[k] = k * stride;
  std::vector<int> order = SpatialOrder(P, rows);
  for (int& r : order) r /= stride;
  return order;
}

std::vector<int> SpatialOrder(const Vertices& P) {
  std::vector<int> rows(P.rows());
  std::iota(rows.begin(), rows.end(), 0);
  return SpatialOrder(P, rows);
}

}  // namespace hs::reg
