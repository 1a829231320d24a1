#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "model/skeleton.h"
#include "sim/subject_generator.h"
#include "sim_test_fixture.h"

namespace hs::sim {
namespace {

using testing::SharedTemplate;

double MeanVertexDistanceAfterRigidAlignment(const Vertices& a, const Vertices& b) {
  return VertexErrors(Transform(FitRigid(a, b), a), b).mean();
}

const SubjectGenerator& StandardGenerator() {
  static const SubjectGenerator g(SharedTemplate(), SubjectOptions{});
  return g;
}

TEST(SubjectTest, TemplateTopologyMeshesHaveTheTemplatesTopology) {
  const Subject s = StandardGenerator().Generate(1, 0);
  const model::HandTemplate& t = SharedTemplate();
  ASSERT_EQ(s.posed.NumVertices(), t.mesh.NumVertices());
  ASSERT_EQ(s.standard.NumVertices(), t.mesh.NumVertices());
  EXPECT_TRUE((s.posed.F.array() == t.mesh.F.array()).all());
  EXPECT_TRUE(IsWatertight(s.posed));
  EXPECT_TRUE(IsWatertight(s.standard));
  EXPECT_GT(SignedVolume(s.posed), 0);
  // The vertices lie on the subject's implicit surface.
  const HandBody standard_body(s.shape, HandPosture{});
  double worst = 0;
  for (int v = 0; v < s.standard.NumVertices(); v += 7)
    worst = std::max(worst, std::abs(standard_body.Field(s.standard.V.row(v).transpose())));
  EXPECT_LT(worst, 0.01);
}

// The template-topology mesh and the independently extracted scan describe the same surface.
TEST(SubjectTest, CleanScanMatchesTheGroundTruthSurface) {
  SubjectOptions options;
  options.artefacts = ScanArtefactOptions::None();
  options.preset = PosturePreset::kWide;
  const SubjectGenerator generator(SharedTemplate(), options);
  const Subject s = generator.Generate(3, 2);
  const MeshTopologyReport topo = AnalyzeTopology(s.scan);
  EXPECT_TRUE(topo.watertight);
  EXPECT_EQ(topo.genus, 0);
  // Ground-truth hand to scan: every template vertex off the wrist cap (the scan
  // goes on into the forearm there) lies on the scanned surface.
  const SurfaceQuery scan(s.scan);
  const Vertices in_body_frame = Transform(s.world_from_hand.Inverse(), s.posed.V);
  std::vector<int> off_cap;
  for (int v = 0; v < s.posed.NumVertices(); ++v)
    if (in_body_frame(v, 1) > 3.0) off_cap.push_back(v);
  const DistanceStats gt_to_scan = Summarize(scan.Distances(s.posed.V(off_cap, Eigen::all)));
  EXPECT_LT(gt_to_scan.mean, 0.05);
  EXPECT_LT(gt_to_scan.p95, 0.15);
  // The scan is an isosurface on a 1.1 mm grid: in the tight creases between
  // fingers its chords cut corners by up to a grid step.
  EXPECT_LT(gt_to_scan.max, options.artefacts.grid_spacing);
  // The scan shares no topology with the template.
  EXPECT_NE(s.scan.NumVertices(), s.posed.NumVertices());
  const SurfaceQuery posed(s.posed);
  EXPECT_GT(Summarize(posed.Distances(s.scan.V)).mean, 1e-3);
}

TEST(SubjectTest, ScanArtefactsAreAsConfigured) {
  SubjectOptions options;
  options.artefacts.holes = 5;
  options.artefacts.spikes = 7;
  options.artefacts.fused_fingers_probability = 1.0;
  options.artefacts.noise_sd = 0.1;
  const SubjectGenerator generator(SharedTemplate(), options);
  const Subject s = generator.Generate(5, 1);
  EXPECT_EQ(s.artefacts.holes, 5);
  EXPECT_EQ(s.artefacts.spikes, 7);
  EXPECT_EQ(s.artefacts.fused_pairs.size(), 3u);
  EXPECT_GT(s.artefacts.faces_removed, 0);
  EXPECT_GE(s.artefacts.forearm_stub, options.artefacts.forearm_min);
  EXPECT_LE(s.artefacts.forearm_stub, options.artefacts.forearm_max);
  const MeshTopologyReport topo = AnalyzeTopology(s.scan);
  EXPECT_FALSE(topo.watertight);
  EXPECT_GE(topo.num_boundary_loops, 1);
  // Spikes stick out of the true surface by millimetres; noise stays sub-millimetre.
  const SurfaceQuery truth(s.posed);
  const Eigen::VectorXd d = truth.Distances(s.scan.V);
  EXPECT_GT(d.maxCoeff(), options.artefacts.spike_height_min * 0.8);
  const SurfaceDistanceReport clean_part = CompareSurfaces(s.posed, s.scan);
  EXPECT_LT(clean_part.a_to_b.mean, 0.5);
}

// The same subject in another posture has the same standard-posture mesh;
// different subjects are farther apart than the same subject's two scans.
TEST(SubjectTest, StandardPostureIdentifiesTheSubject) {
  SubjectOptions wide_options;
  wide_options.preset = PosturePreset::kWide;
  const SubjectGenerator wide(SharedTemplate(), wide_options);
  const Subject a = StandardGenerator().Generate(9, 4);
  const Subject a_wide = wide.Generate(9, 4);
  EXPECT_EQ(MeasureVector(a.shape), MeasureVector(a_wide.shape));
  EXPECT_LT(VertexErrors(a.standard.V, a_wide.standard.V).maxCoeff(), 1e-9);
  EXPECT_GT(MeanVertexDistanceAfterRigidAlignment(a.posed.V, a_wide.posed.V), 3.0);  // postures differ
  double nearest_other = 1e9;
  for (int i = 0; i < 4; ++i) {
    const Subject b = StandardGenerator().Generate(9, 10 + i);
    nearest_other = std::min(nearest_other, MeanVertexDistanceAfterRigidAlignment(a.standard.V, b.standard.V));
  }
  EXPECT_GT(nearest_other, 1.0);
  // A standard-preset posed scan of `a` is closer to `a`'s standard mesh than most subjects are to each other.
  EXPECT_LT(MeanVertexDistanceAfterRigidAlignment(a.posed.V, a.standard.V), 4.0 * nearest_other);
}

// The template-topology meshes barely fold: face normals agree with the implicit
// surface's except in a few creases (the thenar crease when the thumb's CMC joint
// flexes; wide postures).
double FoldedFaceFraction(const Subject& s) {
  const HandBody body(s.shape, s.posture);
  const Vertices V = Transform(s.world_from_hand.Inverse(), s.posed.V);
  int folded = 0;
  for (int f = 0; f < s.posed.NumFaces(); ++f) {
    const Eigen::Vector3d a = V.row(s.posed.F(f, 0)), b = V.row(s.posed.F(f, 1)), c = V.row(s.posed.F(f, 2));
    if ((b - a).cross(c - a).dot(body.Gradient((a + b + c) / 3)) <= 0) ++folded;
  }
  return folded / double(s.posed.NumFaces());
}

TEST(SubjectTest, PosedMeshesBarelyFold) {
  for (PosturePreset preset : {PosturePreset::kStandard, PosturePreset::kWide}) {
    SubjectOptions options;
    options.preset = preset;
    options.write_scan = false;
    const SubjectGenerator generator(SharedTemplate(), options);
    for (int i = 0; i < 3; ++i) {
      const double fraction = FoldedFaceFraction(generator.Generate(21, i));
      RecordProperty(ToString(preset) + "_folded_fraction_" + std::to_string(i), std::to_string(fraction));
      EXPECT_LT(fraction, preset == PosturePreset::kStandard ? 5e-3 : 1e-2) << ToString(preset) << " subject " << i;
    }
  }
}

TEST(SubjectTest, JointsFollowThePapersDefinitionAndTheAnatomy) {
  const Subject s = StandardGenerator().Generate(2, 3);
  const JointMatrix from_sets = JointsFromVertexSets(SharedTemplate(), s.posed.V);
  EXPECT_LT((from_sets - s.joints).cwiseAbs().maxCoeff(), 1e-9);
  // The joints sit near the kinematic joint centres (the wrist and the palm centre are
  // surface rings, so not exactly).
  const Eigen::VectorXd gap = (s.joints - s.anatomical_joints).rowwise().norm();
  EXPECT_LT(gap.head(model::kNumJoints).mean(), 8.0);
  EXPECT_LT(gap.tail(model::kNumFingertips).maxCoeff(), 2.0);
}

// The template's digit joints are the simulator's centres of rotation: exactly on the
// template, and closely on posed subjects (their vertex sets move with the skin, which
// the simulator turns about those centres). The skin rings' centroids (the paper's
// definition, kept by joint_landmark_radii = 0) are printed for comparison.
TEST(SubjectTest, DigitJointsTrackTheCentresOfRotation) {
  const model::HandTemplate& t = SharedTemplate();
  model::HandTemplate rings = t;
  std::vector<int> digit_joints;
  for (int j = 0; j < model::kNumJoints; ++j) {
    const auto parts = model::JointPartPair(j);
    if (parts[0] < 0) continue;
    digit_joints.push_back(j);
    rings.joint_vertices[j] = model::PartBoundaryVertices(t.mesh.NumVertices(), t.mesh.F, t.mesh.labels, parts[0], parts[1]);
    rings.joint_weights[j].clear();
  }
  ASSERT_EQ(digit_joints.size(), 14u);
  const auto J = HandBody(TemplateShape(t), HandPosture{}).AnatomicalJoints();
  const model::KeyPoints K = model::EstimateKeyPoints(t, t.mesh.V);
  const model::KeyPoints R = model::EstimateKeyPoints(rings, t.mesh.V);
  double ring_gap = 0;
  for (int j : digit_joints) {
    EXPECT_LT((K.row(j) - J.row(j)).norm(), 1e-6) << model::kJointNames[j];
    ring_gap += (R.row(j) - J.row(j)).norm() / digit_joints.size();
  }
  std::printf("template: ring centroids %.2f mm mean from the centres of rotation\n", ring_gap);
  for (PosturePreset preset : {PosturePreset::kStandard, PosturePreset::kWide}) {
    SubjectOptions options;
    options.preset = preset;
    options.write_scan = false;
    const SubjectGenerator generator(t, options);
    double sum = 0, sum_rings = 0, worst = 0;
    int count = 0;
    for (int i = 0; i < 4; ++i) {
      const Subject s = generator.Generate(31, i);
      const model::KeyPoints a = model::EstimateKeyPoints(t, s.posed.V);
      const model::KeyPoints b = model::EstimateKeyPoints(rings, s.posed.V);
      for (int j : digit_joints) {
        const double e = (a.row(j) - s.anatomical_joints.row(j)).norm();
        sum += e;
        worst = std::max(worst, e);
        sum_rings += (b.row(j) - s.anatomical_joints.row(j)).norm();
        ++count;
      }
    }
    std::printf("%s: digit joints %.2f mm mean (max %.2f) from the centres of rotation; ring centroids %.2f mm\n",
                ToString(preset).c_str(), sum / count, worst, sum_rings / count);
    // Measured 0.12 / 0.25 mm (standard / wide) against 0.94 / 0.92 mm for the rings.
    EXPECT_LT(sum / count, preset == PosturePreset::kStandard ? 0.2 : 0.4) << ToString(preset);
    EXPECT_LT(sum / count, 0.5 * sum_rings / count) << ToString(preset);
  }
}

TEST(SubjectTest, LeftHandsAreMirroredAndStayOutwardOriented) {
  SubjectOptions options;
  options.left_hand_fraction = 1.0;
  options.write_scan = false;
  const SubjectGenerator generator(SharedTemplate(), options);
  const Subject left = generator.Generate(4, 0);
  EXPECT_TRUE(left.left);
  EXPECT_GT(SignedVolume(left.posed), 0);
  EXPECT_TRUE(IsWatertight(left.posed));
}

TEST(SubjectTest, GenerationIsDeterministicAndWritesCompleteFolders) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("hs_subject_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const PopulationSummary summary = WritePopulation(StandardGenerator(), 2, 77, dir);
  EXPECT_EQ(summary.count, 2);
  const nlohmann::json population = ReadJson(dir / "population.json");
  EXPECT_EQ(population["template_id"], SharedTemplate().id);
  const TriangleMesh posed = ReadMesh(dir / "subject_001" / "posed.ply");
  const Subject again = StandardGenerator().Generate(77, 1);
  EXPECT_EQ((posed.V - again.posed.V).cwiseAbs().maxCoeff(), 0.0);
  const nlohmann::json j = ReadJson(dir / "subject_001" / "subject.json");
  EXPECT_EQ(j["id"], "subject_001");
  EXPECT_EQ(j["joints"].size(), 21u);
  EXPECT_THROW(WritePopulation(StandardGenerator(), 0, 1, dir), InputError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hs::sim
