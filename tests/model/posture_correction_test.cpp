#include "model/posture_correction.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/error.h"
#include "model/bbw.h"
#include "tests/model/synthetic_hand.h"

namespace hs::model {
namespace {

using testing::SharedSyntheticHand;
const SkinningWeights& Weights(bool rigid_palm = true) {
  static const SkinningWeights rigid = ComputeSkinningWeights(SharedSyntheticHand(), BbwOptions{});
  static const SkinningWeights articulated = [] {
    BbwOptions o;
    o.rigid_palm = false;
    return ComputeSkinningWeights(SharedSyntheticHand(), o);
  }();
  return rigid_palm ? rigid : articulated;
}

// A different subject in standard posture: the template stretched (straight stays straight).
Vertices Subject() {
  // Larger, and digits and palm thinner about their axis plane z = 10.5 mm: joint ring
  // centroids and so the skeleton's directions stay those of the template.
  Vertices V = 1.05 * SharedSyntheticHand().mesh.V;
  V.col(2) = (V.col(2).array() - 10.5) * 0.92 + 10.5;
  return V;
}

struct Errors {
  double mean = 0.0, max = 0.0;
};
Errors VertexErrors(const Vertices& a, const Vertices& b) {
  const Eigen::VectorXd d = (a - b).rowwise().norm();
  return {d.mean(), d.maxCoeff()};
}

TEST(PostureCorrection, PosedSubjectReturnsToItsStandardPosture) {
  const Vertices standard = Subject();
  const Vertices posed = testing::PoseSyntheticHand(SharedSyntheticHand(), standard, testing::ModeratePose());
  const Errors before = VertexErrors(posed, standard);
  const PostureCorrectionResult r = CorrectPosture(SharedSyntheticHand(), Weights(), posed);
  const Errors after = VertexErrors(r.V, standard);
  std::cout << "synthetic posture correction: mean " << after.mean << " mm, max " << after.max
            << " mm (posed: mean " << before.mean << " mm)\n";
  EXPECT_GT(before.mean, 10.0);
  EXPECT_LT(after.mean, 0.3);
  EXPECT_LT(after.max, 2.5);
  EXPECT_LT(r.residual_max_deg, 3.0);
  // The corrected skeleton has the template's local rotations and the subject's lengths.
  const Skeleton T = PostureCorrector(SharedSyntheticHand(), Weights()).template_skeleton();
  const Skeleton& C = r.corrected_skeleton;
  for (int b = 1; b < kNumBones; ++b) {
    if (kBones[b].part == kPalm) continue;
    const int p = kBones[b].parent_bone, ref = kBones[p].part == kPalm ? 0 : p;
    const Eigen::Matrix3d d = (C.rotations[ref].transpose() * C.rotations[b]) *
                              (T.rotations[ref].transpose() * T.rotations[b]).transpose();
    EXPECT_LT((d - Eigen::Matrix3d::Identity()).norm(), 1e-9) << b;
  }
  for (int b = 0; b < kNumBones; ++b)
    if (b != 1) {  // bone 1 keeps the thumb's CMC ring -> MCP length instead
      EXPECT_NEAR(r.corrected_skeleton.lengths[b], r.posed_skeleton.lengths[b], 1e-9) << b;
    }
  EXPECT_NEAR((r.corrected_skeleton.End(1) - r.corrected_skeleton.thumb_cmc).norm(),
              (r.posed_skeleton.End(1) - r.posed_skeleton.thumb_cmc).norm(), 1e-9);
}

TEST(PostureCorrection, StandardPostureIsAFixedPoint) {
  const Vertices standard = Subject();
  const PostureCorrectionResult r = CorrectPosture(SharedSyntheticHand(), Weights(), standard);
  EXPECT_LT(VertexErrors(r.V, standard).max, 1e-9);
  EXPECT_LT(r.max_correction_deg, 1e-6);
}

TEST(PostureCorrection, RestoreInvertsCorrect) {
  const Vertices posed = testing::PoseSyntheticHand(SharedSyntheticHand(), Subject(), testing::ModeratePose());
  const PostureCorrector corrector(SharedSyntheticHand(), Weights());
  const PostureCorrectionResult r = corrector.Correct(posed);
  EXPECT_LT(VertexErrors(corrector.Restore(r.V, r.corrected_from_posed), posed).max, 1e-9);
  // Restoring the true standard mesh lands near the posed one (same posture).
  EXPECT_LT(VertexErrors(corrector.Restore(Subject(), r.corrected_from_posed), posed).mean, 0.3);
}

TEST(PostureCorrection, RigidMotionOfTheInputIsKept) {
  const Rigid3d T(Eigen::Quaterniond(Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -1, 0.5).normalized())),
                  Eigen::Vector3d(-40, 15, 300));
  const Vertices standard = Subject();
  const Vertices posed = Transform(T, testing::PoseSyntheticHand(SharedSyntheticHand(), standard, testing::ModeratePose()));
  const PostureCorrectionResult r = CorrectPosture(SharedSyntheticHand(), Weights(), posed);
  EXPECT_LT(VertexErrors(r.V, Transform(T, standard)).mean, 0.3);
  // With align_root the root lands on the template's root frame instead.
  PostureCorrectionOptions options;
  options.align_root = true;
  const PostureCorrectionResult a = CorrectPosture(SharedSyntheticHand(), Weights(), posed, options);
  const PostureCorrector corrector(SharedSyntheticHand(), Weights());
  EXPECT_LT((a.corrected_skeleton.points.row(kWrist) - corrector.template_skeleton().points.row(kWrist)).norm(), 1e-9);
  EXPECT_LT(VertexErrors(a.V, standard).mean, 3.0);  // the subject is larger than the template
}

TEST(PostureCorrection, ArticulatedPalmVariant) {
  const Vertices standard = Subject();
  const Vertices posed = testing::PoseSyntheticHand(SharedSyntheticHand(), standard, testing::ModeratePose());
  const PostureCorrectionResult r = CorrectPosture(SharedSyntheticHand(), Weights(false), posed);
  const Errors after = VertexErrors(r.V, standard);
  std::cout << "synthetic posture correction, articulated palm: mean " << after.mean << " mm, max " << after.max
            << " mm\n";
  EXPECT_LT(after.mean, 0.3);
}

TEST(PostureCorrection, MismatchedWeightsAreInputErrors) {
  SkinningWeights w = Weights();
  w.template_id = "another-template";
  EXPECT_THROW(PostureCorrector(SharedSyntheticHand(), w), InputError);
  EXPECT_THROW(CorrectPosture(SharedSyntheticHand(), Weights(), SharedSyntheticHand().mesh.V.topRows(10)), InputError);
  EXPECT_THROW(RestorePosture(Weights(), std::vector<Rigid3d>(3), SharedSyntheticHand().mesh.V), InputError);
}

}  // namespace
}  // namespace hs::model
