#include "reconstruct/colmap_runner.h"

#include <unistd.h>

#include <cstdlib>
#include <deque>
#include <fstream>
#include <sstream>

#include "core/child_process.h"
#include "core/error.h"
#include "core/file_util.h"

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

// COLMAP links Qt; without a display it must not try to open one. The child dies with the
// station (core/child_process.h); its pid file beside the log lets a resumed run kill what a
// killed one left.
ChildResult Spawn(const std::vector<std::string>& argv, const fs::path& log, double timeout) {
  return RunChild(argv, {.log = log, .timeout_seconds = timeout, .environment = {"QT_QPA_PLATFORM=offscreen"}});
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
  const ChildResult r = Spawn({executable_.string(), "help"}, log, 30);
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
  const ChildResult r = Spawn(argv, step.log, options_.timeout_seconds);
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
