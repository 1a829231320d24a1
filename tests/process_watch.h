#pragma once
// Watching real processes in tests: waiting on a condition, and whether a pid still runs.
#include <chrono>
#include <fstream>
#include <string>
#include <thread>

#include "core/error.h"

namespace hs::testing {

// Polls every millisecond until done() or `limit` (generous: a loaded machine; figures are
// asserted apart). False when the limit passed first.
template <class Done>
bool WaitFor(Done done, std::chrono::seconds limit) {
  const auto until = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// A process that runs (a zombie has ended: it only waits to be reaped).
inline bool Alive(int pid) {
  std::ifstream in(Concat("/proc/", pid, "/stat"));
  std::string line;
  if (!std::getline(in, line)) return false;
  const size_t paren = line.rfind(')');
  return paren != std::string::npos && paren + 2 < line.size() && line[paren + 2] != 'Z';
}

}  // namespace hs::testing
