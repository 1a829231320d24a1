#include "sim/hand_posture.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace hs::sim {

namespace {

constexpr std::array<std::pair<PosturePreset, const char*>, 6> kPresetNames = {{
    {PosturePreset::kStandard, "standard"}, {PosturePreset::kWide, "wide"},
    {PosturePreset::kRelaxed, "relaxed"},   {PosturePreset::kAdducted, "adducted"},
    {PosturePreset::kPointing, "pointing"}, {PosturePreset::kPinching, "pinching"}}};

// The reference spread of the fingers (HandBody::kSpreadDegrees): abduction by
// minus this makes a finger parallel to the hand's long axis.
constexpr std::array<double, 5> kSpread = {38, 9, 1, -7, -16};

}  // namespace

PosturePreset ParsePosturePreset(const std::string& name) {
  for (const auto& [preset, preset_name] : kPresetNames)
    if (name == preset_name) return preset;
  throw InputError(Concat("unknown posture preset '", name,
                          "' (expected standard, wide, relaxed, adducted, pointing or pinching)"));
}

std::string ToString(PosturePreset preset) {
  for (const auto& [p, name] : kPresetNames)
    if (p == preset) return name;
  HS_CHECK(false, "posture preset ", static_cast<int>(preset));
  return {};
}

const std::vector<PosturePreset>& AllPosturePresets() {
  static const std::vector<PosturePreset> all = [] {
    std::vector<PosturePreset> v;
    for (const auto& entry : kPresetNames) v.push_back(entry.first);
    return v;
  }();
  return all;
}

bool AllowsContact(PosturePreset preset) { return preset != PosturePreset::kStandard && preset != PosturePreset::kWide; }

HandPosture SamplePosture(PosturePreset preset, std::mt19937_64& rng) {
  HandPosture p;
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  auto clamp = [](double v, double lo, double hi) { return std::clamp(v, lo, hi); };
  if (preset == PosturePreset::kStandard) {
    // Asked to keep the palm flat and the fingers extended and abducted, subjects
    // still deviate by several degrees per joint (slight flexion is more common than
    // hyperextension).
    for (int d = 0; d < 5; ++d) {
      p.mcp_flexion[d] = clamp(3 + 5 * normal(rng), -8, 18);
      p.pip_flexion[d] = clamp(4 + 5 * normal(rng), -5, 20);
      p.dip_flexion[d] = d == 0 ? 0 : clamp(3 + 4 * normal(rng), -5, 15);
      p.mcp_abduction[d] = d == 0 ? 0 : clamp(4 * normal(rng), -10, 10);
    }
    p.thumb_cmc_flexion = clamp(5 * normal(rng), -12, 12);
    p.thumb_cmc_abduction = clamp(5 * normal(rng), -12, 12);
    p.wrist_flexion = clamp(4 * normal(rng), -10, 10);
    p.wrist_deviation = clamp(3 * normal(rng), -8, 8);
  } else if (preset == PosturePreset::kWide) {
    for (int d = 0; d < 5; ++d) {
      const double curl = uniform(rng);  // fingers tend to flex together
      p.mcp_flexion[d] = clamp(60 * (0.6 * curl + 0.4 * uniform(rng)), -10, 60);
      p.pip_flexion[d] = clamp(60 * (0.6 * curl + 0.4 * uniform(rng)), 0, 60);
      p.dip_flexion[d] = d == 0 ? 0 : clamp(0.7 * p.pip_flexion[d] + 5 * normal(rng), 0, 50);
      p.mcp_abduction[d] = d == 0 ? 0 : clamp(8 * normal(rng), -15, 15);
    }
    p.mcp_flexion[0] = clamp(35 * uniform(rng), 0, 40);
    p.pip_flexion[0] = clamp(45 * uniform(rng), 0, 50);
    p.thumb_cmc_flexion = clamp(8 * normal(rng), -15, 15);
    p.thumb_cmc_abduction = clamp(8 * normal(rng), -15, 15);
    p.wrist_flexion = clamp(15 * normal(rng), -30, 30);
    p.wrist_deviation = clamp(8 * normal(rng), -15, 15);
  } else {
    // A deviation of sd degrees about `mean`, clipped to mean +- limit.
    auto around = [&](double mean, double sd, double limit) { return clamp(mean + sd * normal(rng), mean - limit, mean + limit); };
    // The resting hand: flexion increasing from the index to the little finger,
    // the fingers half-way adducted, the thumb resting against the index side.
    auto relax_finger = [&](int d) {
      p.mcp_flexion[d] = around(13 + 7 * d, 5, 10);  // 20 .. 41
      p.pip_flexion[d] = around(18 + 7 * d, 5, 10);  // 25 .. 46
      p.dip_flexion[d] = around(6 + 2.5 * d, 3, 6);  // 8.5 .. 16
      p.mcp_abduction[d] = around(-0.5 * kSpread[d], 2.5, 5);
    };
    // Flexed into the palm, the flexion planes parallel (the fingers side by side).
    auto flex_finger = [&](int d) {
      p.mcp_flexion[d] = around(88, 3, 8);
      p.pip_flexion[d] = around(92, 3, 8);
      p.dip_flexion[d] = around(40, 6, 15);
      p.mcp_abduction[d] = around(-kSpread[d], 1, 2.5);
    };
    // Extended (the scanning posture's spread of deviations, a little tighter).
    auto extend_finger = [&](int d, double abduction) {
      p.mcp_flexion[d] = around(2, 3, 6);
      p.pip_flexion[d] = around(3, 3, 6);
      p.dip_flexion[d] = around(2, 2, 4);
      p.mcp_abduction[d] = abduction;
    };
    switch (preset) {
      case PosturePreset::kRelaxed:
        for (int d = 1; d <= 4; ++d) relax_finger(d);
        p.thumb_cmc_flexion = around(8, 4, 8);
        p.thumb_cmc_abduction = around(-10, 4, 8);
        p.mcp_flexion[0] = around(12, 4, 8);
        p.pip_flexion[0] = around(12, 4, 8);
        p.wrist_flexion = around(-8, 4, 8);  // slight extension
        break;
      case PosturePreset::kAdducted:
        // Parallel is -spread; 6 degrees more per finger towards the middle one
        // presses the neighbours together at the PIP joints.
        for (int d = 1; d <= 4; ++d) extend_finger(d, around(-kSpread[d] + 6.0 * (d - 2), 0.7, 1.5));
        p.thumb_cmc_flexion = around(0, 3, 6);
        p.thumb_cmc_abduction = around(-22, 3, 6);
        p.mcp_flexion[0] = around(5, 3, 6);
        p.pip_flexion[0] = around(5, 3, 6);
        break;
      case PosturePreset::kPointing:
        extend_finger(1, around(0, 3, 6));
        for (int d = 2; d <= 4; ++d) flex_finger(d);
        // In the plane of the palm, alongside the index (the flexed fingers stand palmar of it).
        p.thumb_cmc_flexion = around(0, 3, 6);
        p.thumb_cmc_abduction = around(-20, 3, 6);
        p.mcp_flexion[0] = around(8, 3, 6);
        p.pip_flexion[0] = around(8, 3, 6);
        break;
      default:  // kPinching: the index curled to meet the thumb, the rest relaxed
        p.mcp_flexion[1] = around(40, 5, 10);
        p.pip_flexion[1] = around(45, 5, 10);
        p.dip_flexion[1] = around(15, 4, 8);
        p.mcp_abduction[1] = around(0, 3, 6);
        for (int d = 2; d <= 4; ++d) relax_finger(d);
        // Starting values: ClosePinch (hand_body.h) moves the thumb's CMC and MCP
        // joints and the index MCP and PIP to put the two tips together.
        p.thumb_cmc_flexion = 30;
        p.thumb_cmc_abduction = 0;
        p.mcp_flexion[0] = around(15, 4, 8);
        p.pip_flexion[0] = around(15, 4, 8);
        break;
    }
    if (preset != PosturePreset::kRelaxed) p.wrist_flexion = around(0, 3, 6);
    p.wrist_deviation = around(0, 3, 6);
  }
  return p;
}

nlohmann::json HandPosture::ToJson() const {
  return {{"mcp_flexion", mcp_flexion},         {"mcp_abduction", mcp_abduction},
          {"pip_flexion", pip_flexion},         {"dip_flexion", dip_flexion},
          {"thumb_cmc_flexion", thumb_cmc_flexion}, {"thumb_cmc_abduction", thumb_cmc_abduction},
          {"wrist_flexion", wrist_flexion},     {"wrist_deviation", wrist_deviation},
          {"units", "degrees"}};
}

HandPosture HandPosture::FromJson(const nlohmann::json& j) {
  HandPosture p;
  try {
    p.mcp_flexion = j.at("mcp_flexion").get<std::array<double, 5>>();
    p.mcp_abduction = j.at("mcp_abduction").get<std::array<double, 5>>();
    p.pip_flexion = j.at("pip_flexion").get<std::array<double, 5>>();
    p.dip_flexion = j.at("dip_flexion").get<std::array<double, 5>>();
    p.thumb_cmc_flexion = j.at("thumb_cmc_flexion").get<double>();
    p.thumb_cmc_abduction = j.at("thumb_cmc_abduction").get<double>();
    p.wrist_flexion = j.at("wrist_flexion").get<double>();
    p.wrist_deviation = j.at("wrist_deviation").get<double>();
  } catch (const nlohmann::json::exception& e) {
    throw InputError(Concat("hand posture: ", e.what()));
  }
  if (p.MaxAbsAngle() > 120 || !std::isfinite(p.MaxAbsAngle()))
    throw InputError(Concat("hand posture: a joint angle of ", p.MaxAbsAngle(), " degrees is not anatomical"));
  return p;
}

double HandPosture::MaxAbsAngle() const {
  double m = std::max({std::abs(thumb_cmc_flexion), std::abs(thumb_cmc_abduction), std::abs(wrist_flexion),
                       std::abs(wrist_deviation)});
  for (int d = 0; d < 5; ++d)
    m = std::max({m, std::abs(mcp_flexion[d]), std::abs(mcp_abduction[d]), std::abs(pip_flexion[d]),
                  std::abs(dip_flexion[d])});
  return m;
}

}  // namespace hs::sim
