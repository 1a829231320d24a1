#include "core/child_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/file_util.h"

extern char** environ;

namespace hs {
namespace fs = std::filesystem;

namespace {

struct ProcStat {
  int pgid = 0;
  char state = '?';
  unsigned long long start = 0;  // clock ticks after boot
};

// /proc/<pid>/stat, false when the process is gone.
bool ReadProcStat(int pid, ProcStat* out) {
  std::ifstream in(Concat("/proc/", pid, "/stat"));
  std::string line;
  if (!std::getline(in, line)) return false;
  const size_t paren = line.rfind(')');  // the command name may hold spaces and parentheses
  if (paren == std::string::npos) return false;
  std::istringstream fields(line.substr(paren + 1));
  std::string f;
  for (int i = 3; i <= 22 && fields >> f; ++i) {  // fields 3 (state) to 22 (starttime)
    if (i == 3) out->state = f[0];
    if (i == 5) out->pgid = std::atoi(f.c_str());
    if (i == 22) out->start = std::stoull(f);
  }
  return true;
}

}  // namespace

fs::path ChildPidFile(const fs::path& log) { return log.string() + ".child.pid"; }

ChildResult RunChild(const std::vector<std::string>& argv, const ChildOptions& options) {
  HS_CHECK(!argv.empty(), "no program to run");
  HS_CHECK(options.timeout_seconds > 0, "timeout_seconds=", options.timeout_seconds);
  // Everything the child needs is made before the fork: after it only async-signal-safe calls.
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string entry(*e);
    bool replaced = false;
    for (const std::string& set : options.environment)
      replaced = replaced || entry.compare(0, set.find('=') + 1, set, 0, set.find('=') + 1) == 0;
    if (!replaced) env_strings.push_back(entry);
  }
  env_strings.insert(env_strings.end(), options.environment.begin(), options.environment.end());
  std::vector<char*> env;
  for (auto& s : env_strings) env.push_back(s.data());
  env.push_back(nullptr);
  const std::string log = options.log.string();
  int exec_pipe[2];  // close-on-exec: the child writes errno into it only when exec fails
  if (::pipe2(exec_pipe, O_CLOEXEC) != 0) throw InputError(Concat("cannot start ", argv[0], ": pipe: ", std::strerror(errno)));
  sigset_t none;
  sigemptyset(&none);
  const pid_t parent = ::getpid();

  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int e = errno;
    ::close(exec_pipe[0]);
    ::close(exec_pipe[1]);
    throw InputError(Concat("cannot start ", argv[0], ": fork: ", std::strerror(e)));
  }
  if (pid == 0) {
    ::setpgid(0, 0);                       // its own group: a kill takes the group's children too
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);    // dies with the forking thread (it waits below)
    if (::getppid() != parent) ::_exit(127);  // the station died before the line above
    ::sigprocmask(SIG_SETMASK, &none, nullptr);  // `serve` blocks SIGINT and SIGTERM for sigwait
    const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int in = ::open("/dev/null", O_RDONLY);
    if (out >= 0 && in >= 0 && ::dup2(out, 1) >= 0 && ::dup2(out, 2) >= 0 && ::dup2(in, 0) >= 0)
      ::execve(args[0], args.data(), env.data());
    const int e = errno;
    (void)!::write(exec_pipe[1], &e, sizeof e);
    ::_exit(127);
  }
  ::setpgid(pid, pid);  // also here, so the group exists before any kill below
  ::close(exec_pipe[1]);
  int exec_errno = 0;
  const ssize_t n = ::read(exec_pipe[0], &exec_errno, sizeof exec_errno);  // 0 bytes: exec succeeded
  ::close(exec_pipe[0]);
  const fs::path pid_file = ChildPidFile(options.log);
  ProcStat stat;
  if (n <= 0 && ReadProcStat(pid, &stat)) {
    std::ofstream(pid_file) << pid << " " << stat.start << "\n";  // for KillStaleChildren after a station kill
  }

  ChildResult result;
  siginfo_t info{};
  while (true) {
    info.si_pid = 0;  // not reaped yet (WNOWAIT): its pid, and so its group id, cannot be reused meanwhile
    if (::waitid(P_PID, pid, &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == pid) break;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (elapsed > options.timeout_seconds) {
      ::kill(-pid, SIGKILL);
      result.timed_out = true;
      ::waitid(P_PID, pid, &info, WEXITED | WNOWAIT);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(elapsed < 1 ? 2 : 20));
  }
  ::kill(-pid, SIGKILL);  // whatever it started and left running in its group
  int status = 0;
  ::waitpid(pid, &status, 0);
  std::error_code ec;
  fs::remove(pid_file, ec);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (n > 0) throw InputError(Concat("cannot start ", argv[0], ": ", std::strerror(exec_errno)));
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  return result;
}

std::vector<int> ProcessGroupMembers(int pgid, unsigned long long min_start) {
  std::vector<int> out;
  std::error_code ec;
  for (fs::directory_iterator it("/proc", ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    ProcStat s;
    const int pid = std::atoi(name.c_str());
    if (ReadProcStat(pid, &s) && s.pgid == pgid && s.state != 'Z' && s.start >= min_start) out.push_back(pid);
  }
  return out;
}

int KillStaleChildren(const fs::path& folder, double wait_seconds) {
  std::error_code ec;
  std::vector<fs::path> files;
  for (fs::recursive_directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec))
    if (it->path().filename().string().ends_with(".child.pid") && it->is_regular_file(ec)) files.push_back(it->path());
  int killed = 0;
  for (const fs::path& file : files) {
    int pgid = 0;
    unsigned long long start = 0;
    std::ifstream(file) >> pgid >> start;
    if (pgid > 1) {
      // Only members started no earlier than the recorded leader: a process that reused the
      // number later is not one of them unless its group id is that number too.
      std::vector<int> members = ProcessGroupMembers(pgid, start);
      for (int pid : members) ::kill(pid, SIGKILL);
      killed += static_cast<int>(members.size());
      const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_seconds);
      while (!(members = ProcessGroupMembers(pgid, start)).empty()) {
        if (std::chrono::steady_clock::now() > until) {
          std::string pids;
          for (int pid : members) pids += Concat(pids.empty() ? "" : ", ", pid);
          throw InputError(Concat("processes ", pids, " of an earlier run (", file.string(), ") still run ",
                                  wait_seconds, " s after SIGKILL"));
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    }
    fs::remove(file, ec);
  }
  return killed;
}

}  // namespace hs
