#pragma once
// Child processes that die with the station: COLMAP's steps, Chromium printing a report.
//
// RunChild forks and execs argv in its own process group (a timeout kills the group) with
// PR_SET_PDEATHSIG(SIGKILL), so a SIGKILLed station takes the child with it. The kernel sends
// that signal when the *thread* that forked ends; RunChild waits for the child on the calling
// thread, so that thread outlives it. Children the child starts itself do not inherit the
// death signal: for them the pid file (`<log>.child.pid`: group id and start time, removed when the
// child has ended) lets the next run kill the group left behind (KillStaleChildren).
//
//   ChildResult r = RunChild({"/usr/bin/colmap", "help"}, {.log = dir / "help.log", .timeout_seconds = 30});
#include <filesystem>
#include <string>
#include <vector>

namespace hs {

struct ChildOptions {
  std::filesystem::path log{};           // stdout + stderr (truncated); its folder must exist
  double timeout_seconds = 600;          // the group is SIGKILLed after this
  std::vector<std::string> environment{};  // "NAME=value" entries set on top of this process's environment
};

struct ChildResult {
  int exit_code = 0;  // 128 + signal when killed
  bool timed_out = false;
  double seconds = 0;
};

// InputError naming argv[0] when it cannot be started (not found, not executable: exit code 127
// from the child is reported as such).
ChildResult RunChild(const std::vector<std::string>& argv, const ChildOptions& options);

// The pid file RunChild writes beside `log` while the child runs.
std::filesystem::path ChildPidFile(const std::filesystem::path& log);

// For every pid file RunChild left under `folder` (its station was killed): SIGKILLs the
// processes of that group still running (those started after its leader) and waits for them to
// end, then removes the pid file. Returns how many processes were killed; InputError naming the
// pids when they are still running after `wait_seconds`.
int KillStaleChildren(const std::filesystem::path& folder, double wait_seconds = 10);

// The live (not zombie) processes of process group `pgid` started no earlier than `min_start`
// (clock ticks since boot, /proc/<pid>/stat field 22; 0: any).
std::vector<int> ProcessGroupMembers(int pgid, unsigned long long min_start = 0);

}  // namespace hs
