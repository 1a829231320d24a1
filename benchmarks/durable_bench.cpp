// What durability costs (core/durable.h): the files of a scan stage and of a model version,
// and catalogue commits, written as before (no fsync; catalogue synchronous = NORMAL) and as
// now (fsync of each file and folder before the rename, then the folder; synchronous = FULL).
//   ninja -C build durable_bench && build/benchmarks/durable_bench
// The files go to $HS_BENCH_DIR, else the system temp folder: it must be on the station's
// disk (a tmpfs makes fsync free). Sizes are the station's: a sim-50 capture set is 50
// images of about 216 KiB (10.8 MB, docs/BENCHMARKS.md); a rebuilt model version is
// model.hsm (~10 MiB for 12 scans), evaluation.json, curves.csv and three PNG plots.
#include <benchmark/benchmark.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "catalogue/catalogue.h"
#include "core/durable.h"
#include "core/error.h"
#include "core/file_util.h"

namespace hs {
namespace {

namespace fs = std::filesystem;

fs::path BenchDir() {
  const char* env = std::getenv("HS_BENCH_DIR");
  const fs::path dir = fs::path(env && *env ? env : fs::temp_directory_path().c_str()) /
                       ("hs_durable_bench_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

std::string RandomBytes(size_t n) {
  std::mt19937_64 rng(n);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng());
  return s;
}

// WriteFileAtomically as it was before the fsyncs: temporary, flush, rename.
void WriteUnsynced(const fs::path& path, const std::string& bytes) {
  const fs::path tmp = path.string() + ".tmp-1";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) throw InputError(Concat("writing ", tmp, " failed"));
  }
  fs::rename(tmp, path);
}

struct FolderSpec {
  std::vector<std::pair<std::string, std::string>> files;  // name, contents
  size_t Bytes() const {
    size_t n = 0;
    for (const auto& f : files) n += f.second.size();
    return n;
  }
};

const FolderSpec& CaptureStage() {
  static const FolderSpec spec = [] {
    FolderSpec s;
    for (int i = 0; i < 50; ++i) s.files.emplace_back(Concat("cam", i < 10 ? "0" : "", i, ".png"), RandomBytes(216 << 10));
    s.files.emplace_back("metadata.json", RandomBytes(12 << 10));
    return s;
  }();
  return spec;
}

const FolderSpec& ModelVersion() {
  static const FolderSpec spec = [] {
    FolderSpec s;
    s.files.emplace_back("model.hsm", RandomBytes(10 << 20));
    s.files.emplace_back("evaluation.json", RandomBytes(16 << 10));
    s.files.emplace_back("curves.csv", RandomBytes(1 << 10));
    for (const char* plot : {"compactness.png", "generalization.png", "specificity.png"})
      s.files.emplace_back(plot, RandomBytes(40 << 10));
    return s;
  }();
  return spec;
}

// One finished folder: its files written into "<name>.partial", then renamed to <name>.
// range(0): 0 as before (no fsync), 1 as now (WriteFileAtomically + RenameDurably).
void WriteFolder(benchmark::State& state, const FolderSpec& spec, const std::string& name) {
  const bool synced = state.range(0) != 0;
  const fs::path dir = BenchDir();
  const fs::path partial = dir / (name + ".partial"), final_dir = dir / name;
  for (auto _ : state) {
    state.PauseTiming();
    fs::remove_all(final_dir);
    fs::remove_all(partial);
    fs::create_directories(partial);
    ::sync();  // each iteration starts with nothing dirty
    state.ResumeTiming();
    for (const auto& [file, bytes] : spec.files) {
      if (synced)
        WriteFileAtomically(partial / file, [&](std::ostream& out) { out.write(bytes.data(), static_cast<std::streamsize>(bytes.size())); });
      else
        WriteUnsynced(partial / file, bytes);
    }
    if (synced)
      RenameDurably(partial, final_dir);
    else
      fs::rename(partial, final_dir);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * spec.Bytes()));
  state.SetLabel(synced ? "fsync (now)" : "no fsync (before)");
  fs::remove_all(dir);
}

void BM_CaptureStageFolder(benchmark::State& state) { WriteFolder(state, CaptureStage(), "capture"); }
void BM_ModelVersionFolder(benchmark::State& state) { WriteFolder(state, ModelVersion(), "v1"); }

// 100 commits on a WAL database as the catalogue opens it, each one small UPDATE (a job's
// progress); range(0): the synchronous level, 1 NORMAL (before), 2 FULL (now).
void BM_SqliteCommits(benchmark::State& state) {
  const fs::path dir = BenchDir();
  sqlite3* db = nullptr;
  if (sqlite3_open((dir / "bench.sqlite").c_str(), &db) != SQLITE_OK) throw InputError("cannot open bench.sqlite");
  auto exec = [&](const std::string& sql) {
    if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK)
      throw InputError(Concat(sql, ": ", sqlite3_errmsg(db)));
  };
  exec("PRAGMA journal_mode = WAL");
  exec(Concat("PRAGMA synchronous = ", state.range(0)));
  exec("CREATE TABLE IF NOT EXISTS jobs(id INTEGER PRIMARY KEY, progress REAL, message TEXT, updated_utc TEXT)");
  exec("INSERT OR REPLACE INTO jobs VALUES(1, 0, '', '')");
  int n = 0;
  for (auto _ : state)
    for (int i = 0; i < 100; ++i)
      exec(Concat("BEGIN; UPDATE jobs SET progress = ", ++n % 100 / 100.0,
                  ", message = 'posture corrected', updated_utc = '2026-12-14T08:00:00Z' WHERE id = 1; COMMIT"));
  sqlite3_close(db);
  state.SetItemsProcessed(state.iterations() * 100);
  state.SetLabel(state.range(0) == 2 ? "FULL (now)" : "NORMAL (before)");
  fs::remove_all(dir);
}

// The same through the catalogue itself (synchronous = FULL): 100 Catalogue::UpdateJob calls.
void BM_CatalogueUpdateJob(benchmark::State& state) {
  const fs::path dir = BenchDir();
  {
    catalogue::Catalogue c(dir, {catalogue::CatalogueOptions::PasswordCost::kTestOnly});
    const catalogue::Account a = c.CreateAccount("bench", "bench-password", catalogue::Role::kCurator);
    const int64_t job = c.CreateJob("rebuild", nlohmann::json::object(), a, 0).id;
    int n = 0;
    for (auto _ : state)
      for (int i = 0; i < 100; ++i) c.UpdateJob(job, "running", ++n % 100 / 100.0, "posture corrected");
  }
  state.SetItemsProcessed(state.iterations() * 100);
  fs::remove_all(dir);
}

BENCHMARK(BM_CaptureStageFolder)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2);
BENCHMARK(BM_ModelVersionFolder)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2);
BENCHMARK(BM_SqliteCommits)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2);
BENCHMARK(BM_CatalogueUpdateJob)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2);

}  // namespace
}  // namespace hs

BENCHMARK_MAIN();
