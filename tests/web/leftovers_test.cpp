// Leftovers of killed work on a real data folder: made by hand as kills leave them, then
// the server started on it (RemoveLeftovers runs in its constructor).
#include "web/leftovers.h"

#include "web/server.h"

#include <gtest/gtest.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <sstream>

#include "core/error.h"
#include "core/file_util.h"
#include "tests/catalogue/test_dir.h"

namespace hs::web {
namespace {
namespace fs = std::filesystem;
using catalogue::Role;
using namespace std::chrono_literals;

void Touch(const fs::path& file, const std::string& text = "x") {
  fs::create_directories(file.parent_path());
  WriteTextAtomically(file, text);
}

ServerOptions Options(const fs::path& data) {
  ServerOptions o;
  o.data_dir = data;
  o.ui_dir = HS_WEB_STATIC_DIR;
  o.catalogue.password_cost = catalogue::CatalogueOptions::PasswordCost::kTestOnly;
  return o;
}

// Makes a server on `data` (its constructor removes the leftovers) and returns what it logged on stderr.
std::string StartServer(const fs::path& data) {
  testing::internal::CaptureStderr();
  {
    Server server(Options(data), TestStages(20ms, 3));
  }
  return testing::internal::GetCapturedStderr();
}

bool Logged(const std::string& log, const std::string& line) { return log.find(line) != std::string::npos; }

TEST(Leftovers, AServerStartRemovesWhatNoJobCanUseAndKeepsTheRest) {
  TempDir dir("leftovers");
  const fs::path data = dir.path / "data";
  const fs::path outside = dir.path / "outside";
  Touch(outside / "precious.txt");
  int64_t rebuild_killed = 0, rebuild_failed = 0, rebuild_done = 0, capture_done = 0, s_killed = 0, s_failed = 0,
          s_scan = 0;
  {
    catalogue::Catalogue c(data, {catalogue::CatalogueOptions::PasswordCost::kTestOnly});
    const catalogue::Account tech = c.CreateAccount("tech", "tech-password", Role::kTechnician);
    const catalogue::Account cur = c.CreateAccount("cur", "cur-password", Role::kCurator);
    const catalogue::Subject subject = c.GetOrCreateSubject("S-001", catalogue::Consent::kGiven, tech);
    auto job = [&](const std::string& kind, int64_t session, const std::string& state) {
      const int64_t id = c.CreateJob(kind, nlohmann::json::object(), kind == "rebuild" ? cur : tech, session).id;
      c.UpdateJob(id, state, 0.5, "stage work");
      return id;
    };
    rebuild_killed = job("rebuild", 0, "running");  // as a kill leaves it: interrupted at the start
    rebuild_failed = job("rebuild", 0, "failed");
    rebuild_done = job("rebuild", 0, "done");
    s_killed = c.StartScanSession(subject.id, tech).id;
    s_failed = c.StartScanSession(subject.id, tech).id;
    s_scan = c.StartScanSession(subject.id, tech).id;
    job("capture", s_killed, "running");
    job("capture", s_failed, "failed");
    capture_done = job("capture", s_scan, "done");

    const std::string scan_dir = Concat("captures/session_", s_scan);
    Touch(data / scan_dir / "session.json");
    Touch(data / scan_dir / "session.json.tmp-123");  // checksummed with the scan's files: kept
    Touch(data / scan_dir / "export.partial" / "a.ply");
    const catalogue::Scan scan = c.AddScan(s_scan, scan_dir, catalogue::ChecksumPath(data / scan_dir), "");
    c.SetInTrainingSet(scan.id, true, cur);
    Touch(data / "models" / "v1" / "model.hsm");
    Touch(data / "models" / "v1" / "model.hsm.tmp-5");  // inside a model's folder: kept
    c.AddModel(1, "models/v1", {{"job_id", rebuild_done}}, {scan.id});
  }
  // What the kills and failures left.
  const auto tmp_job = [&](int64_t id) { return data / "models" / Concat("tmp_job", id); };
  Touch(tmp_job(rebuild_killed) / "model.hsm.tmp-42");
  Touch(tmp_job(rebuild_failed) / "model.hsm");
  Touch(tmp_job(rebuild_done) / "curves.csv");
  Touch(tmp_job(capture_done) / "x");  // not a rebuild's
  Touch(tmp_job(987654) / "x");        // unknown to the catalogue
  Touch(data / "models" / "tmp_v2" / "x");   // not a name the server makes: untouched
  Touch(data / "models" / "notes.tmp-abc");  // not a temporary's name
  const fs::path killed = data / "captures" / Concat("session_", s_killed);
  Touch(killed / "session.json");
  Touch(killed / "capture" / "cam00.png");  // a finished stage: the resume goes on from it
  Touch(killed / "reconstruct.partial" / "points.ply");
  Touch(data / "captures" / Concat("session_", s_killed, ".partial") / "cam00.png");
  const fs::path failed = data / "captures" / Concat("session_", s_failed);
  Touch(failed / "session.json");
  Touch(failed / "capture.partial" / "cam00.png");
  Touch(failed / "quality.failed" / "quality.json");  // kept for inspection
  Touch(failed / "session.json.tmp-77");
  fs::create_directory_symlink(outside, failed / "link.partial");  // removed as a link, not followed
  Touch(data / "captures" / Concat("session_", s_failed, ".partial") / "cam00.png");
  Touch(data / "captures" / "session_424242" / "capture.partial" / "cam00.png");  // a session unknown to the catalogue
  Touch(data / "exports" / "export_2026-12-14_ab12.partial" / "manifest.json");
  Touch(data / "exports" / "export_2026-12-13_cd34" / "manifest.json");
  Touch(data / "imports" / "import_0123456789abcdef.partial" / "scan.ply");
  Touch(data / "cache" / "session_3" / "deviation.ply");
  Touch(data / "cache" / "session_3" / "deviation.ply.tmp-31337");

  const std::string log = StartServer(data);
  std::printf("%s", log.c_str());
  // Removed, each logged.
  for (const fs::path& gone : std::vector<fs::path>{
           tmp_job(rebuild_killed), tmp_job(rebuild_failed), tmp_job(rebuild_done), tmp_job(capture_done),
           tmp_job(987654), killed / "reconstruct.partial", data / "captures" / Concat("session_", s_killed, ".partial"),
           failed / "capture.partial", failed / "session.json.tmp-77", failed / "link.partial",
           data / "captures" / Concat("session_", s_failed, ".partial"),
           data / "captures" / "session_424242" / "capture.partial", data / "exports" / "export_2026-12-14_ab12.partial",
           data / "imports" / "import_0123456789abcdef.partial", data / "cache" / "session_3" / "deviation.ply.tmp-31337"}) {
    EXPECT_FALSE(fs::exists(fs::symlink_status(gone))) << gone;
    EXPECT_TRUE(Logged(log, "removed leftover " + gone.lexically_relative(data).string() + " (")) << gone;
  }
  EXPECT_TRUE(Logged(log, Concat("removed leftover models/tmp_job", rebuild_killed, " (rebuild job ", rebuild_killed,
                                 ": interrupted)")));
  EXPECT_TRUE(Logged(log, Concat("removed leftover models/tmp_job", rebuild_failed, " (rebuild job ", rebuild_failed,
                                 ": failed)")));
  EXPECT_TRUE(Logged(log, "removed leftover models/tmp_job987654 (job 987654 is unknown to the catalogue)"));
  // Kept: the rows' files, finished stages, failed stages, names the server does not make.
  for (const fs::path& kept : std::vector<fs::path>{
           data / "captures" / Concat("session_", s_scan) / "session.json.tmp-123",
           data / "captures" / Concat("session_", s_scan) / "export.partial" / "a.ply",
           data / "models" / "v1" / "model.hsm", data / "models" / "v1" / "model.hsm.tmp-5",
           data / "models" / "tmp_v2" / "x", data / "models" / "notes.tmp-abc", killed / "session.json",
           killed / "capture" / "cam00.png", failed / "session.json", failed / "quality.failed" / "quality.json",
           data / "exports" / "export_2026-12-13_cd34" / "manifest.json", data / "cache" / "session_3" / "deviation.ply",
           outside / "precious.txt"})
    EXPECT_TRUE(fs::exists(kept)) << kept;
  EXPECT_TRUE(Logged(log, Concat("kept captures/session_", s_scan, "/export.partial (the catalogue points at it)")));
  {
    catalogue::Catalogue c(data);
    EXPECT_EQ(c.IntegrityCheck(), "ok");
    const catalogue::Scan scan = c.ListScans().at(0);
    EXPECT_EQ(catalogue::ChecksumPath(data / scan.path), scan.checksum) << "the scan's files changed";
  }

  // The killed rebuild, its folder gone, resumes to a new version; nothing is left behind.
  Server server(Options(data), TestStages(20ms, 3));
  httplib::Client http("127.0.0.1", server.Start());
  const auto login = http.Post("/api/login", R"({"username": "cur", "password": "cur-password"})", "application/json");
  ASSERT_TRUE(login);
  ASSERT_EQ(login->status, 200) << login->body;
  const std::string cookie = login->get_header_value("Set-Cookie");
  const httplib::Headers auth{{"Cookie", cookie.substr(0, cookie.find(';'))},
                              {"X-CSRF-Token", nlohmann::json::parse(login->body)["csrf_token"].get<std::string>()}};
  const auto resume = http.Post(Concat("/api/jobs/", rebuild_killed, "/resume"), auth, "{}", "application/json");
  ASSERT_TRUE(resume);
  ASSERT_EQ(resume->status, 200) << resume->body;
  server.WaitForJobs();
  const catalogue::Job job = *server.catalogue().FindJob(rebuild_killed);
  EXPECT_EQ(job.state, "done") << job.message;
  EXPECT_EQ(server.catalogue().ListModels().at(0).path, "models/v2");
  EXPECT_TRUE(fs::is_directory(data / "models" / "v2"));
  EXPECT_FALSE(fs::exists(tmp_job(rebuild_killed)));
  server.Stop();
}

// Called while jobs may still run (not at a start): their folders stay.
TEST(Leftovers, FoldersOfJobsThatMayStillRunAreKept) {
  TempDir dir("leftovers_running");
  const fs::path data = dir.path / "data";
  catalogue::Catalogue c(data, {catalogue::CatalogueOptions::PasswordCost::kTestOnly});
  const catalogue::Account tech = c.CreateAccount("tech", "tech-password", Role::kTechnician);
  const catalogue::Subject subject = c.GetOrCreateSubject("S-002", catalogue::Consent::kGiven, tech);
  const int64_t session = c.StartScanSession(subject.id, tech).id;
  const int64_t capture = c.CreateJob("capture", nlohmann::json::object(), tech, session).id;  // queued
  const int64_t rebuild = c.CreateJob("rebuild", nlohmann::json::object(), tech, 0).id;
  c.UpdateJob(rebuild, "running", 0.2, "posture corrected 1/2");
  Touch(data / "models" / Concat("tmp_job", rebuild) / "model.hsm.tmp-1");
  Touch(data / "captures" / Concat("session_", session) / "register.partial" / "x");
  std::ostringstream log;
  const LeftoverReport r = RemoveLeftovers(c, log);
  EXPECT_TRUE(r.removed.empty()) << log.str();
  ASSERT_EQ(r.kept.size(), 2u) << log.str();
  EXPECT_TRUE(fs::exists(data / "models" / Concat("tmp_job", rebuild) / "model.hsm.tmp-1"));
  EXPECT_TRUE(fs::exists(data / "captures" / Concat("session_", session) / "register.partial" / "x"));
  EXPECT_TRUE(Logged(log.str(), Concat("kept models/tmp_job", rebuild, " (rebuild job ", rebuild, ": running)")));
  EXPECT_TRUE(Logged(log.str(), Concat("kept captures/session_", session, "/register.partial (job ", capture,
                                       " of session ", session, ": queued)")));
}

TEST(Leftovers, AFreshDataFolderHasNone) {
  TempDir dir("leftovers_fresh");
  catalogue::Catalogue c(dir.path / "data", {catalogue::CatalogueOptions::PasswordCost::kTestOnly});
  std::ostringstream log;
  const LeftoverReport r = RemoveLeftovers(c, log);
  EXPECT_TRUE(r.removed.empty());
  EXPECT_TRUE(r.kept.empty());
  EXPECT_EQ(log.str(), "");
}

}  // namespace
}  // namespace hs::web
