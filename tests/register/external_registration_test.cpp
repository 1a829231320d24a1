// The chain's default registration (the population prior) on hands the simulator did not
// make, against issue 20's figures, and scans cut open at the wrist or on the forearm.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "core/surface_distance.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "tests/register/external_hands.h"
#include "tests/register/shape_prior_fixture.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

using sim::testing::SharedTemplate;

RegistrationOptions WithPrior() {
  RegistrationOptions o;
  o.shape_prior = &testing::SharedShapePrior();
  return o;
}

// docs/REGISTRATION.md, "Figures": every tip within 5 mm of its scan digit's, hand-only
// distances both ways mean < 0.3 mm and p95 < 1.0 mm, and no hand `failed`.
TEST(ExternalHands, DefaultChainMeetsTheFigures) {
  const model::HandTemplate& t = SharedTemplate();
  for (const testing::ExternalHand& hand : testing::LoadExternalHands(testing::ExternalHandsFolder())) {
    const RegistrationResult r = RegisterScan(t, testing::SharedWeights(), hand.mesh, WithPrior());
    const testing::ExternalFigures f = testing::MeasureExternal(r.registered, t.mesh.labels, WristCapVertices(t), hand);
    std::printf("%-24s %-6s worst tip %.1f mm, scan -> registered %.3f / %.3f, registered -> scan %.3f / %.3f mm\n",
                hand.name.c_str(), r.check.VerdictName(), f.worst_tip_mm, f.scan_to_registered.mean,
                f.scan_to_registered.p95, f.registered_to_scan.mean, f.registered_to_scan.p95);
    EXPECT_LE(f.worst_tip_mm, 5.0) << hand.name;
    EXPECT_LT(f.scan_to_registered.mean, 0.3) << hand.name;
    EXPECT_LT(f.scan_to_registered.p95, 1.0) << hand.name;
    EXPECT_LT(f.registered_to_scan.mean, 0.3) << hand.name;
    EXPECT_LT(f.registered_to_scan.p95, 1.0) << hand.name;
    EXPECT_NE(r.check.verdict, Verdict::kFailed) << hand.name;
  }
}

struct CutScan {
  sim::Subject subject;
  TriangleMesh scan;  // cut open `proximal_mm` proximal of the true wrist plane
};

CutScan CutSubject(std::uint64_t seed, double proximal_mm) {
  CutScan c{sim::SubjectGenerator(SharedTemplate(), sim::SubjectOptions{}).Generate(seed, 0), {}};
  const testing::Plane wrist = testing::WristCapPlane(c.subject.posed, WristCapVertices(SharedTemplate()));
  c.scan = testing::CutOpen(c.subject.scan, wrist.point - proximal_mm * wrist.normal, wrist.normal);
  return c;
}

// Cut at the wrist: the template's wrist ring goes onto the cut, and the fit is closer to
// the truth than without the pull.
TEST(WristCut, ScanCutAtTheWristGetsTheRingOnTheCut) {
  const CutScan c = CutSubject(11, 0.0);
  const RegistrationResult pulled = RegisterScan(SharedTemplate(), testing::SharedWeights(), c.scan, WithPrior());
  RegistrationOptions no_pull = WithPrior();
  no_pull.wrist_cut_reach_mm = 0;
  const RegistrationResult left = RegisterScan(SharedTemplate(), testing::SharedWeights(), c.scan, no_pull);
  const DistanceStats e = Summarize(VertexErrors(pulled.registered.V, c.subject.posed.V));
  const DistanceStats e0 = Summarize(VertexErrors(left.registered.V, c.subject.posed.V));
  std::printf("pulled: ring %.2f mm distal of the cut before NICP, %.2f after; correspondence %.3f / %.3f mm "
              "(not pulled: %.3f / %.3f mm, ring %.2f after)\n",
              pulled.wrist_offset_mm, pulled.check.wrist_distal_of_cut_mm, e.mean, e.p95, e0.mean, e0.p95,
              left.check.wrist_distal_of_cut_mm);
  ASSERT_TRUE(pulled.scan_digits.wrist_is_cut);
  EXPECT_TRUE(pulled.wrist_pulled_to_cut);
  EXPECT_FALSE(left.wrist_pulled_to_cut);
  EXPECT_LT(std::abs(pulled.check.wrist_distal_of_cut_mm), 1.5);
  EXPECT_EQ(pulled.check.verdict, Verdict::kOk);
  EXPECT_LT(e.mean, 1.0);
  EXPECT_LE(e.mean, e0.mean + 0.02);
}

// Cut on the forearm, beyond the pull's reach: the ring is left alone and the check, unable to
// tell a forearm stub from a long palm, asks for review; never a wrong fit said `ok`.
TEST(WristCut, ForearmCutIsNotTakenForTheWrist) {
  const CutScan c = CutSubject(11, 12.0);
  const RegistrationResult r = RegisterScan(SharedTemplate(), testing::SharedWeights(), c.scan, WithPrior());
  const DistanceStats e = Summarize(VertexErrors(r.registered.V, c.subject.posed.V));
  std::printf("ring %.2f mm distal of the cut; correspondence %.3f / %.3f mm; %s\n", r.wrist_offset_mm, e.mean, e.p95,
              r.check.VerdictName());
  ASSERT_TRUE(r.scan_digits.wrist_is_cut);
  EXPECT_FALSE(r.wrist_pulled_to_cut);
  EXPECT_GT(r.wrist_offset_mm, RegistrationOptions{}.wrist_cut_reach_mm);
  EXPECT_LT(e.mean, 1.0);
  if (r.check.verdict == Verdict::kOk) {
    EXPECT_LT(e.p95, 3.0);
  }
}

}  // namespace
}  // namespace hs::reg
