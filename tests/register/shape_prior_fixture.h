#pragma once
// The registration's population shape prior in tests: a PCA of simulated hands whose
// seeds are disjoint from every test's subjects (those are Generate(seed, 0) with small
// seeds; the prior's are Generate(kPriorSeed, i)).
#include <cstdint>

#include "model/skinning.h"
#include "register/shape_prior.h"
#include "sim/subject_generator.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::reg::testing {

constexpr std::uint64_t kPriorSeed = 7000;
constexpr int kPriorHands = 60;

inline const ShapePrior& SharedShapePrior(int hands = kPriorHands, int components = 0) {
  static const ShapePrior p =
      ShapePriorFromModel(sim::PopulationShapeModel(sim::testing::SharedTemplate(), hands, kPriorSeed),
                          sim::testing::SharedTemplate(), components);
  return p;
}

// The shared template's skinning weights, computed once per process.
inline const model::SkinningWeights& SharedWeights() {
  static const model::SkinningWeights w = model::ComputeSkinningWeights(sim::testing::SharedTemplate());
  return w;
}

}  // namespace hs::reg::testing
