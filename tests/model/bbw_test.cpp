#include "model/bbw.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "model/laplacian.h"
#include "model/skinning.h"
#include "tests/model/synthetic_hand.h"

namespace hs::model {
namespace {

using testing::SharedSyntheticHand;

struct CachedWeights {
  SkinningWeights weights;
  BbwReport report;
};
const CachedWeights& SharedBbw() {
  static const CachedWeights w = [] {
    CachedWeights c;
    c.weights = ComputeSkinningWeights(SharedSyntheticHand(), BbwOptions{}, &c.report);
    return c;
  }();
  return w;
}

TEST(Laplacian, ConstantsInKernelLinearFunctionsHarmonicOnAFlatGrid) {
  const int n = 6;
  Vertices V((n + 1) * (n + 1), 3);
  Faces F(2 * n * n, 3);
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) V.row(i * (n + 1) + j) << i * 1.3 + 0.2 * j, j * 0.9, 0.0;
  int f = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const int a = i * (n + 1) + j, b = a + 1, c = a + n + 1, d = c + 1;
      F.row(f++) << a, c, d;
      F.row(f++) << a, d, b;
    }
  const auto K = CotangentStiffness(V, F);
  EXPECT_LT((K * Eigen::VectorXd::Ones(V.rows())).norm(), 1e-12);
  EXPECT_LT((Eigen::MatrixXd(K) - Eigen::MatrixXd(K).transpose()).norm(), 1e-12);
  const Eigen::VectorXd lx = K * V.col(0);
  for (int i = 1; i < n; ++i)
    for (int j = 1; j < n; ++j) EXPECT_NEAR(lx(i * (n + 1) + j), 0.0, 1e-12);
  const double area = 1.3 * n * 0.9 * n;  // a sheared rectangle keeps its area
  EXPECT_NEAR(LumpedMass(V, F, MassType::kVoronoi).sum(), area, 1e-9);
  EXPECT_NEAR(LumpedMass(V, F, MassType::kBarycentric).sum(), area, 1e-9);
}

TEST(Bbw, WeightsAreBoundedAndPartitionUnity) {
  const auto& [w, report] = SharedBbw();
  EXPECT_TRUE(report.converged);
  EXPECT_EQ(report.num_orphan_vertices, 0);
  EXPECT_GT(report.num_components, 10);
  const WeightStats s = ComputeWeightStats(w.W);
  EXPECT_LT(s.max_partition_error, 1e-12);
  EXPECT_GE(s.min_weight, 1e-4);
  EXPECT_LE(s.max_weight, 1.0 + 1e-12);
  EXPECT_LT(s.mean_bones_per_vertex, 2.0);
  // Rigid palm: the carpometacarpal bones carry nothing.
  for (int b : {4, 8, 12, 16}) EXPECT_EQ(Eigen::VectorXd(w.W.col(b)).sum(), 0.0);
}

TEST(Bbw, HandlesAreRigidAndJointRingsBlendTheirTwoBones) {
  const auto& w = SharedBbw().weights;
  const auto handles = SkinningHandles(SharedSyntheticHand(), BbwOptions{});
  for (int i = 0; i < SharedSyntheticHand().mesh.NumVertices(); ++i)
    if (handles[i] >= 0) {
      ASSERT_DOUBLE_EQ(w.W.coeff(i, handles[i]), 1.0) << i;
    }
  // Index PIP ring: shared between bones 5 and 6, about half each; nothing else there.
  const Eigen::MatrixXd dense(w.W);
  for (int i : SharedSyntheticHand().joint_vertices[kIndexPip]) {
    EXPECT_NEAR(dense(i, 5) + dense(i, 6), 1.0, 1e-9);
    EXPECT_GT(dense(i, 5), 0.25);
    EXPECT_GT(dense(i, 6), 0.25);
  }
  // No weight of the index finger's bones on the little finger.
  for (int i = 0; i < SharedSyntheticHand().mesh.NumVertices(); ++i)
    if (SharedSyntheticHand().mesh.labels[i] >= kLittleProximal) {
      EXPECT_EQ(dense(i, 5) + dense(i, 6) + dense(i, 7), 0.0);
    }
}

TEST(Bbw, WeightsChangeMonotonicallyAcrossAJoint) {
  // Along the index finger's lateral midline (x = 0, z = 10 mm), the distal bone's weight
  // rises monotonically from 0 to 1 across the PIP joint (y = 120 mm) and is smooth.
  const auto& w = SharedBbw().weights;
  const auto& V = SharedSyntheticHand().mesh.V;
  std::vector<std::pair<double, double>> line;  // (y, w6)
  for (int i = 0; i < V.rows(); ++i)
    if (std::abs(V(i, 0)) < 1e-9 && std::abs(V(i, 2) - 10.0) < 1e-9 && V(i, 1) > 100.0 && V(i, 1) < 140.0)
      line.emplace_back(V(i, 1), w.W.coeff(i, 6));
  std::sort(line.begin(), line.end());
  ASSERT_GT(line.size(), 10u);
  EXPECT_EQ(line.front().second, 0.0);
  EXPECT_EQ(line.back().second, 1.0);
  double max_step = 0.0;
  for (size_t k = 1; k < line.size(); ++k) {
    EXPECT_GE(line[k].second, line[k - 1].second - 1e-12) << line[k].first;
    max_step = std::max(max_step, line[k].second - line[k - 1].second);
  }
  EXPECT_LT(max_step, 0.35);  // spread over several lattice steps, not a jump
}

TEST(Bbw, RawWeightsSatisfyTheBoxQpOptimalityConditions) {
  // KKT of min w^T Q w, 0 <= w <= 1 on free vertices: gradient (Q w)_i = 0 where the
  // weight is strictly inside, >= 0 at the lower bound, <= 0 at the upper bound.
  const auto& t = SharedSyntheticHand();
  const BbwOptions options;
  const auto handles = SkinningHandles(t, options);
  BbwReport report;
  const Eigen::SparseMatrix<double, Eigen::RowMajor> W =
      RawBoundedBiharmonicWeights(t.mesh.V, t.mesh.F, handles, kNumBones, options, &report);
  EXPECT_TRUE(report.converged);
  EXPECT_GT(report.num_bounded_solves, 0);  // the bounds matter on this shape
  const auto K = CotangentStiffness(t.mesh.V, t.mesh.F);
  const Eigen::VectorXd m = LumpedMass(t.mesh.V, t.mesh.F);
  const Eigen::SparseMatrix<double> Q = K * m.cwiseInverse().asDiagonal() * K;
  const Eigen::MatrixXd dense(W);
  int checked_lower = 0, checked_upper = 0;
  for (int b : {1, 5, 6, 9, 19}) {
    const Eigen::VectorXd w = dense.col(b);
    const Eigen::VectorXd g = Q * w;
    const double scale = Q.diagonal().maxCoeff();
    for (int i = 0; i < w.size(); ++i) {
      if (handles[i] >= 0) continue;
      if (w(i) <= 0.0) {
        EXPECT_GE(g(i), -1e-9 * scale) << b << " " << i;
        ++checked_lower;
      } else if (w(i) >= 1.0) {
        EXPECT_LE(g(i), 1e-9 * scale) << b << " " << i;
        ++checked_upper;
      } else {
        EXPECT_NEAR(g(i), 0.0, 1e-9 * scale) << b << " " << i;
      }
    }
  }
  EXPECT_GT(checked_lower, 0);
}

TEST(Bbw, ArticulatedPalmSplitsThePalmBetweenFiveBones) {
  BbwOptions options;
  options.rigid_palm = false;
  BbwReport report;
  const SkinningWeights w = ComputeSkinningWeights(SharedSyntheticHand(), options, &report);
  EXPECT_TRUE(report.converged);
  EXPECT_FALSE(w.rigid_palm);
  for (int b : {0, 4, 8, 12, 16}) EXPECT_GT(Eigen::VectorXd(w.W.col(b)).sum(), 10.0) << b;
  EXPECT_LT(ComputeWeightStats(w.W).max_partition_error, 1e-12);
}

TEST(SkinningWeightsFile, RoundTripAndCorruptFiles) {
  const auto& w = SharedBbw().weights;
  const auto dir = std::filesystem::temp_directory_path() / "hs_model_bbw_test";
  std::filesystem::create_directories(dir);
  const auto path = dir / "weights.bbw";
  WriteSkinningWeights(path, w);
  const SkinningWeights r = ReadSkinningWeights(path);
  EXPECT_EQ(r.template_id, w.template_id);
  EXPECT_EQ(r.rigid_palm, w.rigid_palm);
  EXPECT_EQ(r.W.nonZeros(), w.W.nonZeros());
  EXPECT_EQ((Eigen::MatrixXd(r.W) - Eigen::MatrixXd(w.W)).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(r.parameters.at("handle_margin_mm").get<double>(), BbwOptions{}.handle_margin_mm);

  // Truncated.
  const auto size = std::filesystem::file_size(path);
  std::filesystem::copy_file(path, dir / "cut.bbw", std::filesystem::copy_options::overwrite_existing);
  std::filesystem::resize_file(dir / "cut.bbw", size - 100);
  EXPECT_THROW(ReadSkinningWeights(dir / "cut.bbw"), InputError);
  // Bad magic.
  {
    std::ofstream out(dir / "junk.bbw", std::ios::binary);
    out << "not a weights file at all";
  }
  EXPECT_THROW(ReadSkinningWeights(dir / "junk.bbw"), InputError);
  EXPECT_THROW(ReadSkinningWeights(dir / "missing.bbw"), InputError);
  // A flipped weight value: rows no longer sum to 1.
  {
    std::fstream f(path, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(static_cast<std::streamoff>(size - 8));
    const double bad = 0.5;
    f.write(reinterpret_cast<const char*>(&bad), sizeof bad);
  }
  try {
    ReadSkinningWeights(path);
    ADD_FAILURE() << "corrupt weight accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("weights.bbw"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace hs::model
