#pragma once
// Shared helpers for the capture tests.
#include <filesystem>
#include <random>
#include <string>

namespace hs::capture::testing {

// The rig files of config/rigs (HS_SOURCE_DIR: the test binary's compile definition).
#ifdef HS_SOURCE_DIR
inline const std::filesystem::path kRigs = std::filesystem::path(HS_SOURCE_DIR) / "config" / "rigs";
#endif

// A fresh folder under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / ("hs_capture_test_" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace hs::capture::testing
