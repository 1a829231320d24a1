#pragma once
// One full-resolution template per test process: building it takes 6 s. Under CTest the
// fixture test test_data.template has built it once with `handstation sim template` and
// HS_TEST_TEMPLATE names its folder (TemplateTest.TheFixtureFileIsTheBuiltTemplate checks
// the two are the same); a test binary run by hand builds its own.
#include <cstdlib>

#include "model/hand_template.h"
#include "sim/template_builder.h"

namespace hs::sim::testing {

inline const char* FixtureTemplateFolder() { return std::getenv("HS_TEST_TEMPLATE"); }

inline const model::HandTemplate& SharedTemplate() {
  static const model::HandTemplate t = [] {
    if (const char* folder = FixtureTemplateFolder()) return model::ReadHandTemplate(folder);
    return BuildTemplate();
  }();
  return t;
}

}  // namespace hs::sim::testing
