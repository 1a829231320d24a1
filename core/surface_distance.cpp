#include "core/surface_distance.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "core/error.h"

namespace hs {

namespace {
using Kernel = CGAL::Simple_cartesian<double>;
using Point = Kernel::Point_3;
using Triangle = Kernel::Triangle_3;
using TriangleIterator = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
}  // namespace

struct SurfaceQuery::Impl {
  Vertices V;
  Faces F;
  std::vector<Triangle> triangles;
  Tree tree;
};

namespace {

// Barycentric coordinates of p (a point on triangle abc) with respect to a, b, c. A degenerate
// triangle is treated as its longest side (or as a point).
Eigen::Vector3d Barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                            const Eigen::Vector3d& c) {
  const Eigen::Vector3d e0 = b - a, e1 = c - a, e2 = p - a;
  const double d00 = e0.dot(e0), d01 = e0.dot(e1), d11 = e1.dot(e1), d20 = e2.dot(e0), d21 = e2.dot(e1);
  const double denom = d00 * d11 - d01 * d01;
  if (denom > 1e-12 * d00 * d11) {
    const double v = (d11 * d20 - d01 * d21) / denom, w = (d00 * d21 - d01 * d20) / denom;
    return Eigen::Vector3d(1 - v - w, v, w);
  }
  const std::array<const Eigen::Vector3d*, 3> corner = {&a, &b, &c};
  int best_i = 0, best_j = 1;
  double best = -1;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    const double len = (*corner[j] - *corner[i]).squaredNorm();
    if (len > best) best = len, best_i = i, best_j = j;
  }
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  const double t = best > 0 ? std::clamp((p - *corner[best_i]).dot(*corner[best_j] - *corner[best_i]) / best, 0.0, 1.0) : 0.0;
  w[best_i] = 1 - t;
  w[best_j] += t;
  return w;
}

}  // namespace

SurfaceQuery::SurfaceQuery(const TriangleMesh& surface) : impl_(std::make_unique<Impl>()) {
  if (surface.NumFaces() == 0) throw InputError("surface distance: the reference surface has no faces");
  HS_CHECK(surface.F.minCoeff() >= 0 && surface.F.maxCoeff() < surface.NumVertices(),
           "face indices out of range for ", surface.NumVertices(), " vertices");
  HS_CHECK(surface.V.allFinite(), "surface has non-finite vertex coordinates");
  impl_->V = surface.V;
  impl_->F = surface.F;
  auto& tris = impl_->triangles;
  tris.reserve(surface.NumFaces());
  for (int f = 0; f < surface.NumFaces(); ++f) {
    auto p = [&](int k) {
      const auto r = surface.V.row(surface.F(f, k));
      return Point(r[0], r[1], r[2]);
    };
    std::array<Point, 3> c = {p(0), p(1), p(2)};
    // CGAL treats an exactly collinear triangle as its longest side, but measures "longest"
    // with signed coordinates and can pick a shorter side. With the corners sorted
    // lexicographically every side points the same way and it picks the right one.
    if (Triangle(c[0], c[1], c[2]).supporting_plane().is_degenerate()) std::sort(c.begin(), c.end());
    tris.emplace_back(c[0], c[1], c[2]);
  }
  impl_->tree.insert(tris.cbegin(), tris.cend());
  // Build both the tree and the distance-query accelerator now: they are built lazily on the
  // first query otherwise, which would race when Distances() queries from several threads.
  impl_->tree.build();
  impl_->tree.accelerate_distance_queries();
}

SurfaceQuery::~SurfaceQuery() = default;
SurfaceQuery::SurfaceQuery(SurfaceQuery&&) noexcept = default;
SurfaceQuery& SurfaceQuery::operator=(SurfaceQuery&&) noexcept = default;

SurfaceQuery::Hit SurfaceQuery::Closest(const Eigen::Vector3d& p) const {
  HS_CHECK(p.allFinite(), "query point ", p.transpose(), " is not finite");
  const Point q(p.x(), p.y(), p.z());
  const auto [point, id] = impl_->tree.closest_point_and_primitive(q);
  Hit hit;
  hit.point = Eigen::Vector3d(point.x(), point.y(), point.z());
  hit.face = static_cast<int>(id - impl_->triangles.cbegin());
  hit.distance = (hit.point - p).norm();
  const auto corner = [&](int k) { return Eigen::Vector3d(impl_->V.row(impl_->F(hit.face, k)).transpose()); };
  hit.barycentric = Barycentric(hit.point, corner(0), corner(1), corner(2));
  return hit;
}

Eigen::VectorXd SurfaceQuery::Distances(const Vertices& P) const {
  HS_CHECK(P.allFinite(), "query points are not all finite");
  Eigen::VectorXd d(P.rows());
  const Eigen::Index n = P.rows();
#pragma omp parallel for schedule(dynamic, 256)
  for (Eigen::Index i = 0; i < n; ++i) {
    const Point q(P(i, 0), P(i, 1), P(i, 2));
    d[i] = std::sqrt(CGAL::to_double(impl_->tree.squared_distance(q)));
  }
  return d;
}

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(q * static_cast<double>(values.size() - 1) + 0.5));
  std::nth_element(values.begin(), values.begin() + static_cast<long>(k), values.end());
  return values[k];
}

DistanceStats Summarize(const Eigen::VectorXd& distances) {
  DistanceStats s;
  s.count = static_cast<int>(distances.size());
  if (distances.size() == 0) return s;
  s.mean = distances.mean();
  s.rms = std::sqrt(distances.squaredNorm() / static_cast<double>(distances.size()));
  s.max = distances.maxCoeff();
  // 95th percentile, linearly interpolated between order statistics (numpy's default).
  std::vector<double> sorted(distances.data(), distances.data() + distances.size());
  const double rank = 0.95 * static_cast<double>(sorted.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(rank));
  std::nth_element(sorted.begin(), sorted.begin() + lo, sorted.end());
  const double a = sorted[lo];
  const double b = lo + 1 < sorted.size() ? *std::min_element(sorted.begin() + lo + 1, sorted.end()) : a;
  s.p95 = a + (rank - static_cast<double>(lo)) * (b - a);
  return s;
}

SurfaceDistanceReport CompareSurfaces(const TriangleMesh& a, const TriangleMesh& b) {
  SurfaceDistanceReport r;
  r.a_to_b_per_vertex = SurfaceQuery(b).Distances(a.V);
  r.b_to_a_per_vertex = SurfaceQuery(a).Distances(b.V);
  r.a_to_b = Summarize(r.a_to_b_per_vertex);
  r.b_to_a = Summarize(r.b_to_a_per_vertex);
  r.hausdorff = std::max(r.a_to_b.max, r.b_to_a.max);
  return r;
}

nlohmann::json ToJson(const DistanceStats& s) {
  return {{"mean_mm", s.mean}, {"rms_mm", s.rms}, {"max_mm", s.max}, {"p95_mm", s.p95}, {"count", s.count}};
}

nlohmann::json ToJson(const SurfaceDistanceReport& r) {
  return {{"a_to_b", ToJson(r.a_to_b)}, {"b_to_a", ToJson(r.b_to_a)}, {"hausdorff_mm", r.hausdorff}};
}

Eigen::VectorXd VertexErrors(const Vertices& a, const Vertices& b) {
  HS_CHECK(a.rows() == b.rows(), "vertex counts differ: ", a.rows(), " vs ", b.rows());
  return (a - b).rowwise().norm();
}

}  // namespace hs
