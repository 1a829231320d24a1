// The curator's rebuild: registered meshes of several postures (one left hand) to a
// posture-invariant PCA model with its evaluation; bad inputs and model files.
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include <cmath>
#include <cstdio>

#include "model/bbw.h"
#include "model/mean_shape.h"
#include "model/ssm.h"
#include "model/model_file.h"
#include "sim/subject_generator.h"
#include "station/model_bundle.h"
#include "station/model_rebuild.h"
#include "tests/catalogue/test_dir.h"
#include "tests/sim/sim_test_fixture.h"

namespace hs::station {
namespace {
namespace fs = std::filesystem;

void ExpectInputError(const std::function<void()>& f, const std::string& contains) {
  try {
    f();
    ADD_FAILURE() << "no error (expected one containing '" << contains << "')";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(contains), std::string::npos) << e.what();
  }
}

TEST(ModelRebuild, RegisteredScansBecomeAnEvaluatedModel) {
  TempDir dir("model_rebuild");
  ModelBundle base;
  base.hand_template = sim::testing::SharedTemplate();
  base.weights = model::ComputeSkinningWeights(base.hand_template);
  std::vector<RebuildScan> scans;
  for (int i = 0; i < 5; ++i) {
    sim::SubjectOptions o;
    o.write_scan = false;
    o.left_hand_fraction = i == 2 ? 1.0 : 0.0;
    const sim::Subject s = sim::SubjectGenerator(base.hand_template, o).Generate(40 + i, i);
    const fs::path mesh = dir.path / Concat("s", i) / "register" / "registered.ply";
    EnsureDirectory(mesh.parent_path());
    TriangleMesh m = s.posed;  // what registration gives: template topology, the scan's posture and frame
    if (s.left) {
      m.F.col(1).swap(m.F.col(2));
      WriteJson(mesh.parent_path() / "report.json", {{"chirality", "left"}});
    }
    WriteMesh(mesh, m);
    scans.push_back({Concat("scan-", i), mesh, RegisteredLeft(mesh)});
  }
  EXPECT_TRUE(scans[2].left);
  EXPECT_FALSE(scans[0].left);

  const nlohmann::json r = RebuildModel(base, scans, dir.path / "v1");
  EXPECT_EQ(r["num_scans"], 5);
  EXPECT_EQ(r["num_components"], 4);  // N - 1
  for (const auto& f : r["files"]) EXPECT_TRUE(fs::is_regular_file(dir.path / "v1" / f.get<std::string>())) << f;
  const model::ModelFile file = model::ReadModelFile(dir.path / "v1" / "model.hsm", base.hand_template.id);
  EXPECT_EQ(file.provenance["scan_ids"].size(), 5u);
  EXPECT_EQ(file.provenance.dump().find("subject"), std::string::npos);  // no patient identifier travels
  // Posture corrected: the first mode is shape, not posture. The same hands without the
  // correction (aligned by Algorithm 1 alone) spread far more along their first mode.
  std::vector<Vertices> raw;
  for (const RebuildScan& s : scans) {
    Vertices V = ReadMesh(s.registered).V;
    if (s.left) V.col(0) *= -1;
    raw.push_back(V);
  }
  const model::MeanShapeResult raw_mean = model::ComputeMeanShape(raw, base.hand_template.mesh.V);
  Eigen::MatrixXd X(3 * base.hand_template.mesh.NumVertices(), static_cast<Eigen::Index>(raw.size()));
  for (size_t i = 0; i < raw.size(); ++i) X.col(static_cast<Eigen::Index>(i)) = FlattenVertices(raw_mean.aligned[i]);
  const double nv = base.hand_template.mesh.NumVertices();
  const double corrected_rms = std::sqrt(file.model.variances()(0) / nv);
  const double raw_rms = std::sqrt(model::FitShapeModel(X, {}).variances()(0) / nv);
  std::printf("first mode, per-vertex RMS: %.2f mm posture-corrected, %.2f mm without correction\n", corrected_rms, raw_rms);
  EXPECT_LT(corrected_rms, 0.6 * raw_rms);
  EXPECT_EQ(r["generalization_mm"].size(), 4u);

  ExpectInputError([&] { RebuildModel(base, {scans[0]}, dir.path / "v2"); }, "at least 2");
  std::vector<RebuildScan> broken = scans;
  broken[1].registered = dir.path / "nowhere.ply";
  ExpectInputError([&] { RebuildModel(base, broken, dir.path / "v3"); }, "scan-1");
  WriteTextAtomically(dir.path / "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  broken[1].registered = dir.path / "tri.obj";
  ExpectInputError([&] { RebuildModel(base, broken, dir.path / "v4"); }, "not in template topology");
}

TEST(ModelRebuild, CorruptModelFileIsNamed) {
  TempDir dir("model_corrupt");
  WriteTextAtomically(dir.path / "bad.hsm", "HSM1 this is not a model");
  ExpectInputError([&] { LoadModelBundle((dir.path / "bad.hsm").string()); }, "bad.hsm");
  ExpectInputError([&] { LoadModelBundle((dir.path / "missing.hsm").string()); }, "missing.hsm");
}

}  // namespace
}  // namespace hs::station
