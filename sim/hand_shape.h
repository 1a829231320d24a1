#pragma once
// Shape parameters of a synthetic right hand and the population they are drawn from.
//
// The population is a sex-specific multivariate normal over classic hand
// measures (Pheasant & Haslegrave, "Bodyspace", 3rd ed. 2006, British adults
// 19-65; wrist and finger breadths after the US Army ANSUR survey, Gordon et al.
// 1989), with correlations from two latent factors (overall size, breadth) plus
// a measure-specific residual. Values and loadings: docs/SIMULATOR.md.
#include <array>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

namespace hs::sim {

enum class Sex { kMale, kFemale };

// One subject's measures, millimetres. Digits: 0 thumb, 1 index, 2 middle, 3 ring, 4 little.
struct HandShape {
  Sex sex = Sex::kMale;
  double hand_length = 0;     // wrist crease to the tip of the middle finger
  double palm_length = 0;     // wrist crease to the proximal crease of the middle finger
  double hand_breadth = 0;    // across the metacarpal heads, index to little
  double hand_thickness = 0;  // dorsal-palmar at the metacarpal heads
  double wrist_breadth = 0;   // across the styloid processes
  std::array<double, 5> digit_length{};  // palmar crease to tip (thumb: its crease to tip)
  std::array<double, 5> digit_breadth{};  // at the proximal interphalangeal joint (thumb: IP)
  double thumb_base_offset = 0;  // extra radial offset of the thumb's CMC joint, mm (+ = wider thumb span)
  double thumb_base_angle = 0;   // extra opening of the thumb metacarpal, degrees

  nlohmann::json ToJson() const;
  static HandShape FromJson(const nlohmann::json& j);
};

// A measure of the population model: its name and per-sex mean and SD.
struct MeasureStats {
  std::string name;
  double male_mean, male_sd, female_mean, female_sd;
  double size_loading, breadth_loading;  // correlation with the two latent factors
};
const std::array<MeasureStats, 16>& PopulationMeasures();

struct PopulationOptions {
  // The paper's data set: 47 male and 12 female subjects.
  double female_fraction = 12.0 / 59.0;
  void Check() const;
};

class HandPopulation {
 public:
  explicit HandPopulation(PopulationOptions options = {});
  HandShape Sample(std::mt19937_64& rng) const;
  HandShape Sample(std::mt19937_64& rng, Sex sex) const;
  // The mean hand of the sex mix (used for the template).
  HandShape Mean() const;

 private:
  PopulationOptions options_;
};

// The shape scaled by `factor`: every length, breadth and offset (angles unchanged).
HandShape ScaledShape(HandShape shape, double factor);

// Measures of a shape as a vector in PopulationMeasures() order.
std::array<double, 16> MeasureVector(const HandShape& shape);

}  // namespace hs::sim
