#pragma once
// For tests of bad input: what an InputError says.
#include <functional>
#include <string>

#include "core/error.h"

namespace hs::testing {

// The message of the InputError `f` throws, or "no error" when it throws none.
inline std::string InputErrorMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

}  // namespace hs::testing
