// COLMAP dies with the station: a step of ColmapRunner (here a stand-in binary,
// fake_colmap.sh) run by a process that is then SIGKILLed is gone within a second, and a
// process the step left in its group is killed by the next run before it reuses the folder.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "core/child_process.h"
#include "core/error.h"
#include "core/file_util.h"
#include "reconstruct/colmap_runner.h"
#include "tests/catalogue/test_dir.h"
#include "tests/process_watch.h"

namespace hs::reconstruct {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

using hs::testing::Alive;
using hs::testing::WaitFor;

// A stand-in station: a child process that runs one COLMAP step into `work` and blocks in it.
pid_t StartStation(const fs::path& work) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    try {
      const ColmapRunner colmap({.executable = HS_FAKE_COLMAP});
      colmap.Run("feature_extractor", {{"database_path", (work / "database.db").string()}}, work);
    } catch (...) {
    }
    ::_exit(1);
  }
  return pid;
}

struct Killed {
  int colmap = 0;  // the pid the stand-in wrote
  Clock::time_point died;
};

// Starts a station whose step runs in `mode`, waits for the step, SIGKILLs the station.
Killed RunAndKill(const fs::path& work, const std::string& mode) {
  const fs::path pid_file = work.parent_path() / "colmap.pid";
  ::setenv("HS_FAKE_COLMAP_PID", pid_file.c_str(), 1);
  ::setenv("HS_FAKE_COLMAP_MODE", mode.c_str(), 1);
  const pid_t station = StartStation(work);
  Killed k;
  EXPECT_TRUE(WaitFor([&] { return fs::exists(pid_file); }, 60s)) << "the step did not start";
  k.colmap = std::stoi(ReadTextFile(pid_file));
  EXPECT_TRUE(Alive(k.colmap));
  EXPECT_TRUE(fs::exists(ChildPidFile(work / "feature_extractor.log")));
  ::kill(station, SIGKILL);
  ::waitpid(station, nullptr, 0);
  k.died = Clock::now();
  return k;
}

class ColmapKill : public ::testing::Test {
 protected:
  // Orphaned grandchildren become this process's children: their end is seen here, not by init.
  void SetUp() override { ::prctl(PR_SET_CHILD_SUBREAPER, 1); }
  void TearDown() override {
    while (::waitpid(-1, nullptr, WNOHANG) > 0) {
    }
  }
};

TEST_F(ColmapKill, TheStepDiesWithItsStation) {
  TempDir dir("colmap_kill");
  const Killed k = RunAndKill(dir.path / "reconstruct.partial" / "work", "exec");
  ASSERT_TRUE(WaitFor([&] { return !Alive(k.colmap); }, 30s)) << "COLMAP outlived its station";
  EXPECT_LT(Clock::now() - k.died, 1s) << "COLMAP outlived its station by more than 1 s";
}

TEST_F(ColmapKill, AResumedRunKillsWhatTheKilledStepLeftInItsFolder) {
  TempDir dir("colmap_stale");
  const fs::path work = dir.path / "reconstruct.partial" / "work";
  const Killed k = RunAndKill(work, "background");  // the stand-in's own child: no death signal for it
  int leader = 0;
  std::ifstream(ChildPidFile(work / "feature_extractor.log")) >> leader;
  ASSERT_GT(leader, 1);
  ASSERT_TRUE(WaitFor([&] { return !Alive(leader); }, 30s)) << "the step outlived its station";
  EXPECT_TRUE(Alive(k.colmap)) << "the step's child in its group runs on";
  EXPECT_EQ(KillStaleChildren(dir.path / "reconstruct.partial"), 1);
  EXPECT_FALSE(Alive(k.colmap));
  EXPECT_FALSE(fs::exists(ChildPidFile(work / "feature_extractor.log")));
  EXPECT_EQ(KillStaleChildren(dir.path / "reconstruct.partial"), 0);
}

}  // namespace
}  // namespace hs::reconstruct
