// Child processes that die with the station (core/child_process.h) and the folder locks
// (core/file_lock.h), with real processes: fork, kill, /proc.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <functional>
#include <memory>
#include <thread>

#include "core/child_process.h"
#include "core/error.h"
#include "core/file_lock.h"
#include "core/file_util.h"
#include "tests/catalogue/test_dir.h"
#include "tests/process_watch.h"

namespace hs {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;

using hs::testing::Alive;
using hs::testing::WaitFor;

void ExpectMessage(const std::function<void()>& f, const std::string& part) {
  try {
    f();
    ADD_FAILURE() << "no InputError (expected one with '" << part << "')";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST(RunChild, ReportsExitTimeoutAndWhatCannotStartAndLeavesNothingRunning) {
  TempDir dir("child_run");
  const fs::path log = dir.path / "step.log";
  const fs::path left = dir.path / "left.pid";
  // A child that starts one more process in its group and exits: that one is killed with the group.
  const ChildResult r = RunChild({"/bin/sh", "-c", Concat("sleep 600 & echo $! > ", left.string(), "; echo said $V; exit 3")},
                                 {.log = log, .environment = {"V=this"}});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_FALSE(r.timed_out);
  EXPECT_EQ(ReadTextFile(log), "said this\n");
  EXPECT_FALSE(fs::exists(ChildPidFile(log))) << "the pid file outlived the child";
  const int sleeper = std::stoi(ReadTextFile(left));
  EXPECT_TRUE(WaitFor([&] { return !Alive(sleeper); }, 30s)) << "a process of the child's group outlived it";
  const ChildResult slow = RunChild({"/bin/sleep", "600"}, {.log = log, .timeout_seconds = 0.2});
  EXPECT_TRUE(slow.timed_out);
  EXPECT_EQ(slow.exit_code, 128 + SIGKILL);
  ExpectMessage([&] { RunChild({"/nonexistent/colmap", "help"}, {.log = log}); }, "cannot start /nonexistent/colmap");
}

TEST(PidLockFile, AHeldLockIsRefusedNamingTheHolderAndAWaiterGetsItWhenTheHolderDies) {
  TempDir dir("pid_lock");
  const fs::path file = dir.path / "data" / "serve.lock";
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t holder = ::fork();
  if (holder == 0) {
    PidLockFile lock(file, "data folder D");
    (void)!::write(ready[1], "x", 1);
    ::pause();
    ::_exit(0);
  }
  char c = 0;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  ExpectMessage([&] { PidLockFile again(file, "data folder D"); },
                Concat("data folder D is in use by process ", holder, " (lock file ", file.string()));
  EXPECT_EQ(PidLockFile::HolderPid(file), holder);
  std::unique_ptr<PidLockFile> mine;
  std::thread waiter([&] { mine = std::make_unique<PidLockFile>(file, "data folder D", 60s); });
  ::kill(holder, SIGKILL);  // however the holder ends, the kernel lets go of its lock
  ::waitpid(holder, nullptr, 0);
  waiter.join();
  ASSERT_TRUE(mine);
  EXPECT_EQ(PidLockFile::HolderPid(file), ::getpid());
  ExpectMessage([&] { PidLockFile twice(file, "data folder D"); }, Concat("in use by process ", ::getpid()));  // this process too
  mine->Release();
  PidLockFile after(file, "data folder D");
}

TEST(DirectoryLock, OneRunAtATimeAndNothingWrittenIntoTheFolder) {
  TempDir dir("dir_lock");
  {
    DirectoryLock first(dir.path, "scan session S");
    ExpectMessage([&] { DirectoryLock second(dir.path, "scan session S"); }, "scan session S is in use by another run");
  }
  DirectoryLock again(dir.path, "scan session S");
  EXPECT_TRUE(fs::is_empty(dir.path));
  ExpectMessage([&] { DirectoryLock none(dir.path / "missing", "scan session M"); }, "scan session M: cannot open");
}

}  // namespace
}  // namespace hs
