#include "register/forearm_knee.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace hs::reg {
namespace {

// A forearm along +y: an elliptic tube (half breadth R across x, half thickness 0.65 R)
// from y = -length to the knee at y = knee, widening 0.3 mm per mm distal of it, up to
// y = 25; then rotated by `tilt` degrees about `about` (z: a deviated wrist's forearm, x: a
// flexed one's).
struct Tube {
  Vertices V, N;
};
Tube MakeForearm(double length, double knee, double widening = 0.3, double tilt = 0,
                 const Eigen::Vector3d& about = Eigen::Vector3d::UnitX()) {
  const double R = 25;
  const int rings = static_cast<int>((25 + length) / 0.25), around = 90;
  Tube t;
  t.V.resize(rings * around, 3);
  t.N.resize(rings * around, 3);
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(tilt * M_PI / 180, about).toRotationMatrix();
  for (int i = 0; i < rings; ++i) {
    const double y = -length + 0.25 * i;
    const double grow = y > knee ? widening * (y - knee) : 0;
    const double a = R + grow, b = 0.65 * R + grow;
    for (int j = 0; j < around; ++j) {
      const double phi = 2 * M_PI * j / around;
      const Eigen::Vector3d p(a * std::cos(phi), y, b * std::sin(phi));
      // Normal of the surface x^2/a^2 + z^2/b^2 = 1 with a, b growing along y.
      Eigen::Vector3d n(std::cos(phi) / a, y > knee ? -widening * (std::pow(std::cos(phi), 2) / a + std::pow(std::sin(phi), 2) / b) : 0,
                        std::sin(phi) / b);
      t.V.row(i * around + j) = (rot * p).transpose();
      t.N.row(i * around + j) = (rot * n.normalized()).transpose();
    }
  }
  return t;
}

// Breadth and each edge rise by 1 mm (0.5 mm) 1/0.6 mm distal of the geometric knee.
constexpr double kRise = 1.0 / 0.6;

TEST(ForearmKnee, FindsWhereTheForearmWidens) {
  const Tube t = MakeForearm(40, -3);
  const auto k = FindForearmKnee(t.V, t.N, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitX());
  ASSERT_TRUE(k);
  EXPECT_NEAR(k->position, -3 + kRise, 0.6);  // the slice's distal edge holds its extreme: up to a slice early
  EXPECT_NEAR(k->reference_breadth, 50, 0.05);
  EXPECT_NEAR(k->forearm_length, 40 - 3 + kRise, 0.7);
  EXPECT_GT(k->axis.dot(Eigen::Vector3d::UnitY()), std::cos(0.2 * M_PI / 180));
}

TEST(ForearmKnee, MeasuresAlongATiltedForearmsOwnAxis) {
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY(), x = Eigen::Vector3d::UnitX(), o = Eigen::Vector3d::Zero();
  const Tube straight = MakeForearm(40, -3), flexed = MakeForearm(40, -3, 0.3, 15), deviated = MakeForearm(40, -3, 0.3, 6, Eigen::Vector3d::UnitZ());
  const auto a = FindForearmKnee(straight.V, straight.N, o, y, x);
  ASSERT_TRUE(a);
  // The hand's axis stays y while the forearm turns: the knee along the forearm.
  const auto b = FindForearmKnee(flexed.V, flexed.N, o, y, x);
  ASSERT_TRUE(b);
  EXPECT_GT(b->axis.dot(Eigen::AngleAxisd(15 * M_PI / 180, x) * y), std::cos(0.5 * M_PI / 180));
  EXPECT_NEAR(std::abs(b->flexion_deg), 15, 0.5);
  EXPECT_NEAR(b->deviation_deg, 0, 0.5);
  EXPECT_NEAR(b->position, a->position, 0.3);
  const auto c = FindForearmKnee(deviated.V, deviated.N, o, y, x);
  ASSERT_TRUE(c);
  EXPECT_NEAR(std::abs(c->deviation_deg), 6, 0.5);
  EXPECT_NEAR(c->position, a->position, 0.3);
  // Along the hand's axis (no forearm vertices for the axis) the oblique slices of the
  // deviated forearm miss it.
  ForearmKneeOptions hand_axis;
  hand_axis.forearm_axis_end_mm = 1000;
  const auto d = FindForearmKnee(deviated.V, deviated.N, o, y, x, hand_axis);
  EXPECT_TRUE(!d || std::abs(d->position - a->position) > 1.0) << d->position << " vs " << a->position;
}

TEST(ForearmKnee, NotTrustedBeyondTheDeviationAndFlexionLimits) {
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY(), x = Eigen::Vector3d::UnitX(), o = Eigen::Vector3d::Zero();
  const Tube deviated = MakeForearm(40, -3, 0.3, 12, Eigen::Vector3d::UnitZ()), flexed = MakeForearm(40, -3, 0.3, 25);
  EXPECT_FALSE(FindForearmKnee(deviated.V, deviated.N, o, y, x));
  EXPECT_FALSE(FindForearmKnee(flexed.V, flexed.N, o, y, x));
  ForearmKneeOptions wider;
  wider.max_deviation_deg = 15;
  wider.max_flexion_deg = 30;
  EXPECT_TRUE(FindForearmKnee(deviated.V, deviated.N, o, y, x, wider));
  EXPECT_TRUE(FindForearmKnee(flexed.V, flexed.N, o, y, x, wider));
}

TEST(ForearmKnee, NoKneeWithoutEnoughForearmOrWidening) {
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY(), x = Eigen::Vector3d::UnitX(), o = Eigen::Vector3d::Zero();
  const Tube stub = MakeForearm(8, -3);  // 5 mm of forearm before the knee: less than the reference
  EXPECT_FALSE(FindForearmKnee(stub.V, stub.N, o, y, x));
  const Tube tube = MakeForearm(40, -3, 0.0);  // no palm
  EXPECT_FALSE(FindForearmKnee(tube.V, tube.N, o, y, x));
  EXPECT_FALSE(FindForearmKnee(Vertices(0, 3), Vertices(0, 3), o, y, x));
}

TEST(ForearmKnee, BadInputIsNamed) {
  const Tube t = MakeForearm(40, -3);
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY(), x = Eigen::Vector3d::UnitX(), o = Eigen::Vector3d::Zero();
  ForearmKneeOptions bad;
  bad.rise_mm = 0;
  EXPECT_THROW(FindForearmKnee(t.V, t.N, o, y, x, bad), InputError);
  bad = {};
  bad.max_deviation_deg = -1;
  EXPECT_THROW(FindForearmKnee(t.V, t.N, o, y, x, bad), InputError);
  EXPECT_ANY_THROW(FindForearmKnee(t.V, t.N.topRows(10), o, y, x));
}

}  // namespace
}  // namespace hs::reg
