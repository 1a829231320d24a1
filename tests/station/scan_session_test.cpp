// The scan session: the whole chain on the simulated rig in one session, the real
// `handstation scan` killed (SIGKILL) while it captures and again while it reconstructs;
// each restart must find a readable session, redo only the interrupted stage onwards and
// lose nothing finished. Then checked against the simulator's truth, interrupted, re-run
// and broken on purpose.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <optional>
#include <thread>
#include <vector>

#include "catalogue/catalogue.h"
#include "core/error.h"
#include "core/file_lock.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "station/scan_session.h"
#include "tests/catalogue/test_dir.h"
#include "tests/input_error_message.h"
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
  // An existing scan mesh replaces the capture: with a simulated subject or a capture set it is refused, naming both.
  c.scan_mesh = "/some/scan.ply";
  for (const bool with_set : {false, true}) {
    c.capture_set = with_set ? "/some/set" : "";
    try {
      c.Check();
      ADD_FAILURE() << "scan_mesh with " << (with_set ? "sim and capture_set" : "sim") << " accepted";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("scan_mesh and sim"), std::string::npos) << what;
      EXPECT_EQ(what.find("capture_set") != std::string::npos, with_set) << what;
    }
  }
  c.sim.reset();
  c.capture_set = "/some/set";
  EXPECT_THROW(c.Check(), InputError);
  c.capture_set.clear();
  EXPECT_NO_THROW(c.Check());
  EXPECT_EQ(ScanSessionConfig::FromJson(c.ToJson(), "test").scan_mesh, "/some/scan.ply");
  json before_scan_mesh = c.ToJson();
  before_scan_mesh.erase("scan_mesh");  // a session written before the option
  EXPECT_EQ(ScanSessionConfig::FromJson(before_scan_mesh, "test").scan_mesh, "");
  // Its scale to mm: positive and finite, named when not; 1 for sessions written before it.
  for (const double bad : {0.0, -1000.0, std::nan(""), HUGE_VAL}) {
    c.scan_mesh_scale = bad;
    try {
      c.Check();
      ADD_FAILURE() << "scan_mesh_scale " << bad << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("scan_mesh_scale"), std::string::npos) << e.what();
    }
  }
  c.scan_mesh_scale = 1000;
  EXPECT_EQ(ScanSessionConfig::FromJson(c.ToJson(), "test").scan_mesh_scale, 1000);
  before_scan_mesh.erase("scan_mesh_scale");
  EXPECT_EQ(ScanSessionConfig::FromJson(before_scan_mesh, "test").scan_mesh_scale, 1);
  c.scan_mesh.clear();
  EXPECT_THROW(c.Check(), InputError) << "a scale without a scan mesh";
  c.scan_mesh_scale = 1;
  c.sim = SimCaptureSpec{};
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

// Integrity without running a chain: a session whose stages session.json records as done with
// their files' checksums (as Run records them). A resume that finds every stage done names a
// truncated file and the --rerun that redoes it, and so does `handstation scan --verify`;
// another run of the same session meanwhile is refused.
TEST(ScanSession, DamagedStageOutputsAreNamedOnResumeAndByVerify) {
  auto ExpectInputError = [](const std::function<void()>& f, const std::string& part) {
    const std::string message = hs::testing::InputErrorMessage(f);
    EXPECT_NE(message.find(part), std::string::npos) << message;
  };
  TempDir dir("scan_session_verify");
  const fs::path folder = dir.path / "session";
  WriteTextAtomically(dir.path / "hand.ply", "not read: the stages below are made by hand\n");
  ScanSessionConfig c;
  c.patient = "V-1";
  c.model = (dir.path / "model.hsm").string();  // never loaded: nothing is left to run
  c.scan_mesh = (dir.path / "hand.ply").string();
  ScanSession::Create(folder, c);
  json state = ReadJson(folder / "session.json");
  for (int i = 0; i < kNumSessionStages; ++i) {
    const std::string name = StageName(static_cast<SessionStage>(i));
    WriteTextAtomically(folder / name / "out.txt", "the output of " + name + "\n");
    state["stages"][name] = {{"state", "done"}, {"files", {{"out.txt", catalogue::ChecksumPath(folder / name / "out.txt")}}}};
  }
  WriteJson(folder / "session.json", state);
  const SessionCheck clean = ScanSession::Open(folder).Verify();
  EXPECT_TRUE(clean.damaged.empty());
  EXPECT_EQ(clean.files, kNumSessionStages);
  ScanSession::Open(folder).Run();  // every stage done and whole: nothing runs, no model is needed

  fs::resize_file(folder / "register" / "out.txt", 3);  // truncated
  const std::string damaged = "register/out.txt: changed since the stage finished";
  ExpectInputError([&] { ScanSession::Open(folder).Run(); }, damaged);
  ExpectInputError([&] { ScanSession::Open(folder).Run(); }, Concat("--session ", folder.string(), " --rerun register"));
  const fs::path log = dir.path / "verify.log";
  const int status = std::system(Concat(HS_HANDSTATION_EXE, " scan --session ", folder.string(), " --verify > ", log.string(), " 2>&1").c_str());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 2) << status << ReadTextFile(log);
  EXPECT_NE(ReadTextFile(log).find("damaged: " + damaged), std::string::npos) << ReadTextFile(log);
  fs::remove(folder / "export" / "out.txt");
  const SessionCheck broken = ScanSession::Open(folder).Verify();
  EXPECT_EQ(broken.damaged, (std::vector<std::string>{damaged + " (its checksum differs)", "export/out.txt: missing"}));
  EXPECT_EQ(broken.first_damaged, SessionStage::kRegister);

  {
    const DirectoryLock other_run(folder, "scan session (held by this test)");
    ExpectInputError([&] { ScanSession::Open(folder).Run(); }, Concat("scan session ", folder.string(), " is in use by another run"));
  }
}

// `handstation scan` as a separate process that can be killed (SIGKILL: no cleanup): a new
// session with `model`, or (no model) the session resumed as its session.json fixes it. Cheaper
// rendering and no COLMAP (both covered by their own tests): this test is about the chain.
pid_t StartScan(const fs::path& session, const fs::path& log, const fs::path& model = {}) {
  const std::string configuration =
      model.empty() ? std::string()
                    : Concat(" --model ", model.string(), " --rig ", HS_SOURCE_DIR, "/config/rigs/sim-50.yaml",
                             " --patient P-0042 --sim-seed 1001 --sim-supersampling 1 --no-colmap",
                             " --components 8");  // of the 11 a 12-subject model has
  const std::string command =
      Concat("exec ", HS_HANDSTATION_EXE, " scan --session ", session.string(), configuration, " > ", log.string(), " 2>&1");
  const pid_t pid = fork();
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

// The state session.json gives the stage ("" before it is written). The file is
// replaced atomically, so every read must parse.
std::string StageState(const fs::path& session, const std::string& stage) {
  if (!fs::exists(session / "session.json")) return "";
  const json state = json::parse(ReadTextFile(session / "session.json"));
  return state["stages"].contains(stage) ? state["stages"][stage].value("state", "") : "";
}

// Waits until `stage` has been running for `into` seconds, then kills the scan.
// False when the process ended first (its log says why).
bool KillDuring(pid_t pid, const fs::path& session, const std::string& stage, double into) {
  using Clock = std::chrono::steady_clock;
  const auto deadline = Clock::now() + std::chrono::minutes(10);
  std::optional<Clock::time_point> running_since;
  while (Clock::now() < deadline) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) return false;
    if (StageState(session, stage) == "running") {
      if (!running_since) running_since = Clock::now();
      if (std::chrono::duration<double>(Clock::now() - *running_since).count() >= into) {
        kill(pid, SIGKILL);
        waitpid(pid, &status, 0);
        return WIFSIGNALED(status);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return false;
}

// The whole chain in one session, killed on the way, checked against the simulator's truth,
// then interrupted, re-run and broken on purpose. (One test: a chain is the expensive part.)
TEST(ScanSession, KilledScanResumesToAFittedModelAndRecovers) {
  TempDir dir("scan_session_chain");
  const fs::path model = BuildModel(dir.path);
  const fs::path folder = dir.path / "session";
  const fs::path log = dir.path / "scan.log";

  // 1. Killed two seconds into the capture: the session file still reads, the capture is
  //    marked running, and no finished-looking capture folder exists.
  ASSERT_TRUE(KillDuring(StartScan(folder, log, model), folder, "capture", 2.0)) << ReadTextFile(log);
  EXPECT_EQ(StageState(folder, "capture"), "running");
  EXPECT_FALSE(fs::exists(folder / "capture"));

  // 2. Restarted and killed three seconds into the reconstruction: capture and quality gate
  //    are done and complete.
  ASSERT_TRUE(KillDuring(StartScan(folder, log), folder, "reconstruct", 3.0)) << ReadTextFile(log);
  EXPECT_EQ(StageState(folder, "capture"), "done");
  EXPECT_EQ(StageState(folder, "quality"), "done");
  EXPECT_EQ(StageState(folder, "reconstruct"), "running");
  EXPECT_FALSE(fs::exists(folder / "reconstruct"));
  const fs::path set = folder / "capture" / "set";
  int frames = 0;
  for (const auto& e : fs::directory_iterator(set)) frames += e.path().extension() == ".png";
  EXPECT_EQ(frames, 50);
  const auto captured = fs::last_write_time(set);
  const std::string capture_report = ReadTextFile(folder / "capture" / "report.json");

  // 3. Restarted to the end: the chain finishes from the reconstruction on, the capture is
  //    the one taken before the kill, no partial folder is left.
  {
    const pid_t pid = StartScan(folder, log);
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status << "\n" << ReadTextFile(log);
  }
  std::printf("%s", ReadTextFile(log).c_str());
  const json state = ReadJson(folder / "session.json");
  for (const auto& [stage, s] : state["stages"].items()) EXPECT_EQ(s["state"], "done") << stage;
  EXPECT_EQ(state["stages"].size(), static_cast<size_t>(kNumSessionStages));
  EXPECT_EQ(fs::last_write_time(set), captured);
  EXPECT_EQ(ReadTextFile(folder / "capture" / "report.json"), capture_report);
  for (const auto& e : fs::directory_iterator(folder)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".partial"), std::string::npos) << name;
  }
  ScanSession session = ScanSession::Open(folder);
  EXPECT_GT(ReadMesh(session.StageFolder(SessionStage::kReconstruct) / "scan.ply").NumVertices(), 10000);

  // What the clinic gets.
  const fs::path out = session.StageFolder(SessionStage::kExport);
  for (const char* f : {"report.html", "scan.stl", "fitted_standard.obj", "fitted_restored.stl", "deviation.ply",
                        "measurements.json", "coefficients.json", "deviation_dorsal.png"})
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
  const json exported = ReadJson(out / "report.json");
  EXPECT_TRUE(fs::is_regular_file(out / "report.pdf") || exported.contains("pdf_missing_because")) << exported.dump();
  EXPECT_TRUE(ReadMesh(out / "deviation.ply").HasColors());
  EXPECT_EQ(json::parse(ReadTextFile(out / "coefficients.json"))["components"], 8);

  // Against the simulator's truth. Registration with the model as shape prior: 0.53 mm per
  // vertex, joints 0.36 mm, fit in the scan posture 0.73 mm measured in this setting (1.88 mm
  // registration without the prior).
  const json registration = ReadJson(session.StageFolder(SessionStage::kRegister) / "report.json");
  ASSERT_TRUE(registration["shape_prior"].is_object()) << registration["shape_prior"].dump();  // the prior's fit
  EXPECT_GT(registration["shape_prior"]["num_components"].get<int>(), 0);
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
  EXPECT_LT(e["summary"]["worst_measurement_error_mm"].get<double>(), 5.0);  // 2.9 mm measured (a 12-subject model)

  // 4. Interrupted during `restore` (a kill leaves the stage running and a partial folder):
  //    the next run redoes restore and what follows, nothing before it.
  {
    json s = ReadJson(folder / "session.json");
    s["stages"]["restore"] = {{"state", "running"}};
    WriteJson(folder / "session.json", s);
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
  EXPECT_EQ(fs::last_write_time(set), captured);

  // 5. A stage whose input is broken fails with the file named; nothing before it is lost,
  //    and once the cause is gone the session goes on from there.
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

// A session from an existing scan mesh (the simulator's scan-like mesh of a new hand, with its
// holes, spikes, forearm stub and fused fingers): no capture, quality gate or reconstruction,
// registered and fitted like a captured scan; checked against the simulator's truth. Then a
// mesh that is no hand: the registration fails naming why and the stages before it stay.
TEST(ScanSession, AnExistingScanMeshIsRegisteredAndFitted) {
  TempDir dir("scan_session_mesh");
  const fs::path model = BuildModel(dir.path);
  station::Run(Concat("sim population --count 1 --seed 1001 --template ", (dir.path / "pop" / "template").string(), " --out ",
             (dir.path / "new").string()));
  const fs::path subject = dir.path / "new" / "subject_000";
  ScanSessionConfig c;
  c.patient = "IMP-0001";
  c.model = model.string();
  c.scan_mesh = (subject / "scan.ply").string();
  c.components = 8;  // of the 11 a 12-subject model has
  c.pdf = false;
  const fs::path folder = dir.path / "session";
  ScanSession session = ScanSession::Create(folder, c);
  Recorder events;
  const auto t0 = std::chrono::steady_clock::now();
  session.Run(events.callback());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(events.With(Event::kSkip), (std::vector<std::string>{"quality", "evaluate"}));
  EXPECT_EQ(events.With(Event::kDone), (std::vector<std::string>{"capture", "reconstruct", "register", "correct", "fit",
                                                                  "restore", "measure", "export"}));
  const json state = ReadJson(folder / "session.json");
  EXPECT_NE(state["stages"]["capture"]["summary"]["line"].get<std::string>().find("nothing captured"), std::string::npos);
  EXPECT_EQ(state["stages"]["quality"]["state"], "skipped");
  EXPECT_NE(state["stages"]["quality"]["reason"].get<std::string>().find("scan mesh"), std::string::npos);
  EXPECT_EQ(state["stages"]["evaluate"]["state"], "skipped");
  EXPECT_EQ(ReadTextFile(folder / "capture" / "scan.ply"), ReadTextFile(subject / "scan.ply")) << "copied as it is";
  const TriangleMesh original = ReadMesh(subject / "scan.ply");
  EXPECT_EQ(ReadMesh(folder / "reconstruct" / "scan.ply").NumVertices(), original.NumVertices());

  // Against the simulator's truth: the registration per vertex, the fitted model in the scan posture.
  const TriangleMesh truth = ReadMesh(subject / "posed.ply");
  const TriangleMesh registered = ReadMesh(folder / "register" / "registered.ply");
  ASSERT_EQ(registered.NumVertices(), truth.NumVertices()) << "not of the template's topology";
  const double registration_mm = (registered.V - truth.V).rowwise().norm().mean();
  const double fit_mm = (ReadMesh(folder / "restore" / "fitted_restored.ply").V - truth.V).rowwise().norm().mean();
  const double length_mm = ReadJson(folder / "measure" / "measurements.json")["hand_length_mm"].get<double>();
  std::printf("[ figures  ] existing scan mesh (%d vertices) to a fitted model in %.1f s: registration %.3f mm mean per "
              "vertex, fit in the scan posture %.3f mm, hand length %.1f mm\n",
              original.NumVertices(), seconds, registration_mm, fit_mm, length_mm);
  for (int i = 0; i < kNumSessionStages; ++i) {
    const json& st = state["stages"][StageName(static_cast<SessionStage>(i))];
    std::printf("  %-12s %-8s %6.2f s\n", StageName(static_cast<SessionStage>(i)), st.value("state", "").c_str(),
                st.value("seconds", 0.0));
  }
  EXPECT_LT(registration_mm, 1.0);  // 0.46 mm measured (issue 4's goal: under 1 mm)
  EXPECT_LT(fit_mm, 1.5);           // 0.60 mm measured
  EXPECT_GT(length_mm, 150);
  EXPECT_LT(length_mm, 230);
  EXPECT_TRUE(fs::is_regular_file(folder / "export" / "fitted_restored.stl"));
  EXPECT_NE(ReadTextFile(folder / "export" / "report.html").find("an existing scan mesh"), std::string::npos);

  // The registration's self-check gates the fit: a registration it did not pass (here its
  // verdict rewritten to review) stops the chain before the posture correction until a person
  // accepts it; the acceptance is recorded with the verdict it accepted.
  EXPECT_EQ(ReadJson(folder / "register" / "report.json").at("verdict"), "ok");
  json registration = ReadJson(folder / "register" / "report.json");
  registration["verdict"] = "review";
  registration["check"]["reasons"] = {"scan surface far from the registration (rewritten by the test)"};
  WriteJson(folder / "register" / "report.json", registration);
  {  // with its checksum, as the register stage records what it wrote (else the export refuses it)
    json state = ReadJson(folder / "session.json");
    state["stages"]["register"]["files"]["report.json"] = catalogue::ChecksumPath(folder / "register" / "report.json");
    WriteJson(folder / "session.json", state);
  }
  ScanSession gated = ScanSession::Open(folder);
  const std::string stop = hs::testing::InputErrorMessage([&] { gated.Run({}, SessionStage::kCorrect); });
  EXPECT_NE(stop.find("self-check says review; scan surface far"), std::string::npos) << stop;
  EXPECT_NE(stop.find("--accept-registration"), std::string::npos) << stop;
  EXPECT_FALSE(gated.Done(SessionStage::kCorrect));
  gated.AcceptRegistration("test");
  gated.Run();
  EXPECT_TRUE(gated.Done(SessionStage::kExport));
  EXPECT_EQ(ReadJson(folder / "session.json")["registration_accepted"]["verdict"], "review");

  // A scan mesh that is not there: refused before the session folder is made.
  c.scan_mesh = (dir.path / "missing.ply").string();
  EXPECT_THROW(ScanSession::Create(dir.path / "missing", c), InputError);
  EXPECT_FALSE(fs::exists(dir.path / "missing"));

  // A mesh that is no hand at this scale (a 10 mm tetrahedron): register fails and says why.
  WriteTextAtomically(dir.path / "tiny.obj", "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  c.scan_mesh = (dir.path / "tiny.obj").string();
  ScanSession tiny = ScanSession::Create(dir.path / "tiny", c);
  try {
    tiny.Run();
    ADD_FAILURE() << "a tetrahedron was registered";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("stage register failed"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("expected for a hand in millimetres"), std::string::npos) << e.what();
  }
  const json failed = ReadJson(dir.path / "tiny" / "session.json");
  EXPECT_EQ(failed["stages"]["register"]["state"], "failed");
  EXPECT_EQ(failed["stages"]["reconstruct"]["state"], "done");
  EXPECT_TRUE(fs::is_regular_file(dir.path / "tiny" / "reconstruct" / "scan.ply"));
  EXPECT_FALSE(fs::exists(dir.path / "tiny" / "register"));

  // The same tetrahedron in metres with its scale: converted to mm in reconstruct/scan.ply (the
  // copy in capture/ as given), and the registration sees the same 10 mm tetrahedron.
  WriteTextAtomically(dir.path / "tiny_m.obj", "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  c.scan_mesh = (dir.path / "tiny_m.obj").string();
  c.scan_mesh_scale = 1000;
  ScanSession metres = ScanSession::Create(dir.path / "tiny_m", c);
  try {
    metres.Run();
    ADD_FAILURE() << "a tetrahedron was registered";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("17.3"), std::string::npos) << "its size in mm: " << e.what();
  }
  EXPECT_EQ(ReadTextFile(dir.path / "tiny_m" / "capture" / "scan.obj"), ReadTextFile(dir.path / "tiny_m.obj"));
  EXPECT_NEAR(ReadMesh(dir.path / "tiny_m" / "reconstruct" / "scan.ply").V.maxCoeff(), 10.0, 1e-9);
  EXPECT_EQ(ReadJson(dir.path / "tiny_m" / "reconstruct" / "report.json")["scale_to_mm"], 1000);
}

}  // namespace
}  // namespace hs::station
