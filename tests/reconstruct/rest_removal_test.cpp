// Removal of the forearm rest from the dense points, on a synthetic cloud: a
// rounded block under a forearm (a cylinder sinking 1 mm into its top) with a
// hand (an ellipsoid) distal of it, oriented points with stereo-like noise.
#include "reconstruct/rest_removal.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"
#include "tests/input_error_message.h"

namespace hs::reconstruct {
namespace {

struct Labelled {
  PointCloud cloud;
  std::vector<int> label;  // 0 rest, 1 forearm, 2 hand
};

// The rest: x in [-55, 55], y (the arm, -y towards the elbow) in [-160, -110], z in [0, 40], top at z = 0
// facing -z (the rig's down is +z). The forearm: radius 30 along y, its lowest line 1 mm into the top.
RestBox TheRest() { return RestBox{Eigen::Vector3d(0, -135, 20), Eigen::Vector3d(55, 25, 20), 5}; }

Labelled SyntheticScene(bool with_rest, double noise_mm = 0.05) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, noise_mm);
  std::vector<Eigen::Vector3d> P, N;
  Labelled out;
  const RestBox rest = TheRest();
  const Eigen::Vector3d axis_point(0, 0, -29);  // forearm axis at z = -29: lowest line at z = 1
  auto cylinder_sdf = [&](const Eigen::Vector3d& p) { return std::hypot(p.x(), p.z() - axis_point.z()) - 30; };
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& n, int label) {
    // Hidden surfaces are not in a stereo cloud: each object's points inside the other go.
    if (label != 0 && with_rest && rest.SignedDistance(p) < 0) return;
    if (label == 0 && (cylinder_sdf(p) < 0.0 || (std::abs(p.x()) < 12 && p.z() < 3))) return;  // under the arm: unseen
    P.push_back(p + noise(rng) * n);
    N.push_back(n);
    out.label.push_back(label);
  };
  const double h = 0.5;
  if (with_rest) {
    // Sample the rounded box by projecting a fine grid of its bounding box's faces onto its surface.
    const Eigen::Vector3d lo = rest.centre - rest.half_extents, hi = rest.centre + rest.half_extents;
    for (int axis = 0; axis < 3; ++axis)
      for (int side = 0; side < 2; ++side) {
        const int a = (axis + 1) % 3, b = (axis + 2) % 3;
        for (double u = lo[a]; u <= hi[a]; u += h)
          for (double v = lo[b]; v <= hi[b]; v += h) {
            Eigen::Vector3d p;
            p[axis] = side ? hi[axis] : lo[axis];
            p[a] = u, p[b] = v;
            for (int it = 0; it < 4; ++it) p -= rest.SignedDistance(p) * rest.Outward(p);
            add(p, rest.Outward(p), 0);
          }
      }
  }
  // Forearm from y = -200 to -60.
  for (double y = -200; y <= -60; y += h)
    for (double t = 0; t < 2 * M_PI; t += h / 30) {
      const Eigen::Vector3d n(std::cos(t), 0, std::sin(t));
      add(Eigen::Vector3d(30 * n.x(), y, axis_point.z() + 30 * n.z()), n, 1);
    }
  // Hand: an ellipsoid 45 x 100 x 15 mm (half axes) centred at y = 20.
  const Eigen::Vector3d half(45, 100, 15), centre(0, 20, -29);
  for (double th = 0; th < M_PI; th += h / 60)
    for (double ph = 0; ph < 2 * M_PI; ph += h / (60 * std::max(0.05, std::sin(th)))) {
      const Eigen::Vector3d s(std::sin(th) * std::cos(ph), std::cos(th), std::sin(th) * std::sin(ph));
      const Eigen::Vector3d p = centre + s.cwiseProduct(half);
      if (p.y() < -60) continue;
      add(p, s.cwiseQuotient(half).normalized(), 2);
    }
  out.cloud.positions.resize(static_cast<int>(P.size()), 3);
  out.cloud.normals.resize(static_cast<int>(P.size()), 3);
  for (size_t i = 0; i < P.size(); ++i) {
    out.cloud.positions.row(static_cast<int>(i)) = P[i].transpose();
    out.cloud.normals.row(static_cast<int>(i)) = N[i].transpose();
  }
  return out;
}

struct Counts {
  int rest = 0, rest_left = 0, skin = 0, skin_removed = 0, touching = 0, touching_kept = 0;
};

// Which points stayed (kept is `in` in order with the removed ones left out).
Counts Count(const Labelled& in, const PointCloud& kept) {
  Counts c;
  const RestBox rest = TheRest();
  for (int i = 0, k = 0; i < in.cloud.NumPoints(); ++i) {
    const bool stays = k < kept.NumPoints() && kept.positions.row(k) == in.cloud.positions.row(i);
    k += stays;
    if (in.label[i] == 0) {
      ++c.rest;
      c.rest_left += stays;
    } else {
      ++c.skin;
      c.skin_removed += !stays;
      // Skin touching the rest: forearm points within 1 mm of its top.
      if (rest.SignedDistance(in.cloud.positions.row(i).transpose()) < 1.0) {
        ++c.touching;
        c.touching_kept += stays;
      }
    }
  }
  return c;
}

TEST(RestRemoval, FitPlaneAndKnownGeometryRemoveTheRestAndKeepTheSkinTouchingIt) {
  const Labelled scene = SyntheticScene(true);
  RestRemovalOptions known, plane;
  known.method = RestRemovalMethod::kKnown;
  known.known = TheRest();
  plane.method = RestRemovalMethod::kPlane;
  for (const RestRemovalOptions& o : {RestRemovalOptions{}, plane, known}) {
    RestRemovalReport why;
    const PointCloud kept = RemoveHandRest(scene.cloud, o, &why);
    const Counts c = Count(scene, kept);
    std::cout << why.ToJson().dump() << "\nrest " << c.rest << " left " << c.rest_left << "; skin " << c.skin << " removed "
              << c.skin_removed << "; touching " << c.touching << " kept " << c.touching_kept << "\n";
    EXPECT_TRUE(why.found);
    EXPECT_EQ(why.removed, scene.cloud.NumPoints() - kept.NumPoints());
    EXPECT_GT(c.rest, 20000);
    EXPECT_LT(c.rest_left, c.rest / 200) << why.method;     // the rest is gone...
    EXPECT_LT(c.skin_removed, c.skin / 1000) << why.method;  // ...the skin stays...
    EXPECT_GT(c.touching, 100);
    EXPECT_GT(c.touching_kept, 0.9 * c.touching) << why.method;  // ...also where it touches the rest
    EXPECT_TRUE(kept.HasNormals());
    if (o.method == RestRemovalMethod::kPlane) {
      EXPECT_GT(why.top_normal.dot(-Eigen::Vector3d::UnitZ()), std::cos(0.5 * M_PI / 180));
      EXPECT_NEAR(why.top_offset, 0.0, 0.05);  // the top at z = 0: -z . x = 0
    }
    if (o.method == RestRemovalMethod::kFit) {  // the block of the rig's shape, found where it is
      EXPECT_LT((why.box.centre - TheRest().centre).norm(), 0.2) << why.ToJson().dump();
    }
  }
}

TEST(RestRemoval, WithoutARestNothingGoes) {
  const Labelled scene = SyntheticScene(false);
  RestRemovalReport why;
  RestRemovalOptions plane;
  plane.method = RestRemovalMethod::kPlane;
  for (const RestRemovalOptions& o : {RestRemovalOptions{}, plane}) {
    const PointCloud kept = RemoveHandRest(scene.cloud, o, &why);
    EXPECT_FALSE(why.found) << why.ToJson().dump();
    EXPECT_EQ(kept.NumPoints(), scene.cloud.NumPoints());
  }
  RestRemovalOptions off;
  off.method = RestRemovalMethod::kOff;
  EXPECT_EQ(RemoveHandRest(SyntheticScene(true).cloud, off, &why).NumPoints(), SyntheticScene(true).cloud.NumPoints());
  EXPECT_EQ(why.removed, 0);
}

TEST(RestRemoval, MalformedConfigurationNamesTheField) {
  const auto& message = hs::testing::InputErrorMessage;
  RestRemovalOptions o;
  o.method = RestRemovalMethod::kKnown;
  EXPECT_NE(message([&] { o.Check(); }).find("hand_rest.known"), std::string::npos);
  o.known = RestBox{Eigen::Vector3d::Zero(), Eigen::Vector3d(10, -1, 10), 0};
  EXPECT_NE(message([&] { o.Check(); }).find("half_extents_mm"), std::string::npos) << message([&] { o.Check(); });
  o.known = RestBox{Eigen::Vector3d::Zero(), Eigen::Vector3d(10, 10, 10), 12};
  EXPECT_NE(message([&] { o.Check(); }).find("corner_radius_mm"), std::string::npos);
  o = RestRemovalOptions{};
  o.shape_half_extents.y() = 0;
  EXPECT_NE(message([&] { o.Check(); }).find("hand_rest.shape: half_extents_mm"), std::string::npos) << message([&] { o.Check(); });
  o = RestRemovalOptions{};
  o.inlier_mm = 0;
  EXPECT_NE(message([&] { o.Check(); }).find("hand_rest.inlier_mm"), std::string::npos);
  o = RestRemovalOptions{};
  o.down = Eigen::Vector3d::Zero();
  EXPECT_NE(message([&] { o.Check(); }).find("hand_rest.down"), std::string::npos);
  o = RestRemovalOptions{};
  o.down = Eigen::Vector3d::UnitY();
  EXPECT_NE(message([&] { o.Check(); }).find("hand_rest.arm_direction"), std::string::npos);
  EXPECT_NE(message([] { ParseRestRemovalMethod("cylinder"); }).find("hand_rest.method"), std::string::npos);
  // From a file's JSON (the simulator's truth.json "hand_rest").
  const nlohmann::json good = {{"centre_mm", {0, -135, 20}}, {"half_extents_mm", {55, 25, 20}}, {"corner_radius_mm", 5}};
  EXPECT_NEAR(RestBox::FromJson(good, "rest").SignedDistance(Eigen::Vector3d(0, -135, -1)), 1.0, 1e-9);
  nlohmann::json bad = good;
  bad.erase("centre_mm");
  EXPECT_NE(message([&] { RestBox::FromJson(bad, "truth.json: hand_rest"); }).find("truth.json: hand_rest: missing field 'centre_mm'"),
            std::string::npos);
  bad = good;
  bad["half_extents_mm"] = {55, 25};
  EXPECT_NE(message([&] { RestBox::FromJson(bad, "rest"); }).find("'half_extents_mm' must be a list of 3"), std::string::npos);
  bad = good;
  bad["corner_radius_mm"] = "round";
  EXPECT_NE(message([&] { RestBox::FromJson(bad, "rest"); }).find("corner_radius_mm"), std::string::npos);
}

}  // namespace
}  // namespace hs::reconstruct
