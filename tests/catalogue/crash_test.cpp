// Kill a writer at random points (SIGKILL, no cleanup) and check what a restart sees.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "catalogue/catalogue.h"
#include "core/file_util.h"
#include "tests/catalogue/test_dir.h"

namespace hs::catalogue {
namespace {
namespace fs = std::filesystem;

constexpr int kScansWanted = 400;

// The work of one "capture job": scans are written file first (atomically), then
// their row; every 25 scans a model version is built from the scans so far.
// Resumable: it continues from what the catalogue already has.
void RunJob(Catalogue& c, int64_t job_id, const Account& tech, int64_t session_id, int notify_fd) {
  c.UpdateJob(job_id, "running", 0, "");
  int written = 0;
  for (int have = static_cast<int>(c.ListScans().size()); have < kScansWanted; ++have, ++written) {
    const std::string rel = "captures/scan_" + std::to_string(have);
    fs::remove_all(c.data_dir() / rel);  // a leftover from a killed attempt
    EnsureDirectory(c.data_dir() / rel);
    WriteTextAtomically(c.data_dir() / rel / "mesh.obj", std::string(2000 + have, 'v'));
    const Scan s = c.AddScan(session_id, rel, ChecksumPath(c.data_dir() / rel), rel + "/mesh.obj");
    c.Audit(tech, "scan.add", s.subject_id, s.opaque_id);
    // Derived from what the catalogue holds, so a kill between the scan and its model is caught up on resume.
    while (c.ListModels().size() < c.ListScans().size() / 25) {
      const int v = c.NextModelVersion();
      const fs::path tmp = c.data_dir() / "models" / ("tmp_v" + std::to_string(v));
      fs::remove_all(tmp);
      EnsureDirectory(tmp);
      WriteTextAtomically(tmp / "model.json", std::string(5000, 'm'));
      const fs::path final_dir = c.data_dir() / "models" / ("v" + std::to_string(v));
      fs::remove_all(final_dir);  // an orphan of a kill between rename and commit
      fs::rename(tmp, final_dir);
      std::vector<int64_t> ids;
      for (const Scan& x : c.ListScans()) ids.push_back(x.id);
      c.AddModel(v, "models/v" + std::to_string(v), {{"n", ids.size()}}, ids);
    }
    c.UpdateJob(job_id, "running", double(have + 1) / kScansWanted, "scan " + std::to_string(have + 1));
    if (notify_fd >= 0 && written == 20) {
      const char x = 1;
      (void)!write(notify_fd, &x, 1);
    }
  }
  c.UpdateJob(job_id, "done", 1, "");
}

void CheckConsistent(Catalogue& c) {
  ASSERT_EQ(c.IntegrityCheck(), "ok");
  for (const Scan& s : c.ListScans()) {
    ASSERT_TRUE(fs::exists(c.data_dir() / s.mesh_path)) << s.mesh_path;
    EXPECT_EQ(ChecksumPath(c.data_dir() / s.path), s.checksum) << s.path;
  }
  for (const Model& m : c.ListModels()) {
    EXPECT_TRUE(fs::exists(c.data_dir() / m.path / "model.json")) << m.path;
    EXPECT_EQ(m.parameters["n"].get<size_t>(), m.scan_ids.size()) << "lineage rows of v" << m.version;
  }
}

TEST(CatalogueCrash, KilledWriterLeavesConsistentCatalogueAndResumableJob) {
  TempDir dir("cat_crash");
  int64_t job_id = 0, session_id = 0;
  Account tech;
  {
    Catalogue c(dir.path);
    tech = c.CreateAccount("tech", "technician1", Role::kTechnician);
    const Subject s = c.GetOrCreateSubject("P-CRASH", Consent::kGiven, tech);
    session_id = c.StartScanSession(s.id, tech).id;
    job_id = c.CreateJob("capture", {{"session", session_id}}, tech, session_id).id;
  }
  // Three kills at different points of the loop, each followed by a restart.
  for (int round = 0; round < 3; ++round) {
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      close(fds[0]);
      try {
        Catalogue c(dir.path);
        c.RequeueJob(job_id);  // not on the first round: the job is "queued" then
      } catch (...) {
      }
      try {
        Catalogue c(dir.path);
        RunJob(c, job_id, tech, session_id, fds[1]);
      } catch (const std::exception& e) {
        fprintf(stderr, "writer: %s\n", e.what());
        _exit(1);
      }
      _exit(0);
    }
    close(fds[1]);
    char x = 0;
    ASSERT_EQ(read(fds[0], &x, 1), 1) << "child did not start writing";
    close(fds[0]);
    std::this_thread::sleep_for(std::chrono::milliseconds(10 + 37 * round));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the writer finished before it was killed; make the loop longer";

    Catalogue c(dir.path);
    CheckConsistent(c);
    const int scans = static_cast<int>(c.ListScans().size());
    EXPECT_GT(scans, 20 * (round + 1));
    EXPECT_LT(scans, kScansWanted);
    const RecoveryReport r = c.MarkInterruptedWork();
    EXPECT_EQ(r.interrupted_jobs, 1);
    EXPECT_EQ(c.FindJob(job_id)->state, "interrupted");
  }
  // Resume in-process to the end.
  Catalogue c(dir.path);
  const Job resumed = c.RequeueJob(job_id);
  EXPECT_EQ(resumed.attempts, 4);
  RunJob(c, job_id, tech, session_id, -1);
  CheckConsistent(c);
  EXPECT_EQ(static_cast<int>(c.ListScans().size()), kScansWanted);
  EXPECT_EQ(c.FindJob(job_id)->state, "done");
  EXPECT_EQ(c.ListModels().size(), static_cast<size_t>(kScansWanted / 25));
}

}  // namespace
}  // namespace hs::catalogue
