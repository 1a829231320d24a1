#include "model/skeleton.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/error.h"
#include "tests/model/synthetic_hand.h"

namespace hs::model {
namespace {

using testing::MakeSyntheticHand;

using testing::SharedSyntheticHand;

Eigen::Vector3d Centroid(const Vertices& V, const std::vector<int>& idx) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i : idx) c += V.row(i).transpose();
  return c / static_cast<double>(idx.size());
}

TEST(Skeleton, JointsAtTheRingCentres) {
  const Skeleton s = EstimateSkeleton(SharedSyntheticHand(), SharedSyntheticHand().mesh.V);
  // Voxel layout of synthetic_hand.cpp, 5 mm voxels: index finger axis at x = 7.5, z = 10.
  EXPECT_LT((s.points.row(kWrist) - Eigen::RowVector3d(37.5, 0.0, 10.0)).norm(), 1e-9);
  EXPECT_LT((s.points.row(kPalmCentre) - Eigen::RowVector3d(37.5, 40.0, 10.0)).norm(), 1e-9);
  EXPECT_LT((s.points.row(kIndexMcp) - Eigen::RowVector3d(7.5, 80.0, 10.0)).norm(), 1e-9);
  EXPECT_LT((s.points.row(kIndexPip) - Eigen::RowVector3d(7.5, 120.0, 10.0)).norm(), 1e-9);
  EXPECT_LT((s.points.row(kThumbIp) - Eigen::RowVector3d(-55.0, 22.5, 10.0)).norm(), 1e-9);
  EXPECT_LT((s.points.row(kNumJoints + 2) - Eigen::RowVector3d(27.5, 175.0, 10.0)).norm(), 1e-9);  // middle tip
  EXPECT_NEAR(s.lengths[5], 40.0, 1e-9);
}

TEST(Skeleton, FramesOrthonormalRightHandedAlongTheBone) {
  const Vertices V = testing::PoseSyntheticHand(SharedSyntheticHand(), SharedSyntheticHand().mesh.V, testing::ModeratePose());
  for (const Vertices* mesh : {&SharedSyntheticHand().mesh.V, &V}) {
    const Skeleton s = EstimateSkeleton(SharedSyntheticHand(), *mesh);
    for (int b = 0; b < kNumBones; ++b) {
      const Eigen::Matrix3d& R = s.rotations[b];
      EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12) << b;
      EXPECT_NEAR(R.determinant(), 1.0, 1e-12) << b;
      EXPECT_LT((R.col(0) - (s.End(b) - s.Origin(b)).normalized()).norm(), 1e-12) << b;
    }
  }
}

TEST(Skeleton, StraightDigitsHaveIdentityLocalRotationsAlongTheDigit) {
  const Skeleton s = EstimateSkeleton(SharedSyntheticHand(), SharedSyntheticHand().mesh.V);
  for (int b : {3, 6, 7, 10, 11, 14, 15, 18, 19})
    EXPECT_LT((s.LocalRotation(b) - Eigen::Matrix3d::Identity()).norm(), 1e-12) << b;
  // Root y: palm-plane normal (index x little MCP directions from the wrist) points to -z here.
  EXPECT_LT((s.rotations[0].col(1) - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
}

TEST(Skeleton, ChainOfParentTransformsGivesWorldFromBone) {
  const Vertices V = testing::PoseSyntheticHand(SharedSyntheticHand(), SharedSyntheticHand().mesh.V, testing::ModeratePose());
  const Skeleton s = EstimateSkeleton(SharedSyntheticHand(), V);
  for (int b = 0; b < kNumBones; ++b) {
    Rigid3d H = s.ParentFromBone(b);
    for (int p = kBones[b].parent_bone; p >= 0; p = kBones[p].parent_bone) H = s.ParentFromBone(p) * H;
    const Rigid3d direct = s.WorldFromBone(b);
    EXPECT_LT((H.translation - direct.translation).norm(), 1e-9) << b;
    EXPECT_LT((H.rotation.toRotationMatrix() - direct.rotation.toRotationMatrix()).norm(), 1e-9) << b;
  }
}

TEST(Skeleton, RigidMotionMovesFramesAndKeepsLocalRotations) {
  const Vertices V = testing::PoseSyntheticHand(SharedSyntheticHand(), SharedSyntheticHand().mesh.V, testing::ModeratePose());
  const Rigid3d T(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())),
                  Eigen::Vector3d(10, -20, 5));
  const Skeleton a = EstimateSkeleton(SharedSyntheticHand(), V);
  const Skeleton b = EstimateSkeleton(SharedSyntheticHand(), Transform(T, V));
  const auto angles = RelativeRotationAnglesDeg(b, a);
  for (int k = 1; k < kNumBones; ++k) EXPECT_LT(angles[k], 1e-6) << k;
  EXPECT_LT((b.rotations[0] - T.rotation.toRotationMatrix() * a.rotations[0]).norm(), 1e-9);
  // The posed skeleton sees the flexion: PIP of the index bent by 40 deg relative to its parent.
  const auto rel = RelativeRotationAnglesDeg(a, EstimateSkeleton(SharedSyntheticHand(), SharedSyntheticHand().mesh.V));
  EXPECT_NEAR(rel[6], 40.0, 1.0);
}

TEST(Skeleton, RingsFromLabelsMatchTheTemplateJoints) {
  const auto& t = SharedSyntheticHand();
  const auto rings = JointRingsFromLabels(t.mesh.NumVertices(), t.mesh.F, t.mesh.labels);
  const double half_step = 0.5 * 5.0 / 2;  // both sides of the label boundary: half a lattice step off
  for (int j = 0; j < kNumJoints; ++j) {
    if (j == kPalmCentre) {
      EXPECT_TRUE(rings[j].empty());
      continue;
    }
    ASSERT_FALSE(rings[j].empty()) << kJointNames[j];
    const double d = (Centroid(t.mesh.V, rings[j]) - Centroid(t.mesh.V, t.joint_vertices[j])).norm();
    EXPECT_LT(d, half_step + 1e-9) << kJointNames[j];
  }
}

TEST(Skeleton, WrongVertexCountIsAnInputError) {
  Vertices V = SharedSyntheticHand().mesh.V.topRows(100);
  EXPECT_THROW(EstimateSkeleton(SharedSyntheticHand(), V), InputError);
}

}  // namespace
}  // namespace hs::model
