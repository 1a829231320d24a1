#include "core/file_util.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace hs {
namespace {

namespace fs = std::filesystem;

fs::path FreshTempFolder(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("hs_file_util_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(FileUtilTest, JsonRoundTrip) {
  const fs::path dir = FreshTempFolder("json");
  WriteJson(dir / "a.json", {{"x", 1.5}, {"name", "hand"}});
  const auto j = ReadJson(dir / "a.json");
  EXPECT_EQ(j["name"], "hand");
  EXPECT_DOUBLE_EQ(j["x"].get<double>(), 1.5);
}

TEST(FileUtilTest, FailedWriteKeepsOldContentsAndLeavesNoTemporary) {
  const fs::path dir = FreshTempFolder("atomic");
  WriteTextAtomically(dir / "report.json", "old");
  EXPECT_THROW(WriteFileAtomically(dir / "report.json",
                                   [](std::ostream& out) {
                                     out << "half";
                                     throw InputError("simulated failure");
                                   }),
               InputError);
  EXPECT_EQ(ReadTextFile(dir / "report.json"), "old");
  int files = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1);
}

TEST(FileUtilTest, MalformedJsonNamesTheFile) {
  const fs::path dir = FreshTempFolder("bad");
  WriteTextAtomically(dir / "broken.json", "{\"a\": ");
  try {
    ReadJson(dir / "broken.json");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("broken.json"), std::string::npos);
  }
}

TEST(FileUtilTest, MissingFileNamesTheFile) {
  try {
    ReadTextFile("/nonexistent/handstation/file.txt");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/handstation/file.txt"), std::string::npos);
  }
}

}  // namespace
}  // namespace hs
