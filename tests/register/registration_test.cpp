// Registration against the simulator's ground truth (scan-like meshes with artefacts).
#include <gtest/gtest.h>

#include <cstdio>

#include "core/error.h"
#include "core/surface_distance.h"
#include "model/bbw.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg {
namespace {

using sim::testing::SharedTemplate;

const model::SkinningWeights& SharedWeights() {
  static const model::SkinningWeights w = model::ComputeSkinningWeights(SharedTemplate());
  return w;
}

sim::Subject MakeSubject(std::uint64_t seed, sim::PosturePreset preset = sim::PosturePreset::kStandard,
                         bool left = false) {
  sim::SubjectOptions o;
  o.preset = preset;
  o.left_hand_fraction = left ? 1.0 : 0.0;
  return sim::SubjectGenerator(SharedTemplate(), o).Generate(seed, 0);
}

struct Figures {
  double corr_mean = 0, corr_p95 = 0, surface_matched = 0, surface_all = 0, joints = 0;
};

Figures Measure(const RegistrationResult& r, const Vertices& posed, const sim::JointMatrix& joints) {
  Figures f;
  const DistanceStats c = Summarize(VertexErrors(r.registered.V, posed));
  f.corr_mean = c.mean;
  f.corr_p95 = c.p95;
  f.surface_matched = r.residual_matched.mean;
  f.surface_all = r.residual_all.mean;
  f.joints = (r.joints - joints).rowwise().norm().mean();
  std::printf("  corr mean %.3f p95 %.3f | surface matched %.3f all %.3f | joints %.3f | %.2f s (pose %.2f nicp %.2f)\n",
              f.corr_mean, f.corr_p95, f.surface_matched, f.surface_all, f.joints, r.seconds.total, r.seconds.pose,
              r.seconds.nicp);
  return f;
}

TEST(Registration, StandardPresetMeetsAcceptance) {
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const sim::Subject s = MakeSubject(seed);
    const RegistrationResult r = RegisterScan(SharedTemplate(), SharedWeights(), s.scan);
    std::printf("seed %llu:", static_cast<unsigned long long>(seed));
    const Figures f = Measure(r, s.posed.V, s.joints);
    EXPECT_EQ(r.chirality, Chirality::kRight);
    EXPECT_LT(f.corr_mean, 1.0) << "seed " << seed;
    EXPECT_LT(f.corr_p95, 2.5) << "seed " << seed;
    EXPECT_LT(f.surface_matched, 0.2) << "seed " << seed;
    EXPECT_LT(f.joints, 2.0) << "seed " << seed;
  }
}

}  // namespace
}  // namespace hs::reg
