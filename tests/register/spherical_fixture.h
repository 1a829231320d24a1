#pragma once
// The template and its spherical parameterisation, computed once per test binary (seconds each).
#include "register/spherical_parameterization.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::registration::testing {

inline const SphericalParameterization& TemplateSphere() {
  static const SphericalParameterization p =
      ComputeSphericalParameterization(sim::testing::SharedTemplate().mesh, {}, "template");
  return p;
}

}  // namespace hs::registration::testing
