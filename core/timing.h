#pragma once
// Wall-clock seconds, for the timings every stage reports.
#include <chrono>

namespace hs {

inline double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace hs
