#include "reconstruct/colmap_runner.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/file_util.h"

extern char** environ;

namespace hs::reconstruct {
namespace fs = std::filesystem;

namespace {

fs::path FindExecutable(const std::string& name) {
  if (name.find('/') != std::string::npos) return fs::path(name);
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path ? path : "/usr/bin:/bin");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return {};
}

struct ProcessResult {
  int exit_code = 0;
  bool timed_out = false;
  double seconds = 0;
};

// Spawns argv with stdout and stderr into `log`, waits at most `timeout` seconds.
ProcessResult Spawn(const std::vector<std::string>& argv, const fs::path& log, double timeout) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP);  // own group: a kill takes its children too
  posix_spawnattr_setpgroup(&attr, 0);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  // COLMAP links Qt; without a display it must not try to open one.
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e)
    if (std::string(*e).rfind("QT_QPA_PLATFORM=", 0) != 0) env_strings.emplace_back(*e);
  env_strings.emplace_back("QT_QPA_PLATFORM=offscreen");
  std::vector<char*> env;
  for (auto& s : env_strings) env.push_back(s.data());
  env.push_back(nullptr);

  const auto start = std::chrono::steady_clock::now();
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, args[0], &actions, &attr, args.data(), env.data());
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) throw InputError(Concat("cannot start ", argv[0], ": ", std::strerror(rc)));

  ProcessResult result;
  int status = 0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (elapsed > timeout) {
      ::kill(-pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      result.timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(elapsed < 1 ? 2 : 20));
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  return result;
}

}  // namespace

void ColmapRunnerOptions::Check() const {
  if (executable.empty()) throw InputError("colmap: executable must not be empty");
  if (!(timeout_seconds > 0)) throw InputError(Concat("colmap: timeout_seconds must be > 0 (got ", timeout_seconds, ")"));
}

std::string TailOfFile(const fs::path& file, int lines) {
  std::ifstream in(file);
  std::deque<std::string> tail;
  std::string line;
  while (std::getline(in, line)) {
    tail.push_back(line);
    if (static_cast<int>(tail.size()) > lines) tail.pop_front();
  }
  std::string out;
  for (const auto& l : tail) out += "  | " + l + "\n";
  return out;
}

ColmapRunner::ColmapRunner(ColmapRunnerOptions options) : options_(std::move(options)) {
  options_.Check();
  executable_ = FindExecutable(options_.executable);
  if (executable_.empty() || ::access(executable_.c_str(), X_OK) != 0)
    throw InputError(Concat("colmap: executable '", options_.executable,
                            "' not found (install Debian's colmap package or pass its path)"));
  const fs::path log = fs::temp_directory_path() / Concat("handstation-colmap-help-", ::getpid(), ".log");
  const ProcessResult r = Spawn({executable_.string(), "help"}, log, 30);
  std::ifstream in(log);
  std::string line;
  while (std::getline(in, line))
    if (line.find("COLMAP") != std::string::npos || line.find("CUDA") != std::string::npos) version_ += line + " ";
  fs::remove(log);
  if (r.exit_code != 0 || version_.empty())
    throw InputError(Concat("colmap: '", executable_.string(), " help' failed (exit ", r.exit_code, ")"));
  while (!version_.empty() && version_.back() == ' ') version_.pop_back();
  has_cuda_ = version_.find("with CUDA") != std::string::npos;
}

ColmapStep ColmapRunner::Run(const std::string& command,
                             const std::vector<std::pair<std::string, std::string>>& options,
                             const fs::path& log_dir) const {
  EnsureDirectory(log_dir);
  ColmapStep step;
  step.command = command;
  step.log = log_dir / (command + ".log");
  std::vector<std::string> argv{executable_.string(), command};
  for (const auto& [key, value] : options) {
    step.arguments.push_back("--" + key);
    step.arguments.push_back(value);
  }
  argv.insert(argv.end(), step.arguments.begin(), step.arguments.end());
  const ProcessResult r = Spawn(argv, step.log, options_.timeout_seconds);
  step.seconds = r.seconds;
  step.exit_code = r.exit_code;
  if (r.timed_out)
    throw InputError(Concat("colmap ", command, ": killed after ", options_.timeout_seconds, " s (log ",
                            step.log.string(), ")\n", TailOfFile(step.log)));
  if (r.exit_code != 0)
    throw InputError(Concat("colmap ", command, ": exit status ", r.exit_code, " (log ", step.log.string(), ")\n",
                            TailOfFile(step.log)));
  return step;
}

}  // namespace hs::reconstruct
