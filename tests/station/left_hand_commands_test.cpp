// The standalone model commands take a left-hand registration (the template's faces
// flipped, as `model register` writes it) as the scan session does: mirrored into a right
// hand for the posture correction and the fit, and back to a left hand in what they write.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/surface_distance.h"
#include "tests/station/station_test_util.h"

namespace hs::station {
namespace {

namespace fs = std::filesystem;

TriangleMesh Mirrored(TriangleMesh m) {
  m.V.col(0) *= -1;
  m.F.col(1).swap(m.F.col(2));
  return m;
}

std::string Output(const std::string& command) {
  const std::string line = std::string(HS_HANDSTATION_EXE) + " " + command + " 2>&1";
  std::string out;
  FILE* pipe = popen(line.c_str(), "r");
  char buffer[512];
  while (pipe && fgets(buffer, sizeof buffer, pipe)) out += buffer;
  if (pipe) pclose(pipe);
  return out;
}

TEST(LeftHandCommands, CorrectFitAndRestoreALeftRegistrationAsTheSession) {
  const fs::path dir = fs::temp_directory_path() / "hs_left_hand_commands";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path model = BuildModel(dir);
  const std::string t = (dir / "pop" / "template").string(), w = (dir / "w.bbw").string();
  const fs::path right = dir / "pop" / "subject_000" / "posed.ply", left = dir / "left.ply";
  const TriangleMesh right_mesh = ReadMesh(right);
  WriteMesh(left, Mirrored(right_mesh));

  // correct-posture: the left hand's corrected mesh is the right hand's.
  for (const auto& [in, name] : {std::pair{right, "r"}, std::pair{left, "l"}})
    station::Run(Concat("model correct-posture --template ", t, " --weights ", w, " --in ", in.string(), " --out ",
               (dir / Concat("std_", name, ".ply")).string(), " --report ", (dir / Concat("std_", name, ".json")).string()));
  const TriangleMesh std_r = ReadMesh(dir / "std_r.ply"), std_l = ReadMesh(dir / "std_l.ply");
  EXPECT_LT(VertexErrors(std_l.V, std_r.V).maxCoeff(), 1e-6);
  EXPECT_TRUE(ReadJson(dir / "std_l.json").at("mirrored").get<bool>());
  EXPECT_NEAR(ReadJson(dir / "std_l.json").at("max_correction_deg").get<double>(),
              ReadJson(dir / "std_r.json").at("max_correction_deg").get<double>(), 1e-6);

  // restore-posture from the left report: a left hand again, the input itself.
  station::Run(Concat("model restore-posture --template ", t, " --weights ", w, " --in ", (dir / "std_l.ply").string(),
             " --posture ", (dir / "std_l.json").string(), " --out ", (dir / "back_l.ply").string()));
  const TriangleMesh back = ReadMesh(dir / "back_l.ply");
  const TriangleMesh left_mesh = ReadMesh(left);
  EXPECT_EQ(back.F, left_mesh.F) << "faces flipped like the left input's";
  EXPECT_LT(Summarize(VertexErrors(back.V, left_mesh.V)).mean, 1e-3);

  // fit-posed: the left hand's restored fit is the mirror of the right hand's.
  for (const auto& [in, name] : {std::pair{right, "r"}, std::pair{left, "l"}})
    station::Run(Concat("model fit-posed --model ", model.string(), " --in ", in.string(), " --components 5 --out ",
               (dir / Concat("fit_", name, ".ply")).string()));
  const TriangleMesh fit_r = ReadMesh(dir / "fit_r.ply"), fit_l = ReadMesh(dir / "fit_l.ply");
  EXPECT_EQ(fit_l.F, left_mesh.F);
  EXPECT_LT(VertexErrors(Mirrored(fit_l).V, fit_r.V).maxCoeff(), 1e-6);
  EXPECT_TRUE(ReadJson(dir / "fit_l.ply.json").at("mirrored").get<bool>());

  // model fit: the same for a mesh in the template posture.
  WriteMesh(dir / "std_left_side.ply", Mirrored(std_r));
  for (const auto& [in, name] : {std::pair{dir / "std_r.ply", "r"}, std::pair{dir / "std_left_side.ply", "l"}})
    station::Run(Concat("model fit --model ", model.string(), " --in ", in.string(), " --components 5 --out ",
               (dir / Concat("sfit_", name, ".ply")).string()));
  const TriangleMesh sfit_r = ReadMesh(dir / "sfit_r.ply"), sfit_l = ReadMesh(dir / "sfit_l.ply");
  EXPECT_LT(VertexErrors(Mirrored(sfit_l).V, sfit_r.V).maxCoeff(), 1e-6);

  // Not the template's topology: the errors say what the mesh is.
  TriangleMesh shuffled = right_mesh;
  shuffled.F.row(0).swap(shuffled.F.row(1));
  shuffled.F.col(0).swap(shuffled.F.col(1));
  WriteMesh(dir / "shuffled.ply", shuffled);
  const std::string other = Output(Concat("model correct-posture --template ", t, " --weights ", w, " --in ",
                                          (dir / "shuffled.ply").string(), " --out ", (dir / "x.ply").string()));
  EXPECT_NE(other.find("other faces"), std::string::npos) << other;
  TriangleMesh tetrahedron;
  tetrahedron.V = Vertices::Identity(4, 3);
  tetrahedron.F.resize(4, 3);
  tetrahedron.F << 0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2;
  WriteMesh(dir / "scan.ply", tetrahedron);
  const std::string scan = Output(Concat("model fit-posed --model ", model.string(), " --in ", (dir / "scan.ply").string(),
                                         " --out ", (dir / "x.ply").string()));
  EXPECT_NE(scan.find("register it first"), std::string::npos) << scan;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hs::station
