// The registration's self-check against registrations known to be right or wrong: the
// external hands (as given and mirrored into left hands) and simulated scans registered as
// usual, and deliberately wrong registrations made from them by perturbing NICP's start
// (digits shifted one over, a finger turned onto its neighbour, the thumb folded into the
// palm, the palm turned over). Whether a registration is wrong is decided by the truth
// (external: tips and hand-only distances, tests/register/external_hands.h; simulated: the
// correspondence error), never by the check itself.
#include <gtest/gtest.h>

#include <cstdio>

#include "core/error.h"
#include "core/surface_distance.h"
#include "model/bbw.h"
#include "model/hand_topology.h"
#include "model/skeleton.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "tests/register/external_hands.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

using sim::testing::SharedTemplate;

const model::SkinningWeights& SharedWeights() {
  static const model::SkinningWeights w = model::ComputeSkinningWeights(SharedTemplate());
  return w;
}

enum class Perturbation { kShiftRadial, kRingOnMiddle, kThumbFolded, kPalmTurned, kIndexOnMiddle, kShiftUlnar };
constexpr int kNumPerturbations = 6;
const char* Name(Perturbation p) {
  constexpr std::array<const char*, kNumPerturbations> names = {"shift-radial", "ring-on-middle", "thumb-folded",
                                                                "palm-turned", "index-on-middle", "shift-ulnar"};
  return names[static_cast<int>(p)];
}

// The parts of a digit (0 thumb .. 4 little) turned rigidly about `pivot`.
void TurnDigit(const model::HandTemplate& t, int digit, const Eigen::Matrix3d& R, const Eigen::Vector3d& pivot,
               Vertices& V) {
  for (int i = 0; i < V.rows(); ++i)
    if (model::DigitOfPart(t.mesh.labels[i]) == digit)
      V.row(i) = (R * (V.row(i).transpose() - pivot) + pivot).transpose();
}

// The rotation about the joint that turns `digit`'s tip direction onto `onto`'s.
void TurnOnto(const model::HandTemplate& t, int digit, int onto, Vertices& V) {
  const model::KeyPoints k = model::EstimateKeyPoints(t, V);
  const int mcp = std::array<int, 5>{model::kThumbMcp, model::kIndexMcp, model::kMiddleMcp, model::kRingMcp,
                                     model::kLittleMcp}[digit];
  const Eigen::Vector3d pivot = k.row(mcp).transpose();
  const Eigen::Vector3d from = k.row(model::kNumJoints + digit).transpose() - pivot;
  const Eigen::Vector3d to = k.row(model::kNumJoints + onto).transpose() - pivot;
  TurnDigit(t, digit, Eigen::Quaterniond::FromTwoVectors(from, to).toRotationMatrix(), pivot, V);
}

// A wrong start for NICP from a right registration (hand frame, #V x 3).
Vertices Perturbed(const model::HandTemplate& t, Vertices V, Perturbation p) {
  const Eigen::Vector3d centroid = V.colwise().mean().transpose();
  switch (p) {
    case Perturbation::kShiftRadial: V.col(0).array() += 20.0; break;
    case Perturbation::kShiftUlnar: V.col(0).array() -= 20.0; break;
    case Perturbation::kRingOnMiddle: TurnOnto(t, 3, 2, V); break;
    case Perturbation::kIndexOnMiddle: TurnOnto(t, 1, 2, V); break;
    case Perturbation::kThumbFolded: {
      const model::KeyPoints k = model::EstimateKeyPoints(t, V);
      const Eigen::Vector3d pivot = k.row(model::kThumbMcp).transpose();
      TurnDigit(t, 0, Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix(), pivot, V);
      break;
    }
    case Perturbation::kPalmTurned:
      V = ((V.rowwise() - centroid.transpose()) * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix().transpose())
              .rowwise() +
          centroid.transpose();
      break;
  }
  return V;
}

struct Case {
  std::string name;
  TriangleMesh scan;
  std::optional<testing::ExternalHand> external;  // truth by tips and hand-only distances
  Vertices posed;                                 // simulated: the true template-topology hand
};

// Wrong by the truth: a tip more than 5 mm off or hand-only p95 over 1.5 mm (external);
// correspondence mean over 2 mm or p95 over 5 mm (simulated).
bool TrulyWrong(const Case& c, const RegistrationResult& r, std::string* figures) {
  if (c.external) {
    const testing::ExternalFigures f = testing::MeasureExternal(r.registered, SharedTemplate().mesh.labels, WristCapVertices(SharedTemplate()), *c.external);
    *figures = Concat("worst tip ", f.worst_tip_mm, " mm, p95 ", f.scan_to_registered.p95, " / ",
                      f.registered_to_scan.p95, " mm");
    return f.worst_tip_mm > 5.0 || f.scan_to_registered.p95 > 1.5 || f.registered_to_scan.p95 > 1.5;
  }
  const DistanceStats e = Summarize(VertexErrors(r.registered.V, c.posed));
  *figures = Concat("correspondence mean ", e.mean, " p95 ", e.p95, " mm");
  return e.mean > 2.0 || e.p95 > 5.0;
}

std::vector<Case> Cases() {
  std::vector<Case> cases;
  for (const testing::ExternalHand& hand : testing::LoadExternalHands(testing::ExternalHandsFolder()))
    for (const testing::Variant v : {testing::Variant::kAsGiven, testing::Variant::kMirrored}) {
      Case c;
      c.external = testing::MakeVariant(hand, v);
      c.name = c.external->name;
      c.scan = c.external->mesh;
      cases.push_back(std::move(c));
    }
  for (const std::uint64_t seed : {11u, 21u}) {
    sim::SubjectOptions o;
    o.left_hand_fraction = seed == 21 ? 1.0 : 0.0;
    const sim::Subject s = sim::SubjectGenerator(SharedTemplate(), o).Generate(seed, 0);
    Case c;
    c.name = Concat("sim seed ", seed);
    c.scan = s.scan;
    c.posed = s.posed.V;
    cases.push_back(std::move(c));
  }
  return cases;
}

TEST(RegistrationCheck, FlagsWrongRegistrationsAndPassesRightOnes) {
  const model::HandTemplate& t = SharedTemplate();
  int right = 0, right_flagged = 0, wrong = 0, wrong_flagged = 0, index = 0;
  auto count = [&](const std::string& what, const Case& c, const RegistrationResult& r) {
    std::string figures;
    const bool is_wrong = TrulyWrong(c, r, &figures);
    const bool flagged = r.check.verdict != Verdict::kOk;
    (is_wrong ? wrong : right) += 1;
    (is_wrong ? wrong_flagged : right_flagged) += flagged ? 1 : 0;
    std::printf("%-44s %-6s check %-7s %s%s\n", what.c_str(), is_wrong ? "wrong" : "right", r.check.VerdictName(),
                figures.c_str(), is_wrong != flagged ? "   <-- MISSED" : "");
    if (is_wrong != flagged)
      for (const std::string& reason : r.check.reasons) std::printf("      %s\n", reason.c_str());
  };
  for (const Case& c : Cases()) {
    const RegistrationResult r = RegisterScan(t, SharedWeights(), c.scan);
    count(c.name, c, r);
    // Two kinds of wrong start per case, every kind on a third of the cases.
    for (int k = 0; k < 2; ++k, ++index) {
      const Perturbation p = static_cast<Perturbation>(index % kNumPerturbations);
      InitialCorrespondence initial;
      initial.V = FromHandFrame(r.alignment, Perturbed(t, r.nicp.V, p));
      initial.method = Name(p);
      RegistrationOptions o;
      o.method = RegistrationMethod::kSpherical;  // NICP from the given map
      o.allow_low_confidence = true;
      const RegistrationResult bad = RegisterScan(t, SharedWeights(), c.scan, o, &initial);
      count(Concat(c.name, " ", Name(p)), c, bad);
    }
  }
  std::printf("right: %d, %d flagged; wrong: %d, %d flagged\n", right, right_flagged, wrong, wrong_flagged);
  EXPECT_GE(wrong, 20) << "too few wrong registrations to judge the check";
  EXPECT_GE(wrong_flagged, 0.95 * wrong);
  EXPECT_LE(right_flagged, 0.05 * right);
}

}  // namespace
}  // namespace hs::reg
