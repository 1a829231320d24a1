// The digits found on a scan before any template is fitted: on the template itself, on
// simulated scan-like meshes (forearm stubs, artefacts, left hands) and on the external hands.
#include <gtest/gtest.h>

#include <cstdio>

#include "core/error.h"
#include "model/hand_topology.h"
#include "register/scan_digits.h"
#include "sim/subject_generator.h"
#include "tests/register/external_hands.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

using sim::testing::SharedTemplate;

void Print(const std::string& name, const ScanDigits& d) {
  std::printf("%s: found %d (%s), %d branches, thumb margin %.1f mm%s, wrist %s, %.3f s\n", name.c_str(), d.found,
              d.reason.c_str(), d.num_branches, d.thumb_margin_mm, d.thumb_thickest ? " thickest" : "",
              d.wrist_is_cut ? "cut" : "extremity", d.seconds);
}

TEST(ScanDigits, TheTemplatesDigitsAreItsParts) {
  const model::HandTemplate& t = SharedTemplate();
  const ScanDigits d = FindScanDigits(t.mesh);
  Print("template", d);
  ASSERT_TRUE(d.found) << d.reason;
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(model::DigitOfPart(t.mesh.labels[d.digits[k].tip_vertex]), k) << "digit " << k << "'s tip";
    int in_region = 0, right = 0;
    for (int i = 0; i < t.mesh.NumVertices(); ++i)
      if (d.digit_of_vertex[i] == k) {
        ++in_region;
        right += model::DigitOfPart(t.mesh.labels[i]) == k ? 1 : 0;
      }
    std::printf("  digit %d: %d vertices, %.1f %% on its parts, web %.1f mm, length %.1f mm, radius %.1f mm\n", k,
                in_region, 100.0 * right / std::max(1, in_region), d.digits[k].web_distance_mm, d.digits[k].length_mm,
                d.digits[k].radius_mm);
    EXPECT_GT(in_region, 500);
    EXPECT_GT(right, 0.95 * in_region) << "digit " << k;
  }
}

// Simulated scan-like meshes: forearm stubs, holes, noise; right and left; standard and wide.
TEST(ScanDigits, SimulatedScansTipsAtTheTrueTips) {
  for (const bool left : {false, true})
    for (const sim::PosturePreset preset : {sim::PosturePreset::kStandard, sim::PosturePreset::kWide})
      for (const std::uint64_t seed : {11u, 12u, 13u}) {
        sim::SubjectOptions o;
        o.preset = preset;
        o.left_hand_fraction = left ? 1.0 : 0.0;
        const sim::Subject s = sim::SubjectGenerator(SharedTemplate(), o).Generate(seed, 0);
        const ScanDigits d = FindScanDigits(s.scan);
        Print(Concat("seed ", seed, left ? " left" : " right", preset == sim::PosturePreset::kWide ? " wide" : ""), d);
        ASSERT_TRUE(d.found) << d.reason;
        for (int k = 0; k < 5; ++k) {
          const double e = (d.digits[k].tip - s.joints.row(16 + k).transpose()).norm();
          EXPECT_LT(e, 12.0) << "seed " << seed << " digit " << k;
        }
      }
}

TEST(ScanDigits, ExternalHandsTipsAtTheirLandmarks) {
  using testing::Variant;
  for (const testing::ExternalHand& hand : testing::LoadExternalHands(testing::ExternalHandsFolder()))
    for (const Variant v : {Variant::kAsGiven, Variant::kMirrored, Variant::kTurned, Variant::kRemeshed}) {
      const testing::ExternalHand h = testing::MakeVariant(hand, v);
      const ScanDigits d = FindScanDigits(h.mesh);
      Print(h.name, d);
      ASSERT_TRUE(d.found) << h.name << ": " << d.reason;
      EXPECT_TRUE(d.wrist_is_cut) << h.name;
      for (int k = 0; k < 5; ++k) {
        const double e = (d.digits[k].tip - h.Joint(k + 1, 4)).norm();
        EXPECT_LT(e, 12.0) << h.name << " digit " << k;
      }
    }
}

}  // namespace
}  // namespace hs::reg
