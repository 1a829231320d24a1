#pragma once
// One capture of a synthetic hand by the simulated rig, through the real capture
// path (sim backend + rig renderer -> Rig::Capture -> capture set), with the ground
// truth beside the set. Used by `handstation sim capture` and by scan sessions.
//
//   SimCaptureOutcome c = CaptureSimulatedHand(spec, hand_template, out, "set");
//   // out/set (capture set), out/set.truth (truth), c.report (timings, coverage)
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "capture/rig.h"
#include "model/hand_template.h"

namespace hs::station {

struct SimCaptureSpec {
  std::string rig = "config/rigs/sim-50.yaml";
  std::uint64_t seed = 1;      // subject generator seed
  int index = 0;               // subject index
  std::string preset = "standard";
  bool left = false;
  double tremor_mm = 0;        // RMS hand tremor
  double jitter_ms = 0;        // per-camera exposure latency in [0, jitter): the skew the tremor acts over
  double grid = 0.5;           // hand isosurface spacing, mm
  int supersampling = 2;
  bool noise = true;
  int png_compression = 1;
  void Check() const;          // InputError naming the field
  nlohmann::json ToJson() const;
  static SimCaptureSpec FromJson(const nlohmann::json& j, const std::string& what);  // InputError naming `what`
};

struct SimCaptureOutcome {
  capture::RigCaptureResult shot;
  std::filesystem::path set, truth;
  bool complete = false;
  std::string reason;          // why not complete
  nlohmann::json report;       // rig, subject, cameras, coverage, seconds, paths
};

// Every camera on the sim backend: captures of this rig image a simulated subject.
bool IsSimulatedRig(const capture::RigConfig& rig);

// InputError for a rig with a non-sim camera, a bad spec, or an existing set folder.
SimCaptureOutcome CaptureSimulatedHand(const SimCaptureSpec& spec, const model::HandTemplate& hand_template,
                                       const std::filesystem::path& out, const std::string& name);

}  // namespace hs::station
