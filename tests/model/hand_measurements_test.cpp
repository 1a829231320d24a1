// Hand measurements: exact on shapes with known answers, consistent on simulated hands.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "model/hand_measurements.h"
#include "model/skeleton.h"
#include "sim/subject_generator.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::model {
namespace {

// An open cylinder of radius r along z, n segments around.
TriangleMesh Cylinder(double r, double length, int n) {
  TriangleMesh m;
  m.V.resize(2 * n, 3);
  m.F.resize(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    m.V.row(i) << r * std::cos(a), r * std::sin(a), 0;
    m.V.row(n + i) << r * std::cos(a), r * std::sin(a), length;
    const int j = (i + 1) % n;
    m.F.row(2 * i) << i, j, n + i;
    m.F.row(2 * i + 1) << j, n + j, n + i;
  }
  return m;
}

TEST(HandMeasurements, SectionOfACylinderIsItsCircumference) {
  const TriangleMesh c = Cylinder(8.0, 40.0, 256);
  const double inscribed = 256 * 2 * 8.0 * std::sin(M_PI / 256);  // the polygon's perimeter
  EXPECT_NEAR(SectionCircumference(c, {0, 0, 20}, {0, 0, 1}, {}, 50), inscribed, 1e-9);
  EXPECT_NEAR(SectionCircumference(c, {0, 0, 20}, {0, 0, 1}, {}, 50), 2 * M_PI * 8.0, 0.01);
  // Tilted by 30 degrees: an ellipse (Ramanujan's perimeter), still a hull of the section.
  const double b = 8.0, a = 8.0 / std::cos(M_PI / 6), h = std::pow((a - b) / (a + b), 2);
  const double ellipse = M_PI * (a + b) * (1 + 3 * h / (10 + std::sqrt(4 - 3 * h)));
  EXPECT_NEAR(SectionCircumference(c, {0, 0, 20}, {0, std::sin(M_PI / 6), std::cos(M_PI / 6)}, {}, 50), ellipse, 0.02);
  EXPECT_EQ(SectionCircumference(c, {0, 0, 60}, {0, 0, 1}, {}, 50), 0.0);  // misses
}

TEST(HandMeasurements, TemplateAndSimulatedHandsAreAnthropometric) {
  const HandTemplate& t = sim::testing::SharedTemplate();
  const HandMeasurements m = MeasureHand(t, t.mesh.V);
  // Adult hands (e.g. ANSUR II: hand length 170-210 mm, breadth 75-95 mm incl. the thumb
  // base; our breadth is the metacarpal breadth at the MCP level, a little less).
  EXPECT_GT(m.hand_length_mm, 160);
  EXPECT_LT(m.hand_length_mm, 220);
  EXPECT_GT(m.hand_breadth_mm, 55);
  EXPECT_LT(m.hand_breadth_mm, 100);
  EXPECT_GT(m.wrist_circumference_mm, 120);
  EXPECT_LT(m.wrist_circumference_mm, 200);
  for (int d = 0; d < kNumDigits; ++d) {
    EXPECT_GT(m.digit_circumference_mm[d], 40) << d;
    EXPECT_LT(m.digit_circumference_mm[d], 90) << d;
  }
  EXPECT_GT(m.digit_length_mm[2], m.digit_length_mm[4]);  // middle longer than little

  // A posture changes none of them much: measured on the posed and the standard mesh of
  // one simulated subject (template topology).
  const sim::Subject s = sim::SubjectGenerator(t, {}).Generate(7, 0);
  const HandMeasurements posed = MeasureHand(t, s.posed.V), standard = MeasureHand(t, s.standard.V);
  EXPECT_NEAR(posed.hand_length_mm, standard.hand_length_mm, 1.5);
  for (int d = 0; d < kNumDigits; ++d) {
    EXPECT_NEAR(posed.digit_length_mm[d], standard.digit_length_mm[d], 1.5) << d;
    EXPECT_NEAR(posed.digit_circumference_mm[d], standard.digit_circumference_mm[d], 2.0) << d;
  }
}

TEST(HandMeasurements, WrongTopologyIsAnInputError) {
  const HandTemplate& t = sim::testing::SharedTemplate();
  EXPECT_THROW(MeasureHand(t, Vertices::Zero(10, 3)), InputError);
  HandMeasurementOptions o;
  o.wrist_offset_mm = -1;
  EXPECT_THROW(MeasureHand(t, t.mesh.V, o), InputError);
}

}  // namespace
}  // namespace hs::model
