// The postures a clinic sees (relaxed, adducted, pointing, pinching): their
// angle ranges, closed meshes, and the contacts between digits.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/skeleton.h"
#include "sim/subject_generator.h"
#include "sim_test_fixture.h"

namespace hs::sim {
namespace {

using testing::SharedTemplate;
using P = PosturePreset;

const std::vector<PosturePreset> kClinicPresets = {P::kRelaxed, P::kAdducted, P::kPointing, P::kPinching};
constexpr std::array<double, 5> kSpread = HandBody::kSpreadDegrees;

TEST(PostureTest, PresetNamesRoundTrip) {
  EXPECT_EQ(AllPosturePresets().size(), 6u);
  for (PosturePreset p : AllPosturePresets()) EXPECT_EQ(ParsePosturePreset(ToString(p)), p);
  EXPECT_THROW(ParsePosturePreset("claw"), InputError);
  EXPECT_FALSE(AllowsContact(P::kStandard));
  EXPECT_FALSE(AllowsContact(P::kWide));
  for (PosturePreset p : kClinicPresets) EXPECT_TRUE(AllowsContact(p));
}

// The ranges of docs/SIMULATOR.md ("Postures").
TEST(PostureTest, SampledAnglesStayInTheirDocumentedRanges) {
  for (PosturePreset preset : kClinicPresets) {
    std::mt19937_64 rng(5);
    std::array<double, 5> mean_mcp{};
    const int n = 300;
    for (int i = 0; i < n; ++i) {
      const HandPosture p = SamplePosture(preset, rng);
      const std::string what = ToString(preset) + " sample " + std::to_string(i);
      for (int d = 1; d <= 4; ++d) {
        mean_mcp[d] += p.mcp_flexion[d] / n;
        const bool flexed = preset == P::kPointing && d > 1;
        const bool relaxed = preset == P::kRelaxed || (preset == P::kPinching && d > 1);
        if (flexed) {
          EXPECT_GE(p.mcp_flexion[d], 80) << what;
          EXPECT_LE(p.mcp_flexion[d], 96) << what;
          EXPECT_GE(p.pip_flexion[d], 84) << what;
          EXPECT_LE(p.pip_flexion[d], 100) << what;
          EXPECT_GE(p.dip_flexion[d], 25) << what;
          EXPECT_LE(p.dip_flexion[d], 55) << what;
          EXPECT_NEAR(p.mcp_abduction[d], -kSpread[d], 2.5) << what;
        } else if (relaxed) {
          EXPECT_NEAR(p.mcp_flexion[d], 13 + 7 * d, 10) << what;
          EXPECT_NEAR(p.pip_flexion[d], 18 + 7 * d, 10) << what;
          EXPECT_NEAR(p.dip_flexion[d], 6 + 2.5 * d, 6) << what;
          EXPECT_NEAR(p.mcp_abduction[d], -0.5 * kSpread[d], 5) << what;
        } else if (preset == P::kPinching) {  // the index
          EXPECT_NEAR(p.mcp_flexion[d], 40, 10) << what;
          EXPECT_NEAR(p.pip_flexion[d], 45, 10) << what;
        } else {  // extended: adducted, or the pointing index
          EXPECT_NEAR(p.mcp_flexion[d], 2, 6) << what;
          EXPECT_NEAR(p.pip_flexion[d], 3, 6) << what;
          if (preset == P::kAdducted) EXPECT_NEAR(p.mcp_abduction[d], -kSpread[d] + 6 * (d - 2), 1.5) << what;
        }
      }
      if (preset == P::kAdducted) EXPECT_NEAR(p.thumb_cmc_abduction, -22, 6) << what;
      EXPECT_LE(std::abs(p.wrist_deviation), 6) << what;
    }
    if (preset == P::kRelaxed)  // the cascade: more flexion towards the little finger
      for (int d = 1; d < 4; ++d) EXPECT_GT(mean_mcp[d + 1], mean_mcp[d] + 5);
  }
}

// Standard and wide postures (contact-free by resampling) and the template get
// the plain union: no contacts, so their meshes are what they always were.
TEST(PostureTest, ContactFreePosturesHaveNoContacts) {
  const HandShape mean = HandPopulation().Mean();
  EXPECT_EQ(HandBody(mean, HandPosture{}).NumContacts(), 0);
  for (PosturePreset preset : {P::kStandard, P::kWide}) {
    SubjectOptions o;
    o.preset = preset;
    o.write_scan = false;
    const Subject s = SubjectGenerator(SharedTemplate(), o).Generate(3, 1);
    EXPECT_EQ(HandBody(s.shape, s.posture).NumContacts(), 0) << ToString(preset);
  }
}

// One subject per clinic preset, with a clean scan, shared by the tests below.
const Subject& ClinicSubject(PosturePreset preset) {
  static std::map<PosturePreset, Subject> cache;
  auto it = cache.find(preset);
  if (it == cache.end()) {
    SubjectOptions o;
    o.preset = preset;
    o.artefacts = ScanArtefactOptions::None();
    it = cache.emplace(preset, SubjectGenerator(SharedTemplate(), o).Generate(7, 0)).first;
  }
  return it->second;
}

Vertices InHandFrame(const Subject& s, const Vertices& V) { return Transform(s.world_from_hand.Inverse(), V); }

// The faces of `mesh` whose corners all carry one of `parts` (vertices kept).
TriangleMesh PartSurface(const TriangleMesh& mesh, const Vertices& V, std::vector<int> parts) {
  TriangleMesh sub;
  sub.V = V;
  std::vector<Eigen::Vector3i> faces;
  auto in = [&](int v) { return std::find(parts.begin(), parts.end(), mesh.labels[v]) != parts.end(); };
  for (int f = 0; f < mesh.NumFaces(); ++f)
    if (in(mesh.F(f, 0)) && in(mesh.F(f, 1)) && in(mesh.F(f, 2))) faces.push_back(mesh.F.row(f).transpose());
  sub.F.resize(faces.size(), 3);
  for (size_t f = 0; f < faces.size(); ++f) sub.F.row(f) = faces[f].transpose();
  return sub;
}

std::vector<int> PartVertices(const TriangleMesh& mesh, std::vector<int> parts) {
  std::vector<int> v;
  for (int i = 0; i < mesh.NumVertices(); ++i)
    if (std::find(parts.begin(), parts.end(), mesh.labels[i]) != parts.end()) v.push_back(i);
  return v;
}

TEST(PostureTest, ClinicPosturesGiveClosedMeshesAndTrackTheJoints) {
  const model::HandTemplate& t = SharedTemplate();
  for (PosturePreset preset : kClinicPresets) {
    const Subject& s = ClinicSubject(preset);
    const std::string name = ToString(preset);
    const HandBody body(s.shape, s.posture);
    // The template-topology truth is closed and outward; the scan-like mesh is a
    // closed manifold (of higher genus where digits touch in a ring).
    EXPECT_TRUE(IsWatertight(s.posed)) << name;
    EXPECT_GT(SignedVolume(s.posed), 0) << name;
    const MeshTopologyReport scan = AnalyzeTopology(s.scan);
    EXPECT_TRUE(scan.watertight) << name;
    EXPECT_EQ(scan.num_components, 1) << name;
    // Face normals agree with the implicit surface's nearly everywhere.
    const Vertices V = InHandFrame(s, s.posed.V);
    // The skin hidden on a contact surface (vertices inside the solid by about
    // kContactOverlap, two coincident sheets) is not counted.
    int folded = 0, hidden = 0;
    for (int f = 0; f < s.posed.NumFaces(); ++f) {
      const Eigen::Vector3d a = V.row(s.posed.F(f, 0)), b = V.row(s.posed.F(f, 1)), c = V.row(s.posed.F(f, 2));
      const Eigen::Vector3d centroid = (a + b + c) / 3;
      if (body.Field(a) < -0.02 && body.Field(b) < -0.02 && body.Field(c) < -0.02) {
        ++hidden;
      } else if ((b - a).cross(c - a).dot(body.Gradient(centroid)) <= 0) {
        ++folded;
      }
    }
    const double folded_fraction = folded / double(s.posed.NumFaces() - hidden);
    // The template's digit joints stay on the simulator's centres of rotation.
    const model::KeyPoints K = model::EstimateKeyPoints(t, s.posed.V);
    double joint_gap = 0;
    int count = 0;
    for (int j = 0; j < model::kNumJoints; ++j) {
      if (model::JointPartPair(j)[0] < 0) continue;
      joint_gap += (K.row(j) - s.anatomical_joints.row(j)).norm();
      ++count;
    }
    joint_gap /= count;
    std::printf("%-9s contacts %2d, scan genus %d, hidden faces %d, folded faces %.4f, digit joints %.2f mm from the centres\n",
                name.c_str(), body.NumContacts(), scan.genus, hidden, folded_fraction, joint_gap);
    // The 90-degree flexor creases of `pointing` fold most (measured 0.032).
    EXPECT_LT(folded_fraction, 0.04) << name;
    EXPECT_LT(joint_gap, 0.6) << name;
    if (preset != P::kRelaxed) EXPECT_GT(body.NumContacts(), 0) << name;
  }
}

// Adducted fingers touch their neighbours over a patch, the skins meeting (gap
// under 0.3 mm), and a crease stays between them on the back of the hand: the
// surface leaves the solid well below the fingers' dorsal surface, not a filled web.
TEST(PostureTest, AdductedFingersTouchWithACreaseBetween) {
  const Subject& s = ClinicSubject(P::kAdducted);
  const HandBody body(s.shape, s.posture);
  const Vertices V = InHandFrame(s, s.posed.V);
  const auto J = body.AnatomicalJoints();
  for (int d = 1; d < 4; ++d) {
    const int a_first = model::kIndexProximal + 3 * (d - 1), b_first = a_first + 3;
    const SurfaceQuery neighbour(PartSurface(s.posed, V, {b_first, b_first + 1}));
    const std::vector<int> own = PartVertices(s.posed, {a_first, a_first + 1});
    const Eigen::VectorXd gaps = neighbour.Distances(V(own, Eigen::all));
    const int touching = (gaps.array() < 0.3).count();
    // The crease on the dorsal side above the middle of the two PIP joints.
    const int pip = model::kIndexPip + 3 * (d - 1);
    const Eigen::Vector3d m = 0.5 * (J.row(pip) + J.row(pip + 3)).transpose();
    const Eigen::Vector3d dorsal = -(body.segment(FingerSegment(d, 1)).axes.col(1) +
                                     body.segment(FingerSegment(d + 1, 1)).axes.col(1)).normalized();
    const double thickness = 0.86 * body.segment(FingerSegment(d, 1)).radius0;  // dorsal half-depth at the PIP
    double open = 0;
    while (open < 2 * thickness && body.Field(m + open * dorsal) < 0) open += 0.05;
    std::printf("fingers %d-%d: %d vertices within 0.3 mm of the neighbour (closest %.3f mm); crease opens %.2f mm "
                "above the PIP midline, %.2f mm below the dorsal surface\n",
                d, d + 1, touching, gaps.minCoeff(), open, thickness - open);
    EXPECT_LT(body.Field(m), 0) << "fingers " << d << "-" << d + 1 << " do not touch at the PIP";
    EXPECT_GE(touching, 20) << "fingers " << d << "-" << d + 1;
    EXPECT_GT(thickness - open, 0.4 * thickness) << "filled web between fingers " << d << "-" << d + 1;
  }
}

TEST(PostureTest, PinchingThumbTipMeetsTheIndexTip) {
  const Subject& s = ClinicSubject(P::kPinching);
  const Vertices V = InHandFrame(s, s.posed.V);
  const SurfaceQuery index_tip(PartSurface(s.posed, V, {model::kIndexDistal}));
  const std::vector<int> thumb_tip = PartVertices(s.posed, {model::kThumbDistal});
  const double gap = index_tip.Distances(V(thumb_tip, Eigen::all)).minCoeff();
  const auto J = HandBody(s.shape, s.posture).AnatomicalJoints();
  const double apices = (J.row(model::kNumJoints) - J.row(model::kNumJoints + 1)).norm();
  std::printf("pinching: thumb pad %.3f mm from the index pad, tip apices %.1f mm apart\n", gap, apices);
  EXPECT_LT(gap, 1.0);
  EXPECT_LT(apices, 25.0);
}

TEST(PostureTest, ClinicSubjectsAreDeterministicPerSeed) {
  SubjectOptions o;
  o.preset = P::kPinching;
  o.write_scan = false;
  const SubjectGenerator generator(SharedTemplate(), o);
  const Subject a = generator.Generate(7, 0), b = generator.Generate(7, 0);
  EXPECT_EQ(a.posture.ToJson(), b.posture.ToJson());
  EXPECT_EQ((a.posed.V - b.posed.V).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((a.posed.V - ClinicSubject(P::kPinching).posed.V).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_NE(generator.Generate(8, 0).posture.ToJson(), a.posture.ToJson());
}

TEST(PostureTest, HandLengthScalesTheSubject) {
  for (double length : {120.0, 230.0}) {
    SubjectOptions o;
    o.preset = P::kRelaxed;
    o.write_scan = false;
    o.hand_length = length;
    const Subject s = SubjectGenerator(SharedTemplate(), o).Generate(2, 0);
    EXPECT_NEAR(s.shape.hand_length, length, 1e-9);
    EXPECT_NEAR(s.shape.palm_length + s.shape.digit_length[2], length, 1e-6);
    EXPECT_TRUE(IsWatertight(s.posed));
  }
  SubjectOptions bad;
  bad.hand_length = 50;
  EXPECT_THROW(SubjectGenerator(SharedTemplate(), bad), std::exception);
}

}  // namespace
}  // namespace hs::sim

