#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "sim/hand_posture.h"
#include "sim/hand_shape.h"

namespace hs::sim {
namespace {

struct Moments {
  double mean = 0, sd = 0;
};

Moments Measure(const std::vector<std::array<double, 16>>& samples, int k) {
  Moments m;
  for (const auto& s : samples) m.mean += s[k];
  m.mean /= samples.size();
  for (const auto& s : samples) m.sd += (s[k] - m.mean) * (s[k] - m.mean);
  m.sd = std::sqrt(m.sd / (samples.size() - 1));
  return m;
}

double Correlation(const std::vector<std::array<double, 16>>& samples, int a, int b) {
  const Moments ma = Measure(samples, a), mb = Measure(samples, b);
  double c = 0;
  for (const auto& s : samples) c += (s[a] - ma.mean) * (s[b] - mb.mean);
  return c / ((samples.size() - 1) * ma.sd * mb.sd);
}

// Sampled measures match the published statistics within sampling error, per sex.
TEST(PopulationTest, SampledMeasuresMatchStatedStatistics) {
  const HandPopulation population;
  const auto& measures = PopulationMeasures();
  for (Sex sex : {Sex::kMale, Sex::kFemale}) {
    std::mt19937_64 rng(sex == Sex::kMale ? 11 : 12);
    const int n = 4000;
    std::vector<std::array<double, 16>> samples;
    for (int i = 0; i < n; ++i) samples.push_back(MeasureVector(population.Sample(rng, sex)));
    for (size_t k = 1; k < measures.size(); ++k) {  // hand length (k = 0) is derived, checked below
      const double mean = sex == Sex::kMale ? measures[k].male_mean : measures[k].female_mean;
      const double sd = sex == Sex::kMale ? measures[k].male_sd : measures[k].female_sd;
      const Moments m = Measure(samples, k);
      EXPECT_NEAR(m.mean, mean, 4 * sd / std::sqrt(n)) << measures[k].name;
      EXPECT_NEAR(m.sd, sd, 4 * sd / std::sqrt(2.0 * n)) << measures[k].name;
    }
    // Hand length is palm length plus middle finger length, within 2 mm of the published mean.
    const double published = sex == Sex::kMale ? measures[0].male_mean : measures[0].female_mean;
    EXPECT_NEAR(Measure(samples, 0).mean, published, 2.5);
    // Correlations follow the two-factor model: lengths with lengths strongly, lengths with breadths moderately.
    const double r_len = Correlation(samples, 6, 8);  // index vs ring length
    EXPECT_NEAR(r_len, measures[6].size_loading * measures[8].size_loading, 0.06);
    const double r_lb = Correlation(samples, 1, 2);  // palm length vs hand breadth
    EXPECT_NEAR(r_lb, measures[1].size_loading * measures[2].size_loading +
                          measures[1].breadth_loading * measures[2].breadth_loading, 0.06);
  }
}

TEST(PopulationTest, SexMixFollowsTheOption) {
  PopulationOptions options;
  options.female_fraction = 12.0 / 59.0;
  const HandPopulation population(options);
  std::mt19937_64 rng(5);
  int female = 0;
  const int n = 5000;
  for (int i = 0; i < n; ++i) female += population.Sample(rng).sex == Sex::kFemale;
  EXPECT_NEAR(female / double(n), 12.0 / 59.0, 0.02);
}

TEST(PopulationTest, ShapeJsonRoundTripAndErrors) {
  std::mt19937_64 rng(7);
  const HandShape s = HandPopulation().Sample(rng);
  const HandShape back = HandShape::FromJson(s.ToJson());
  EXPECT_EQ(MeasureVector(back), MeasureVector(s));
  nlohmann::json broken = s.ToJson();
  broken.erase("palm_length");
  EXPECT_THROW(HandShape::FromJson(broken), InputError);
  broken = s.ToJson();
  broken["sex"] = "other";
  EXPECT_THROW(HandShape::FromJson(broken), InputError);
}

TEST(PostureTest, PresetsStayInTheirRanges) {
  std::mt19937_64 rng(3);
  double standard_max = 0, wide_max = 0;
  for (int i = 0; i < 500; ++i) {
    standard_max = std::max(standard_max, SamplePosture(PosturePreset::kStandard, rng).MaxAbsAngle());
    wide_max = std::max(wide_max, SamplePosture(PosturePreset::kWide, rng).MaxAbsAngle());
  }
  EXPECT_LE(standard_max, 20.0);
  EXPECT_GT(wide_max, 50.0);
  EXPECT_LE(wide_max, 60.0);
  EXPECT_THROW(ParsePosturePreset("claw"), InputError);
  const HandPosture p = SamplePosture(PosturePreset::kWide, rng);
  EXPECT_DOUBLE_EQ(HandPosture::FromJson(p.ToJson()).MaxAbsAngle(), p.MaxAbsAngle());
  nlohmann::json bad = p.ToJson();
  bad["wrist_flexion"] = 400;
  EXPECT_THROW(HandPosture::FromJson(bad), InputError);
}

}  // namespace
}  // namespace hs::sim
