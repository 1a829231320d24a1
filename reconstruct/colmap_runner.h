#pragma once
// Runs the COLMAP command-line binary as a subprocess (its real file formats,
// its real database), one step at a time, each with its log and wall time.
//
//   ColmapRunner colmap;                        // finds `colmap` on PATH
//   ColmapStep step = colmap.Run("feature_extractor", {{"database_path", db}, ...}, log_dir);
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace hs::reconstruct {

struct ColmapRunnerOptions {
  std::string executable = "colmap";  // a path, or a name looked up on PATH
  double timeout_seconds = 600;       // per step; the step is killed after this
  void Check() const;
};

struct ColmapStep {
  std::string command;
  std::vector<std::string> arguments;  // as passed, "--key value" pairs flattened
  std::filesystem::path log;           // stdout + stderr of the step
  double seconds = 0;
  int exit_code = 0;
};

class ColmapRunner {
 public:
  // InputError when the executable is not found or does not run.
  explicit ColmapRunner(ColmapRunnerOptions options = {});

  // COLMAP's own banner, e.g. "COLMAP 3.8 -- Structure-from-Motion ... without CUDA".
  const std::string& version() const { return version_; }
  // True when the binary was built with CUDA (dense patch-match stereo needs it).
  bool has_cuda() const { return has_cuda_; }
  const std::filesystem::path& executable() const { return executable_; }

  // Runs `colmap <command> --key value ...`, output into <log_dir>/<command>.log.
  // Throws InputError with the command, exit status and the log's last lines
  // when the step fails or times out.
  ColmapStep Run(const std::string& command, const std::vector<std::pair<std::string, std::string>>& options,
                 const std::filesystem::path& log_dir) const;

 private:
  ColmapRunnerOptions options_;
  std::filesystem::path executable_;
  std::string version_;
  bool has_cuda_ = false;
};

// The last `lines` lines of a text file (for error messages).
std::string TailOfFile(const std::filesystem::path& file, int lines = 15);

}  // namespace hs::reconstruct
