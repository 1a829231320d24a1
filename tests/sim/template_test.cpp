#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "sim/correspondence.h"
#include "sim/template_builder.h"
#include "sim_test_fixture.h"

namespace hs::sim {
namespace {

using testing::SharedTemplate;

TEST(TemplateTest, WatertightGenusZeroWithAboutThePapersVertexCount) {
  const model::HandTemplate& t = SharedTemplate();
  const MeshTopologyReport topo = AnalyzeTopology(t.mesh);
  EXPECT_TRUE(topo.watertight);
  EXPECT_EQ(topo.num_components, 1);
  EXPECT_EQ(topo.genus, 0);
  EXPECT_EQ(topo.num_degenerate_faces, 0);
  // The paper's template: 33270 vertices, 66536 faces.
  EXPECT_NEAR(t.mesh.NumVertices(), 33270, 2000);
  EXPECT_GT(SignedVolume(t.mesh), 0);
}

TEST(TemplateTest, VerticesAreUniformlyDistributed) {
  const Eigen::VectorXd edges = EdgeLengths(SharedTemplate().mesh);
  const double mean = edges.mean();
  const double sd = std::sqrt((edges.array() - mean).square().mean());
  EXPECT_NEAR(mean, TemplateOptions{}.target_edge_length, 0.15 * TemplateOptions{}.target_edge_length);
  EXPECT_LT(sd / mean, 0.25);
}

TEST(TemplateTest, EveryPartAndJointIsDefined) {
  const model::HandTemplate& t = SharedTemplate();
  std::set<int> parts(t.mesh.labels.begin(), t.mesh.labels.end());
  EXPECT_EQ(parts.size(), static_cast<size_t>(model::kNumParts));
  for (int j = 0; j < model::kNumJoints; ++j) EXPECT_GE(t.joint_vertices[j].size(), 8u) << model::kJointNames[j];
  for (int d = 0; d < model::kNumFingertips; ++d) EXPECT_GE(t.fingertip_vertices[d].size(), 3u);
  // Each part is one connected patch of the surface.
  for (int part = 0; part < model::kNumParts; ++part) {
    TriangleMesh sub;
    sub.V = t.mesh.V;
    std::vector<Eigen::Vector3i> faces;
    for (int f = 0; f < t.mesh.NumFaces(); ++f)
      if (t.mesh.labels[t.mesh.F(f, 0)] == part && t.mesh.labels[t.mesh.F(f, 1)] == part &&
          t.mesh.labels[t.mesh.F(f, 2)] == part)
        faces.push_back(t.mesh.F.row(f).transpose());
    sub.F.resize(faces.size(), 3);
    for (size_t f = 0; f < faces.size(); ++f) sub.F.row(f) = faces[f].transpose();
    int components = 0;
    FaceComponents(sub, &components);
    EXPECT_EQ(components, 1) << model::kPartNames[part];
  }
}

// The correspondence carries the template onto its own body exactly.
TEST(TemplateTest, CorrespondenceIsIdentityOnTheTemplateBody) {
  const model::HandTemplate& t = SharedTemplate();
  const HandBody body(TemplateShape(t), HandPosture{});
  const TemplateCorrespondence correspondence(t, body);
  const Eigen::VectorXd err = (correspondence.MapTo(body) - t.mesh.V).rowwise().norm();
  EXPECT_LT(err.maxCoeff(), 1e-3);
}

TEST(TemplateTest, BuildIsDeterministic) {
  TemplateOptions coarse;
  coarse.target_edge_length = 4.0;
  coarse.grid_spacing = 2.0;
  coarse.remesh_iterations = 2;
  EXPECT_EQ(BuildTemplate(coarse).id, BuildTemplate(coarse).id);
}

// The other tests use the template CTest's fixture built with `handstation sim template`:
// it must be exactly what BuildTemplate() gives in this process.
TEST(TemplateTest, TheFixtureFileIsTheBuiltTemplate) {
  if (!testing::FixtureTemplateFolder()) {
    GTEST_SKIP() << "HS_TEST_TEMPLATE not set (run outside CTest)";
  }
  const model::HandTemplate built = BuildTemplate();
  const model::HandTemplate& read = SharedTemplate();
  EXPECT_EQ(read.id, built.id);
  EXPECT_EQ(read.mesh.F, built.mesh.F);
  EXPECT_EQ((read.mesh.V - built.mesh.V).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(read.mesh.labels, built.mesh.labels);
  EXPECT_EQ(read.joint_vertices, built.joint_vertices);
  EXPECT_EQ(read.joint_weights, built.joint_weights);
  EXPECT_EQ(read.fingertip_vertices, built.fingertip_vertices);
  ASSERT_EQ(read.thumb_cmc.has_value(), built.thumb_cmc.has_value());
  if (built.thumb_cmc) {
    EXPECT_EQ(*read.thumb_cmc, *built.thumb_cmc);
  }
  EXPECT_EQ(TemplateShape(read).palm_length, TemplateShape(built).palm_length);
}

TEST(TemplateTest, FilesRoundTripAndCorruptionIsReported) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("hs_template_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const model::HandTemplate& t = SharedTemplate();
  model::WriteHandTemplate(dir, t);
  const model::HandTemplate back = model::ReadHandTemplate(dir);
  EXPECT_EQ(back.id, t.id);
  EXPECT_EQ(back.mesh.labels, t.mesh.labels);
  EXPECT_EQ((back.mesh.V - t.mesh.V).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(TemplateShape(back).palm_length, TemplateShape(t).palm_length);
  for (int j = 0; j < model::kNumJoints; ++j) {
    EXPECT_EQ(back.joint_vertices[j], t.joint_vertices[j]) << model::kJointNames[j];
    EXPECT_EQ(back.joint_weights[j], t.joint_weights[j]) << model::kJointNames[j];
  }
  EXPECT_FALSE(t.joint_weights[model::kIndexPip].empty());

  // Joint weights that do not sum to 1.
  {
    nlohmann::json j = ReadJson(dir / "template.json");
    j["joint_weights"]["index_pip"][0] = j["joint_weights"]["index_pip"][0].get<double>() + 0.5;
    WriteJson(dir / "template.json", j);
    try {
      model::ReadHandTemplate(dir);
      FAIL() << "expected InputError";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("joint_weights.index_pip"), std::string::npos) << e.what();
    }
    model::WriteHandTemplate(dir, t);
  }

  nlohmann::json j = ReadJson(dir / "template.json");
  j["labels"][5] = 99;
  WriteJson(dir / "template.json", j);
  try {
    model::ReadHandTemplate(dir);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("template.json"), std::string::npos) << e.what();
  }
  // A mesh that does not match the JSON's id.
  model::WriteHandTemplate(dir, t);
  TriangleMesh moved = t.mesh;
  moved.V(0, 0) += 1.0;
  moved.labels.clear();
  WriteMesh(dir / "template.ply", moved);
  EXPECT_THROW(model::ReadHandTemplate(dir), InputError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hs::sim
