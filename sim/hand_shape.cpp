#include "sim/hand_shape.h"

#include <cmath>

#include "core/error.h"

namespace hs::sim {

// Order: hand length, palm length, breadth, thickness, wrist breadth, 5 digit
// lengths, 5 digit breadths, thumb base offset. Loadings give within-sex
// correlations of about 0.5 between lengths and breadths and about 0.8 among
// lengths, as reported for hand dimensions (e.g. Kwon et al. 2009; Jee & Yun 2016).
const std::array<MeasureStats, 16>& PopulationMeasures() {
  static const std::array<MeasureStats, 16> measures = {{
      {"hand_length", 189, 10, 174, 9, 0.95, 0.00},
      {"palm_length", 107, 6, 97, 5, 0.85, 0.05},
      {"hand_breadth", 87, 5, 76, 4, 0.50, 0.70},
      {"hand_thickness", 33, 2, 28, 2, 0.40, 0.60},
      {"wrist_breadth", 58, 3, 51, 3, 0.45, 0.60},
      {"thumb_length", 51, 4, 47, 4, 0.75, 0.05},
      {"index_length", 72, 4, 67, 4, 0.85, 0.00},
      {"middle_length", 80, 5, 75, 4, 0.88, 0.00},
      {"ring_length", 75, 4, 70, 4, 0.85, 0.00},
      {"little_length", 60, 4, 56, 4, 0.80, 0.00},
      {"thumb_breadth", 23, 2, 20, 2, 0.35, 0.65},
      {"index_breadth", 21, 1.2, 18.5, 1.1, 0.35, 0.70},
      {"middle_breadth", 21, 1.2, 18.5, 1.1, 0.35, 0.70},
      {"ring_breadth", 20, 1.2, 17.5, 1.1, 0.35, 0.70},
      {"little_breadth", 18, 1.1, 16, 1.0, 0.35, 0.65},
      {"thumb_base_offset", 0, 3, 0, 3, 0.00, 0.30},
  }};
  return measures;
}

void PopulationOptions::Check() const {
  HS_CHECK(female_fraction >= 0 && female_fraction <= 1, "female_fraction ", female_fraction);
}

HandPopulation::HandPopulation(PopulationOptions options) : options_(options) { options_.Check(); }

namespace {

HandShape FromMeasures(const std::array<double, 16>& m, Sex sex) {
  HandShape s;
  s.sex = sex;
  s.hand_length = m[0];
  s.palm_length = m[1];
  s.hand_breadth = m[2];
  s.hand_thickness = m[3];
  s.wrist_breadth = m[4];
  for (int d = 0; d < 5; ++d) {
    s.digit_length[d] = m[5 + d];
    s.digit_breadth[d] = m[10 + d];
  }
  s.thumb_base_offset = m[15];
  s.thumb_base_angle = 0.6 * m[15];
  return s;
}

}  // namespace

HandShape HandPopulation::Sample(std::mt19937_64& rng) const {
  std::bernoulli_distribution female(options_.female_fraction);
  return Sample(rng, female(rng) ? Sex::kFemale : Sex::kMale);
}

HandShape HandPopulation::Sample(std::mt19937_64& rng, Sex sex) const {
  std::normal_distribution<double> normal(0.0, 1.0);
  const double size = normal(rng);
  const double breadth = normal(rng);
  std::array<double, 16> m{};
  const auto& measures = PopulationMeasures();
  for (size_t i = 0; i < measures.size(); ++i) {
    const MeasureStats& s = measures[i];
    const double a = s.size_loading, b = s.breadth_loading;
    const double z = a * size + b * breadth + std::sqrt(std::max(0.0, 1.0 - a * a - b * b)) * normal(rng);
    const bool male = sex == Sex::kMale;
    m[i] = (male ? s.male_mean : s.female_mean) + z * (male ? s.male_sd : s.female_sd);
  }
  // Middle finger length and palm length are parts of hand length; keep the three consistent
  // by deriving hand length from its parts (their sum matches the published means within 2 mm).
  m[0] = m[1] + m[7];
  return FromMeasures(m, sex);
}

HandShape HandPopulation::Mean() const {
  const double f = options_.female_fraction;
  std::array<double, 16> m{};
  const auto& measures = PopulationMeasures();
  for (size_t i = 0; i < measures.size(); ++i) m[i] = (1 - f) * measures[i].male_mean + f * measures[i].female_mean;
  m[0] = m[1] + m[7];
  return FromMeasures(m, f > 0.5 ? Sex::kFemale : Sex::kMale);
}

HandShape ScaledShape(HandShape s, double factor) {
  HS_CHECK(factor > 0 && std::isfinite(factor), "scale factor ", factor);
  for (double* v : {&s.hand_length, &s.palm_length, &s.hand_breadth, &s.hand_thickness, &s.wrist_breadth,
                    &s.thumb_base_offset})
    *v *= factor;
  for (int d = 0; d < 5; ++d) {
    s.digit_length[d] *= factor;
    s.digit_breadth[d] *= factor;
  }
  return s;
}

std::array<double, 16> MeasureVector(const HandShape& s) {
  std::array<double, 16> m{};
  m[0] = s.hand_length;
  m[1] = s.palm_length;
  m[2] = s.hand_breadth;
  m[3] = s.hand_thickness;
  m[4] = s.wrist_breadth;
  for (int d = 0; d < 5; ++d) {
    m[5 + d] = s.digit_length[d];
    m[10 + d] = s.digit_breadth[d];
  }
  m[15] = s.thumb_base_offset;
  return m;
}

nlohmann::json HandShape::ToJson() const {
  nlohmann::json j;
  j["sex"] = sex == Sex::kMale ? "male" : "female";
  const auto m = MeasureVector(*this);
  const auto& measures = PopulationMeasures();
  for (size_t i = 0; i < m.size(); ++i) j[measures[i].name] = m[i];
  j["thumb_base_angle"] = thumb_base_angle;
  return j;
}

HandShape HandShape::FromJson(const nlohmann::json& j) {
  std::array<double, 16> m{};
  const auto& measures = PopulationMeasures();
  for (size_t i = 0; i < m.size(); ++i) {
    if (!j.contains(measures[i].name) || !j[measures[i].name].is_number())
      throw InputError(Concat("hand shape: missing or non-numeric field '", measures[i].name, "'"));
    m[i] = j[measures[i].name].get<double>();
    if (!std::isfinite(m[i])) throw InputError(Concat("hand shape: field '", measures[i].name, "' is not finite"));
  }
  const std::string sex = j.value("sex", "male");
  if (sex != "male" && sex != "female") throw InputError(Concat("hand shape: sex must be male or female, got ", sex));
  HandShape s = FromMeasures(m, sex == "male" ? Sex::kMale : Sex::kFemale);
  s.hand_length = m[0];
  s.thumb_base_angle = j.value("thumb_base_angle", s.thumb_base_angle);
  return s;
}

}  // namespace hs::sim
