// The fsync helpers. A power cut cannot be simulated here: these tests check that the
// helpers sync what exists, follow the rename, and name what is wrong; that the data
// survives a cut rests on fsync's contract (docs/STATION_WEB.md, reliability).
#include "core/durable.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include "core/error.h"
#include "core/file_util.h"

namespace hs {
namespace {

namespace fs = std::filesystem;

fs::path FreshFolder(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("hs_durable_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// The message of the InputError `f` throws ("" when it throws none).
template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Durable, SyncsFilesFoldersAndTrees) {
  const fs::path dir = FreshFolder("sync");
  WriteTextAtomically(dir / "stage.partial" / "a.json", "{}\n");
  WriteTextAtomically(dir / "stage.partial" / "sub" / "b.txt", "b");
  fs::create_symlink("/nonexistent/target", dir / "stage.partial" / "dangling");  // not followed
  EXPECT_NO_THROW(SyncFile(dir / "stage.partial" / "a.json"));
  EXPECT_NO_THROW(SyncDirectory(dir / "stage.partial"));
  EXPECT_NO_THROW(SyncTree(dir / "stage.partial"));
  EXPECT_NO_THROW(SyncTree(dir / "stage.partial" / "a.json"));  // a file is a tree of one
  fs::remove_all(dir);
}

TEST(Durable, MissingPathsAreNamed) {
  const fs::path dir = FreshFolder("missing");
  const fs::path missing = dir / "no_such_file.json";
  std::string e = ErrorOf([&] { SyncFile(missing); });
  EXPECT_NE(e.find("no_such_file.json"), std::string::npos) << e;
  EXPECT_NE(e.find("No such file"), std::string::npos) << e;
  e = ErrorOf([&] { SyncDirectory(dir / "no_such_folder"); });
  EXPECT_NE(e.find("folder"), std::string::npos) << e;
  EXPECT_NE(e.find("no_such_folder"), std::string::npos) << e;
  e = ErrorOf([&] { SyncTree(dir / "gone.partial"); });
  EXPECT_NE(e.find("gone.partial"), std::string::npos) << e;
  // A file where a folder is expected: open(O_DIRECTORY) refuses it.
  WriteTextAtomically(dir / "plain.txt", "x");
  e = ErrorOf([&] { SyncDirectory(dir / "plain.txt"); });
  EXPECT_NE(e.find("plain.txt"), std::string::npos) << e;
  EXPECT_NE(e.find("Not a directory"), std::string::npos) << e;
  fs::remove_all(dir);
}

TEST(Durable, RenameDurablyMovesAFinishedFolder) {
  const fs::path dir = FreshFolder("rename");
  WriteTextAtomically(dir / "models" / "tmp_job7" / "model.json", "{\"v\": 1}\n");
  RenameDurably(dir / "models" / "tmp_job7", dir / "models" / "v1");
  EXPECT_FALSE(fs::exists(dir / "models" / "tmp_job7"));
  EXPECT_EQ(ReadTextFile(dir / "models" / "v1" / "model.json"), "{\"v\": 1}\n");
  // Across folders: both folders are synced.
  EnsureDirectory(dir / "exports");
  RenameDurably(dir / "models" / "v1", dir / "exports" / "v1");
  EXPECT_TRUE(fs::is_regular_file(dir / "exports" / "v1" / "model.json"));

  // A missing source names it and changes nothing.
  std::string e = ErrorOf([&] { RenameDurably(dir / "models" / "tmp_job8", dir / "models" / "v2"); });
  EXPECT_NE(e.find("tmp_job8"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(dir / "models" / "v2"));
  // Onto a folder that is not empty: refused, naming both, the source left as it was.
  WriteTextAtomically(dir / "models" / "tmp_job9" / "a.txt", "a");
  WriteTextAtomically(dir / "models" / "v3" / "b.txt", "b");
  e = ErrorOf([&] { RenameDurably(dir / "models" / "tmp_job9", dir / "models" / "v3"); });
  EXPECT_NE(e.find("cannot rename"), std::string::npos) << e;
  EXPECT_NE(e.find("tmp_job9"), std::string::npos) << e;
  EXPECT_NE(e.find("v3"), std::string::npos) << e;
  EXPECT_EQ(ReadTextFile(dir / "models" / "tmp_job9" / "a.txt"), "a");
  fs::remove_all(dir);
}

TEST(Durable, AtomicWriteLeavesOnlyTheFile) {
  const fs::path dir = FreshFolder("atomic");
  for (int i = 0; i < 3; ++i) WriteTextAtomically(dir / "session.json", std::to_string(i));
  EXPECT_EQ(ReadTextFile(dir / "session.json"), "2");
  int entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++entries;
  EXPECT_EQ(entries, 1);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hs
