// The registration's refittable closest-point tree against core's SurfaceQuery (CGAL).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <random>

#include "core/error.h"
#include "core/surface_distance.h"
#include "register/triangle_tree.h"
#include "sim/subject_generator.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

using sim::testing::SharedTemplate;

// Random points around the mesh's bounding box, some far outside it.
Vertices QueryPoints(const Vertices& V, int count, unsigned seed) {
  std::mt19937 rng(seed);
  const Eigen::Vector3d lo = V.colwise().minCoeff().transpose(), hi = V.colwise().maxCoeff().transpose();
  std::uniform_real_distribution<double> u(-0.2, 1.2);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(V.rows()) - 1);
  std::normal_distribution<double> noise(0.0, 2.0);
  Vertices P(count, 3);
  for (int k = 0; k < count; ++k) {
    if (k % 2 == 0) {  // near the surface, as in the registration's iterations
      P.row(k) = V.row(pick(rng)) + Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
    } else {
      for (int a = 0; a < 3; ++a) P(k, a) = lo(a) + u(rng) * (hi(a) - lo(a));
    }
  }
  return P;
}

// Same closest distance and point as SurfaceQuery; the face may differ only on a tie (the
// point on an edge or a vertex shared by both faces).
void ExpectSameAnswers(const TriangleMesh& m, const TriangleTree& tree, const Vertices& P, bool hinted) {
  const SurfaceQuery reference(m);
  for (int k = 0; k < P.rows(); ++k) {
    const Eigen::Vector3d p = P.row(k).transpose();
    const SurfaceQuery::Hit r = reference.Closest(p);
    const int hint = hinted ? static_cast<int>((static_cast<long>(k) * 7919) % m.NumFaces()) : -1;
    const TriangleTree::Hit h = tree.Closest(p, hint);
    ASSERT_NEAR(h.distance, r.distance, 1e-9) << "query " << k;
    ASSERT_LT((h.point - r.point).norm(), 1e-6) << "query " << k;
    ASSERT_NEAR(h.barycentric.sum(), 1.0, 1e-9);
    ASSERT_GE(h.barycentric.minCoeff(), -1e-9);
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    for (int c = 0; c < 3; ++c) x += h.barycentric(c) * m.V.row(m.F(h.face, c)).transpose();
    ASSERT_LT((x - h.point).norm(), 1e-6) << "barycentric weights of query " << k;
    if (h.barycentric.minCoeff() > 1e-6) {
      ASSERT_EQ(h.face, r.face) << "query " << k << " inside a face";
    }
    for (double radius : {0.5, 2.0, 6.0}) {
      if (std::abs(r.distance - radius) > 1e-9) {
        ASSERT_EQ(tree.Within(p, radius), r.distance < radius) << "query " << k;
      }
    }
  }
}

TEST(TriangleTree, SameAnswersAsSurfaceQuery) {
  const TriangleMesh& m = SharedTemplate().mesh;
  const TriangleTree tree(m);
  EXPECT_EQ(tree.NumFaces(), m.NumFaces());
  const Vertices P = QueryPoints(m.V, 4000, 1);
  ExpectSameAnswers(m, tree, P, false);
  ExpectSameAnswers(m, tree, P, true);
}

TEST(TriangleTree, RefitFollowsTheMovedSurface) {
  const TriangleMesh& rest = SharedTemplate().mesh;
  TriangleTree tree(rest);
  // A smooth bend and stretch: every face moves, the topology stays.
  TriangleMesh moved = rest;
  for (int i = 0; i < moved.NumVertices(); ++i) {
    const double y = rest.V(i, 1);
    moved.V(i, 0) += 0.002 * y * y;
    moved.V(i, 1) *= 1.1;
    moved.V(i, 2) += 3.0 * std::sin(0.05 * y);
  }
  tree.Refit(moved.V);
  ExpectSameAnswers(moved, tree, QueryPoints(moved.V, 3000, 2), true);
  EXPECT_THROW(tree.Refit(moved.V.topRows(10)), std::exception);
}

TEST(TriangleTree, DegenerateFacesAndBadInput) {
  TriangleMesh m;
  m.V.resize(6, 3);
  m.V << 0, 0, 0, 1, 0, 0, 2, 0, 0,  // collinear
      0, 0, 1, 0, 0, 1, 0, 0, 1;     // one point three times
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 3, 4, 5;
  const TriangleTree tree(m);
  const TriangleTree::Hit h = tree.Closest(Eigen::Vector3d(1.5, 1, 0));
  EXPECT_NEAR(h.distance, 1.0, 1e-12);
  EXPECT_EQ(h.face, 0);
  EXPECT_LT((h.point - Eigen::Vector3d(1.5, 0, 0)).norm(), 1e-12);
  const TriangleTree::Hit g = tree.Closest(Eigen::Vector3d(0, 0, 3), 0);
  EXPECT_NEAR(g.distance, 2.0, 1e-12);
  EXPECT_EQ(g.face, 1);
  TriangleMesh empty;
  empty.V = m.V;
  empty.F.resize(0, 3);
  EXPECT_THROW(TriangleTree{empty}, InputError);
}

// The query order: a permutation of the points (or of the subset) in which consecutive
// points are near each other, unlike the template's own vertex order.
TEST(TriangleTree, SpatialOrderIsAPermutationOfNeighbours) {
  const Vertices& V = SharedTemplate().mesh.V;
  const auto mean_step = [&V](const std::vector<int>& order) {
    double sum = 0;
    for (size_t k = 1; k < order.size(); ++k) sum += (V.row(order[k]) - V.row(order[k - 1])).norm();
    return sum / static_cast<double>(order.size() - 1);
  };
  const std::vector<int> order = SpatialOrder(V);
  std::vector<int> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  std::vector<int> identity(V.rows());
  std::iota(identity.begin(), identity.end(), 0);
  EXPECT_EQ(sorted, identity);
  std::printf("mean step: template order %.2f mm, spatial order %.2f mm\n", mean_step(identity), mean_step(order));
  EXPECT_LT(mean_step(order), 0.1 * mean_step(identity));
  EXPECT_LT(mean_step(order), 3.0);  // the template's edges are 1.37 mm
  // Samples k (row 3k) and a subset keep their members.
  const std::vector<int> samples = SpatialSampleOrder(V, 100, 3);
  std::vector<int> s = samples;
  std::sort(s.begin(), s.end());
  for (int k = 0; k < 100; ++k) EXPECT_EQ(s[k], k);
  const std::vector<int> subset = {7, 3, 3000, 12, 29999};
  std::vector<int> o = SpatialOrder(V, subset), expected = subset;
  std::sort(o.begin(), o.end());
  std::sort(expected.begin(), expected.end());
  EXPECT_EQ(o, expected);
  EXPECT_TRUE(SpatialOrder(V, {}).empty());
}

// Build and query cost against SurfaceQuery (disabled, figures only): the template and a
// simulated scan, 30000 queries near the surface, unhinted and hinted with the last answer.
TEST(TriangleTree, DISABLED_Cost) {
  using Clock = std::chrono::steady_clock;
  const auto since = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };
  const sim::Subject s = sim::SubjectGenerator(SharedTemplate(), {}).Generate(12, 0);
  for (const TriangleMesh* m : {&SharedTemplate().mesh, &s.scan}) {
    auto t0 = Clock::now();
    const SurfaceQuery q(*m);
    const double build_cgal = since(t0);
    t0 = Clock::now();
    TriangleTree tree(*m);
    const double build_tree = since(t0);
    t0 = Clock::now();
    tree.Refit(m->V);
    const double refit = since(t0);
    Vertices P(30000, 3);  // the near-surface ones
    const Vertices all = QueryPoints(m->V, 60000, 3);
    for (int k = 0; k < 30000; ++k) P.row(k) = all.row(2 * k);
    Vertices P2 = P;
    P2.rowwise() += Eigen::RowVector3d(0.05, -0.03, 0.02);
    std::vector<int> hint(P.rows());
    t0 = Clock::now();
    double sum = 0;
    for (int k = 0; k < P.rows(); ++k) sum += q.Closest(P.row(k).transpose()).distance;
    const double query_cgal = since(t0);
    t0 = Clock::now();
    for (int k = 0; k < P.rows(); ++k) {
      const TriangleTree::Hit h = tree.Closest(P.row(k).transpose());
      hint[k] = h.face;
      sum -= h.distance;
    }
    const double query_tree = since(t0);
    t0 = Clock::now();
    for (int k = 0; k < P.rows(); ++k) sum += tree.Closest(P2.row(k).transpose(), hint[k]).distance;
    const double query_hinted = since(t0);
    std::printf("%d vertices %d faces: build CGAL %.3f s, tree %.3f s, refit %.3f s; 30000 queries (one thread) "
                "CGAL %.3f s, tree %.3f s, tree hinted (moved 0.06 mm) %.3f s (checksum %.3g)\n",
                m->NumVertices(), m->NumFaces(), build_cgal, build_tree, refit, query_cgal, query_tree, query_hinted,
                sum);
  }
}

}  // namespace
}  // namespace hs::reg
