// The scan session: the whole chain on the simulated rig in one session, checked
// against the simulator's truth, then interrupted, re-run and broken on purpose.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <vector>

#include "capture/backends.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "station/scan_session.h"
#include "tests/catalogue/test_dir.h"
#include "tests/station/station_test_util.h"

namespace hs::station {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;
using Event = StageProgress::Event;

struct Recorder {
  std::vector<StageProgress> events;
  ProgressCallback callback() {
    return [this](const StageProgress& p) { events.push_back(p); };
  }
  std::vector<std::string> With(Event e) const {
    std::vector<std::string> names;
    for (const auto& p : events)
      if (p.event == e) names.push_back(StageName(p.stage));
    return names;
  }
};

std::vector<std::string> Stages(int first, int last) {
  std::vector<std::string> names;
  for (int i = first; i <= last; ++i) names.push_back(StageName(static_cast<SessionStage>(i)));
  return names;
}

TEST(ScanSession, ConfigurationErrorsNameTheField) {
  ScanSessionConfig c;
  c.model = "model.hsm";
  c.sim = SimCaptureSpec{};
  c.patient = "John Smith";
  EXPECT_THROW(
      {
        try {
          c.Check();
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find("patient"), std::string::npos) << e.what();
          throw;
        }
      },
      InputError);
  c.patient = "P-1";
  c.capture_set = "/some/set";
  EXPECT_THROW(c.Check(), InputError);  // two capture sources
  c.capture_set.clear();
  c.registration_preset = "flexed";
  EXPECT_THROW(c.Check(), InputError);
  c.registration_preset = "standard";
  EXPECT_NO_THROW(c.Check());
  EXPECT_EQ(ScanSessionConfig::FromJson(c.ToJson(), "test").ToJson(), c.ToJson());
  json broken = c.ToJson();
  broken.erase("components");
  EXPECT_THROW(ScanSessionConfig::FromJson(broken, "test"), InputError);
  try {
    ParseStage("wash");
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("reconstruct"), std::string::npos) << e.what();
  }
  TempDir dir("scan_session_errors");
  EXPECT_THROW(ScanSession::Open(dir.path), InputError);
  ScanSession::Create(dir.path / "s", c);
  EXPECT_THROW(ScanSession::Create(dir.path / "s", c), InputError);  // exists
  // A missing model fails before anything is captured.
  ScanSession s = ScanSession::Open(dir.path / "s");
  EXPECT_THROW(s.Run(), InputError);
  EXPECT_FALSE(fs::exists(dir.path / "s" / "capture"));
}

TEST(ScanSession, SimulatedScanToFittedModelResumesAndRecovers) {
  TempDir dir("scan_session_chain");
  const fs::path model = BuildModel(dir.path);
  capture::RegisterAvailableBackends();
  ScanSessionConfig c;
  c.patient = "P-0042";
  c.model = model.string();
  c.sim = SimCaptureSpec{};
  c.sim->rig = c.rig = HS_SOURCE_DIR "/config/rigs/sim-50.yaml";
  c.sim->seed = 1001;
  c.components = 8;      // of the 11 a 12-subject model has
  // Cheaper rendering and no COLMAP (both covered by their own tests): this test is about the chain.
  c.sim->supersampling = 1;
  c.run_colmap = false;
  const fs::path folder = dir.path / "session";
  ScanSession session = ScanSession::Create(folder, c);

  Recorder first;
  const auto t0 = std::chrono::steady_clock::now();
  session.Run(first.callback());
  std::printf("chain: %.1f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_EQ(first.With(Event::kDone), Stages(0, kNumSessionStages - 1));

  // What the clinic gets.
  const fs::path out = session.StageFolder(SessionStage::kExport);
  for (const char* f : {"report.html", "scan.stl", "fitted_standard.obj", "fitted_restored.stl", "deviation.ply",
                        "measurements.json", "coefficients.json", "deviation_dorsal.png"})
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
  const json exported = ReadJson(out / "report.json");
  EXPECT_TRUE(fs::is_regular_file(out / "report.pdf") || exported.contains("pdf_missing_because")) << exported.dump();
  EXPECT_TRUE(ReadMesh(out / "deviation.ply").HasColors());
  EXPECT_EQ(json::parse(ReadTextFile(out / "coefficients.json"))["components"], 8);

  // Against the simulator's truth. Registration with the model as shape prior: 0.545 mm per
  // vertex, joints 0.370 mm, fit in the scan posture 0.763 mm measured in this setting (1.88 mm
  // registration without the prior).
  const json e = ReadJson(session.StageFolder(SessionStage::kEvaluate) / "evaluation.json");
  std::printf("%s\n", e["summary"]["line"].get<std::string>().c_str());
  EXPECT_LT(e["truth_consistency_mm"].get<double>(), 0.5);
  EXPECT_LT(e["summary"]["scan_mean_mm"].get<double>(), 0.2);
  EXPECT_GT(e["summary"]["completeness"].get<double>(), 0.97);
  EXPECT_LT(e["summary"]["registration_mean_mm"].get<double>(), 1.0);  // issue 4's goal
  EXPECT_LT(e["summary"]["joints_mean_mm"].get<double>(), 1.0);
  EXPECT_LT(e["summary"]["fit_scan_posture_mean_mm"].get<double>(), 1.5);
  for (const auto& [name, m] : e["measurements"].items())
    std::printf("  %-24s fitted %7.2f true %7.2f mm\n", name.c_str(), m["fitted_mm"].get<double>(), m["true_mm"].get<double>());
  EXPECT_LT(e["summary"]["worst_measurement_error_mm"].get<double>(), 5.0);  // 3.9 mm measured (a 12-subject model)

  // Interrupted during `restore` (a kill leaves the stage running and a partial folder):
  // the next run redoes restore and what follows, nothing before it.
  const auto capture_time = fs::last_write_time(session.StageFolder(SessionStage::kCapture) / "set");
  {
    json state = ReadJson(folder / "session.json");
    state["stages"]["restore"] = {{"state", "running"}};
    WriteJson(folder / "session.json", state);
    fs::remove_all(session.StageFolder(SessionStage::kRestore));
    EnsureDirectory(folder / "restore.partial");
    WriteTextAtomically(folder / "restore.partial" / "half", "x");
  }
  ScanSession resumed = ScanSession::Open(folder);
  Recorder second;
  resumed.Run(second.callback());
  EXPECT_EQ(second.With(Event::kSkip), Stages(0, static_cast<int>(SessionStage::kRestore) - 1));
  EXPECT_EQ(second.With(Event::kDone), Stages(static_cast<int>(SessionStage::kRestore), kNumSessionStages - 1));
  EXPECT_FALSE(fs::exists(folder / "restore.partial"));
  EXPECT_EQ(fs::last_write_time(session.StageFolder(SessionStage::kCapture) / "set"), capture_time);

  // A stage whose input is broken fails with the file named; nothing before it is lost,
  // and once the cause is gone the session goes on from there.
  WriteTextAtomically(resumed.StageFolder(SessionStage::kCorrect) / "corrected.ply", "not a mesh");
  try {
    resumed.Run({}, SessionStage::kFit);
    ADD_FAILURE() << "no error";
  } catch (const InputError& err) {
    EXPECT_NE(std::string(err.what()).find("stage fit failed"), std::string::npos) << err.what();
    EXPECT_NE(std::string(err.what()).find("corrected.ply"), std::string::npos) << err.what();
  }
  const json failed = ReadJson(folder / "session.json");
  EXPECT_EQ(failed["stages"]["fit"]["state"], "failed");
  EXPECT_EQ(failed["stages"]["register"]["state"], "done");
  EXPECT_TRUE(fs::is_regular_file(resumed.StageFolder(SessionStage::kRegister) / "registered.ply"));
  Recorder third;
  resumed.Run(third.callback(), SessionStage::kCorrect);
  EXPECT_EQ(third.With(Event::kDone), Stages(static_cast<int>(SessionStage::kCorrect), kNumSessionStages - 1));
  EXPECT_FALSE(fs::exists(folder / "fit.failed"));
}

}  // namespace
}  // namespace hs::station
