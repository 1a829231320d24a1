// The real chain killed: `handstation scan` gets SIGKILL (no cleanup) while it
// captures and again while it reconstructs; each restart must find a readable
// session, redo only the interrupted stage onwards and lose nothing finished.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <optional>
#include <thread>

#include "core/file_util.h"
#include "core/mesh_io.h"
#include "tests/catalogue/test_dir.h"
#include "tests/station/station_test_util.h"

namespace hs::station {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

// A new session with `model`, or (no model) the session resumed as its
// session.json fixes it. Its output goes to `log`.
pid_t StartScan(const fs::path& session, const fs::path& log, const fs::path& model = {}) {
  const std::string configuration =
      model.empty() ? std::string()
                    : Concat(" --model ", model.string(), " --rig ", HS_SOURCE_DIR, "/config/rigs/sim-50.yaml",
                             " --patient P-0077 --no-colmap --no-pdf --components 8");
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

TEST(ScanSession, KilledDuringCaptureAndReconstructionResumesWithNothingLost) {
  TempDir dir("scan_session_kill");
  const fs::path model = BuildModel(dir.path);
  const fs::path session = dir.path / "session";

  // 1. Killed two seconds into the capture: the session file still reads, the
  //    capture is marked running, and no finished-looking capture folder exists.
  const fs::path log = dir.path / "scan.log";
  ASSERT_TRUE(KillDuring(StartScan(session, log, model), session, "capture", 2.0)) << ReadTextFile(log);
  EXPECT_EQ(StageState(session, "capture"), "running");
  EXPECT_FALSE(fs::exists(session / "capture"));

  // 2. Restarted and killed three seconds into the reconstruction: capture and
  //    quality gate are done and complete.
  ASSERT_TRUE(KillDuring(StartScan(session, log), session, "reconstruct", 3.0)) << ReadTextFile(log);
  EXPECT_EQ(StageState(session, "capture"), "done");
  EXPECT_EQ(StageState(session, "quality"), "done");
  EXPECT_EQ(StageState(session, "reconstruct"), "running");
  EXPECT_FALSE(fs::exists(session / "reconstruct"));
  const fs::path set = session / "capture" / "set";
  int frames = 0;
  for (const auto& e : fs::directory_iterator(set)) frames += e.path().extension() == ".png";
  EXPECT_EQ(frames, 50);
  const auto captured = fs::last_write_time(set);
  const std::string capture_report = ReadTextFile(session / "capture" / "report.json");

  // 3. Restarted to the end: the chain finishes from the reconstruction on, the
  //    capture is the one taken before the kill, no partial folder is left.
  const pid_t pid = StartScan(session, log);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status << "\n" << ReadTextFile(log);
  const json state = ReadJson(session / "session.json");
  for (const auto& [stage, s] : state["stages"].items()) EXPECT_EQ(s["state"], "done") << stage;
  EXPECT_EQ(fs::last_write_time(set), captured);
  EXPECT_EQ(ReadTextFile(session / "capture" / "report.json"), capture_report);
  for (const auto& e : fs::directory_iterator(session)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".partial"), std::string::npos) << name;
  }
  EXPECT_GT(ReadMesh(session / "reconstruct" / "scan.ply").NumVertices(), 10000);
  EXPECT_TRUE(fs::is_regular_file(session / "export" / "report.html"));
}

}  // namespace
}  // namespace hs::station
