#pragma once
// Joint angles of a synthetic hand, in degrees, relative to the standard posture
// (palm flat, fingers extended and spread as in the template). Flexion is
// positive towards the palm, abduction positive towards the thumb (radial).
// Digits: 0 thumb, 1 index, 2 middle, 3 ring, 4 little.
#include <array>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

namespace hs::sim {

struct HandPosture {
  std::array<double, 5> mcp_flexion{};    // thumb: MCP
  std::array<double, 5> mcp_abduction{};  // fingers only (thumb entry unused)
  std::array<double, 5> pip_flexion{};    // thumb: IP
  std::array<double, 5> dip_flexion{};    // fingers only
  double thumb_cmc_flexion = 0;           // towards the palm
  double thumb_cmc_abduction = 0;         // away from the index finger
  double wrist_flexion = 0;
  double wrist_deviation = 0;             // radial positive

  nlohmann::json ToJson() const;
  static HandPosture FromJson(const nlohmann::json& j);
  double MaxAbsAngle() const;
};

// Angle ranges of each preset: docs/SIMULATOR.md, "Postures".
enum class PosturePreset {
  kStandard,  // the scanning posture with realistic per-subject deviations
  kWide,      // up to about 60 degrees of flexion, to stress posture correction
  // Postures a clinic sees; digits may touch (HandBody presses them together).
  kRelaxed,   // the resting hand: a flexion cascade towards the little finger, mild adduction
  kAdducted,  // fingers extended and pressed together, thumb alongside
  kPointing,  // index extended, middle to little flexed about 90 degrees at MCP and PIP
  kPinching,  // thumb tip on the index tip (ClosePinch in hand_body.h solves the pinch per shape)
};
// "standard", "wide", "relaxed", "adducted", "pointing", "pinching"; InputError otherwise.
PosturePreset ParsePosturePreset(const std::string& name);
std::string ToString(PosturePreset preset);
const std::vector<PosturePreset>& AllPosturePresets();
// Whether a preset's digits may touch (the others' samplers reject contact).
bool AllowsContact(PosturePreset preset);

HandPosture SamplePosture(PosturePreset preset, std::mt19937_64& rng);

}  // namespace hs::sim
