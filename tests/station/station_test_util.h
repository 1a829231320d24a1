#pragma once
// Helpers of the station tests: the handstation binary, a small shape model.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "core/error.h"

namespace hs::station {

inline void Run(const std::string& command) {
  const std::string line = std::string(HS_HANDSTATION_EXE) + " " + command + " > /dev/null";
  ASSERT_EQ(std::system(line.c_str()), 0) << line;
}

// A small posture-invariant model (12 simulated subjects) with its template and weights.
inline std::filesystem::path BuildModel(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  Run(Concat("sim population --count 12 --seed 1 --no-scan --out ", (dir / "pop").string()));
  const fs::path t = dir / "pop" / "template", w = dir / "w.bbw";
  Run(Concat("model skinning-weights --template ", t.string(), " --out ", w.string()));
  for (const auto& e : fs::directory_iterator(dir / "pop")) {
    if (e.path().filename().string().rfind("subject_", 0) != 0) continue;
    Run(Concat("model correct-posture --template ", t.string(), " --weights ", w.string(), " --in ",
               (e.path() / "posed.ply").string(), " --out ", (e.path() / "corrected.ply").string()));
  }
  const fs::path model = dir / "model.hsm";
  Run(Concat("model build --method pca --in ", (dir / "pop").string(), " --filter corrected.ply --template ", t.string(),
             " --weights ", w.string(), " --out ", model.string()));
  return model;
}

}  // namespace hs::station
