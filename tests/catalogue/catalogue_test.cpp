#include "catalogue/catalogue.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <fstream>
#include <thread>

#include "core/error.h"
#include "core/file_util.h"
#include "tests/catalogue/test_dir.h"

namespace hs::catalogue {
namespace {
namespace fs = std::filesystem;

std::string QueryText(const fs::path& db, const std::string& sql) {
  sqlite3* h = nullptr;
  EXPECT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(h, sql.c_str(), -1, &s, nullptr), SQLITE_OK);
  std::string out;
  if (sqlite3_step(s) == SQLITE_ROW) out = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
  sqlite3_finalize(s);
  sqlite3_close(h);
  return out;
}

TEST(Catalogue, CreatesSchemaInWalModeAndReopens) {
  TempDir dir("cat_schema");
  {
    Catalogue c(dir.path);
    EXPECT_EQ(c.SchemaVersion(), Catalogue::kSchemaVersion);
    EXPECT_EQ(c.IntegrityCheck(), "ok");
  }
  EXPECT_EQ(QueryText(dir.path / "catalogue.sqlite", "PRAGMA journal_mode"), "wal");
  Catalogue again(dir.path);  // migrations are not applied twice
  EXPECT_EQ(again.SchemaVersion(), Catalogue::kSchemaVersion);
  EXPECT_EQ(QueryText(dir.path / "catalogue.sqlite", "SELECT COUNT(*) FROM schema_version"),
            std::to_string(Catalogue::kSchemaVersion));  // one row per migration
}

TEST(Catalogue, AVersionOneCatalogueIsMigratedKeepingItsAccounts) {
  TempDir dir("cat_migrate");
  {
    Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
    c.CreateAccount("tina", "tina-password", Role::kTechnician);
  }
  {  // back to what a version-1 station wrote: no disabled column, no login_failures, no scan source, one schema row
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open((dir.path / "catalogue.sqlite").c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h,
                           "ALTER TABLE accounts DROP COLUMN disabled; DROP TABLE login_failures; "
                           "ALTER TABLE scans DROP COLUMN source; DELETE FROM schema_version WHERE version >= 2",
                           nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(h);
  }
  Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
  EXPECT_EQ(c.SchemaVersion(), Catalogue::kSchemaVersion);
  const auto a = c.Authenticate("tina", "tina-password");
  ASSERT_TRUE(a.has_value());
  EXPECT_FALSE(a->disabled);
  EXPECT_EQ(c.FindLoginFailures("tina", "10.0.0.1").by_username.failures, 0);
  EXPECT_EQ(c.IntegrityCheck(), "ok");
}

TEST(Catalogue, AVersionTwoCatalogueGetsTheLoginFailuresTableAndScanSources) {
  TempDir dir("cat_migrate_v2");
  {
    Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
    c.CreateAccount("tina", "tina-password", Role::kTechnician);
  }
  {
    Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
    const Account tina = *c.Authenticate("tina", "tina-password");
    const Subject s = c.GetOrCreateSubject("MIG-2", Consent::kGiven, tina);
    c.AddScan(c.StartScanSession(s.id, tina).id, "captures/session_1", "00", "");
  }
  {  // what a version-2 station wrote
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open((dir.path / "catalogue.sqlite").c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h, "DROP TABLE login_failures; ALTER TABLE scans DROP COLUMN source; "
                              "DELETE FROM schema_version WHERE version >= 3", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(h);
  }
  Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
  EXPECT_EQ(c.SchemaVersion(), Catalogue::kSchemaVersion);
  ASSERT_TRUE(c.Authenticate("tina", "tina-password").has_value());
  c.UpdateLoginFailures("tina", "10.0.0.1", [](LoginFailurePair& p) {
    p.by_username = {2, 5000, 1000};
    p.by_address.failures = 1;
  });
  const LoginFailurePair p = c.FindLoginFailures("tina", "10.0.0.1");
  EXPECT_EQ(p.by_username.failures, 2);
  EXPECT_EQ(p.by_username.refused_until_unix_ms, 5000);
  EXPECT_EQ(p.by_address.failures, 1);
  EXPECT_EQ(c.FindLoginFailures("tina", "10.0.0.2").by_address.failures, 0);
  c.ClearLoginFailures("tina");
  EXPECT_EQ(c.FindLoginFailures("tina", "10.0.0.1").by_username.failures, 0);
  EXPECT_EQ(c.FindLoginFailures("tina", "10.0.0.1").by_address.failures, 1);  // the address's count stays
  ASSERT_EQ(c.ListScans().size(), 1u);
  EXPECT_EQ(c.ListScans()[0].source, "capture");  // scans from before version 4 came from the chain
  EXPECT_EQ(c.IntegrityCheck(), "ok");
}

TEST(Catalogue, RejectsNewerSchemaAndNonDatabaseFiles) {
  TempDir dir("cat_newer");
  { Catalogue c(dir.path); }
  {
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open((dir.path / "catalogue.sqlite").c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h, "INSERT INTO schema_version VALUES(99, 'x')", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(h);
  }
  try {
    Catalogue c(dir.path);
    FAIL() << "opened a catalogue from the future";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("newer than this program"), std::string::npos) << e.what();
  }
  TempDir junk("cat_junk");
  WriteTextAtomically(junk.path / "catalogue.sqlite", std::string(4096, 'x'));
  EXPECT_THROW(Catalogue c(junk.path), InputError);
}

TEST(Catalogue, AccountsUseArgon2idAndAuthenticate) {
  TempDir dir("cat_accounts");
  Catalogue c(dir.path);
  const Account tech = c.CreateAccount("tina", "correct horse", Role::kTechnician);
  EXPECT_THROW(c.CreateAccount("tina", "another password", Role::kCurator), InputError);
  EXPECT_THROW(c.CreateAccount("bad name", "long enough", Role::kCurator), InputError);
  EXPECT_THROW(c.CreateAccount("short", "1234567", Role::kCurator), InputError);
  EXPECT_EQ(QueryText(dir.path / "catalogue.sqlite", "SELECT substr(password_hash, 1, 10) FROM accounts"), "$argon2id$");
  const auto ok = c.Authenticate("tina", "correct horse");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->id, tech.id);
  EXPECT_EQ(ok->role, Role::kTechnician);
  EXPECT_FALSE(c.Authenticate("tina", "wrong horse"));
  EXPECT_FALSE(c.Authenticate("nobody", "correct horse"));
}

TEST(Catalogue, LoginSessionsAreStoredHashedAndExpire) {
  TempDir dir("cat_sessions");
  Catalogue c(dir.path);
  const Account a = c.CreateAccount("cura", "curator pass", Role::kCurator);
  const LoginSession s = c.CreateLoginSession(a, std::chrono::seconds(1));
  EXPECT_EQ(s.token.size(), 64u);
  EXPECT_EQ(QueryText(dir.path / "catalogue.sqlite", "SELECT COUNT(*) FROM login_sessions WHERE token_hash = '" + s.token + "'"), "0");
  SessionLookup l = c.LookupLoginSession(s.token);
  EXPECT_EQ(l.status, LookupStatus::kOk);
  EXPECT_EQ(l.session.account.username, "cura");
  EXPECT_EQ(l.session.csrf_token, s.csrf_token);
  EXPECT_EQ(c.LookupLoginSession(s.token + "x").status, LookupStatus::kUnknown);
  std::this_thread::sleep_for(std::chrono::milliseconds(2100));
  EXPECT_EQ(c.LookupLoginSession(s.token).status, LookupStatus::kExpired);
  const LoginSession s2 = c.CreateLoginSession(a, std::chrono::seconds(60));
  c.DeleteLoginSession(s2.token);
  EXPECT_EQ(c.LookupLoginSession(s2.token).status, LookupStatus::kUnknown);
}

TEST(Catalogue, APasswordChangeEndsTheOtherLoginsAndADisabledAccountHasNone) {
  TempDir dir("cat_accounts");
  Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
  const Account admin = c.CreateAccount("ada", "admin-password", Role::kAdmin);
  const Account tina = c.CreateAccount("tina", "tina-password", Role::kTechnician);
  const LoginSession here = c.CreateLoginSession(tina, std::chrono::seconds(60));
  const LoginSession elsewhere = c.CreateLoginSession(tina, std::chrono::seconds(60));
  EXPECT_THROW(c.ChangePassword(tina, "short", here.token), InputError);
  EXPECT_TRUE(c.Authenticate("tina", "tina-password"));  // a refused change changes nothing
  c.ChangePassword(tina, "a new passphrase", here.token);
  EXPECT_FALSE(c.Authenticate("tina", "tina-password"));
  EXPECT_TRUE(c.Authenticate("tina", "a new passphrase"));
  EXPECT_EQ(c.LookupLoginSession(here.token).status, LookupStatus::kOk);
  EXPECT_EQ(c.LookupLoginSession(elsewhere.token).status, LookupStatus::kUnknown);

  EXPECT_FALSE(c.SetAccountDisabled(999, true, admin).has_value());
  const auto disabled = c.SetAccountDisabled(tina.id, true, admin);
  ASSERT_TRUE(disabled.has_value());
  EXPECT_TRUE(disabled->disabled);
  EXPECT_EQ(c.LookupLoginSession(here.token).status, LookupStatus::kUnknown);
  const auto again = c.Authenticate("tina", "a new passphrase");  // the password is right, the account is off
  ASSERT_TRUE(again.has_value());
  EXPECT_TRUE(again->disabled);
  const LoginSession sneaked = c.CreateLoginSession(*again, std::chrono::seconds(60));  // a caller forgetting the check
  EXPECT_EQ(c.LookupLoginSession(sneaked.token).status, LookupStatus::kUnknown);
  const auto accounts = c.ListAccounts();
  ASSERT_EQ(accounts.size(), 2u);
  EXPECT_TRUE(accounts[1].disabled);  // ordered by name: ada, tina
  c.SetAccountDisabled(tina.id, false, admin);
  EXPECT_FALSE(c.Authenticate("tina", "a new passphrase")->disabled);
  EXPECT_EQ(QueryText(dir.path / "catalogue.sqlite", "SELECT COUNT(*) FROM audit_log WHERE action IN "
                                                     "('account.password_change', 'account.disable', 'account.enable')"),
            "3");
}

struct Fixture {
  TempDir dir{"cat_flow"};
  Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
  Account tech = c.CreateAccount("tech", "technician1", Role::kTechnician);
  Account cur = c.CreateAccount("cur", "curator123", Role::kCurator);

  Scan AddScanWithMesh(const std::string& pseudonym, Consent consent) {
    const Subject subject = c.GetOrCreateSubject(pseudonym, consent, tech);
    const ScanSession session = c.StartScanSession(subject.id, tech);
    const std::string rel = "captures/session_" + std::to_string(session.id);
    EnsureDirectory(dir.path / rel);
    WriteTextAtomically(dir.path / rel / "mesh.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n# " + pseudonym + "\n");
    return c.AddScan(session.id, rel, ChecksumPath(dir.path / rel), rel + "/mesh.obj");
  }
};

TEST(Catalogue, PseudonymsAreValidated) {
  Fixture f;
  EXPECT_THROW(f.c.GetOrCreateSubject("Jane Doe", Consent::kGiven, f.tech), InputError);
  EXPECT_THROW(f.c.GetOrCreateSubject("", Consent::kGiven, f.tech), InputError);
  EXPECT_THROW(f.c.GetOrCreateSubject("../x", Consent::kGiven, f.tech), InputError);
  const Subject a = f.c.GetOrCreateSubject("P-0001", Consent::kPending, f.tech);
  const Subject b = f.c.GetOrCreateSubject("P-0001", Consent::kGiven, f.tech);
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(b.consent, Consent::kPending);  // an existing subject keeps its recorded consent
}

TEST(Catalogue, AnImportedScanGetsASessionOfItsOwnAndNeedsAConsentingSubject) {
  TempDir dir("cat_import");
  Catalogue c{dir.path, {.password_cost = CatalogueOptions::PasswordCost::kTestOnly}};
  const Account cora = c.CreateAccount("cora", "cora-password", Role::kCurator);
  const Subject s = c.GetOrCreateSubject("IMP-1", Consent::kGiven, cora);
  const Scan scan = c.ImportScan(s.id, "imports/import_00ff", "abcd", cora, "ply, 12 faces");
  EXPECT_EQ(scan.source, "import");
  EXPECT_EQ(scan.subject_id, s.id);
  EXPECT_EQ(scan.path, "imports/import_00ff");
  EXPECT_TRUE(scan.mesh_path.empty()) << "an external mesh is not of the template's topology";
  const auto session = c.FindScanSession(scan.session_id);
  ASSERT_TRUE(session.has_value());
  EXPECT_EQ(session->technician, "cora");
  EXPECT_EQ(session->capture_state, "done");
  EXPECT_EQ(session->reconstruct_state, "pending");
  const auto audit = c.ListAudit(1);
  ASSERT_EQ(audit.size(), 1u);
  EXPECT_EQ(audit[0].action, "scan.import");
  EXPECT_EQ(audit[0].subject_id, s.id);
  EXPECT_EQ(audit[0].details, Concat(scan.opaque_id, " (session ", scan.session_id, "): ply, 12 faces"));

  try {
    c.SetInTrainingSet(scan.id, true, cora);
    ADD_FAILURE() << "an unregistered import entered the training set";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("imported, not registered"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(c.TrainingSet().empty());

  // Registered to the template (the server's register job), it may enter; its upload stays as it was.
  const std::string mesh = Concat("captures/session_", scan.session_id, "/register/registered.ply");
  EXPECT_THROW(c.SetScanRegistered(scan.id, "../registered.ply", cora), InputError);
  EXPECT_THROW(c.SetScanRegistered(scan.id, "", cora), InputError);
  EXPECT_THROW(c.SetScanRegistered(999, mesh, cora), InputError);
  EXPECT_TRUE(c.FindScan(scan.id)->mesh_path.empty()) << "a refused registration changed the row";
  const Job job = c.CreateJob("register", {{"scan_id", scan.id}}, cora, scan.session_id);
  c.CreateJob("capture", nlohmann::json::object(), cora, scan.session_id);
  EXPECT_EQ(c.LatestJobOfSession(scan.session_id, "register")->id, job.id);
  EXPECT_FALSE(c.LatestJobOfSession(scan.session_id, "rebuild").has_value());
  const Scan registered = c.SetScanRegistered(scan.id, mesh, cora);
  EXPECT_EQ(registered.mesh_path, mesh);
  EXPECT_EQ(registered.source, "import");
  EXPECT_EQ(registered.path, "imports/import_00ff");
  EXPECT_EQ(registered.checksum, "abcd");
  EXPECT_EQ(c.FindScanSession(scan.session_id)->register_state, "done");
  EXPECT_EQ(c.ListAudit(1).at(0).action, "scan.register");
  EXPECT_NO_THROW(c.SetScanRegistered(scan.id, mesh, cora)) << "the same mesh again (a resumed job)";
  EXPECT_THROW(c.SetScanRegistered(scan.id, "captures/other.ply", cora), InputError);
  c.SetInTrainingSet(scan.id, true, cora);
  EXPECT_EQ(c.TrainingSet().size(), 1u);
  const size_t sessions = c.ListScanSessions().size(), scans = c.ListScans().size();
  EXPECT_THROW(c.ImportScan(s.id, "../outside", "abcd", cora, ""), InputError);
  EXPECT_THROW(c.ImportScan(s.id, "/abs/path", "abcd", cora, ""), InputError);
  EXPECT_THROW(c.ImportScan(999, "imports/import_01", "abcd", cora, ""), InputError);
  c.SetConsent(s.id, Consent::kWithdrawn, "asked to leave", cora);
  EXPECT_THROW(c.ImportScan(s.id, "imports/import_02", "abcd", cora, ""), InputError);
  EXPECT_EQ(c.ListScanSessions().size(), sessions) << "a refused import leaves no session";
  EXPECT_EQ(c.ListScans().size(), scans);
  EXPECT_EQ(c.IntegrityCheck(), "ok");
}

TEST(Catalogue, ScanPathsMustStayInsideTheDataFolder) {
  Fixture f;
  const Subject s = f.c.GetOrCreateSubject("P-1", Consent::kGiven, f.tech);
  const ScanSession session = f.c.StartScanSession(s.id, f.tech);
  EXPECT_THROW(f.c.AddScan(session.id, "/etc", "x", ""), InputError);
  EXPECT_THROW(f.c.AddScan(session.id, "captures/../../etc", "x", ""), InputError);
  EXPECT_THROW(f.c.AddScan(session.id, "captures/a", "x", "../mesh.obj"), InputError);
  EXPECT_TRUE(f.c.ListScans().empty());
}

TEST(Catalogue, TrainingSetNeedsConsentAndRetiringFlagsDerivedModels) {
  Fixture f;
  const Scan a = f.AddScanWithMesh("P-A", Consent::kGiven);
  const Scan b = f.AddScanWithMesh("P-B", Consent::kGiven);
  const Scan pending = f.AddScanWithMesh("P-C", Consent::kPending);
  EXPECT_THROW(f.c.SetInTrainingSet(pending.id, true, f.cur), InputError);
  f.c.SetInTrainingSet(a.id, true, f.cur);
  f.c.SetInTrainingSet(b.id, true, f.cur);
  ASSERT_EQ(f.c.TrainingSet().size(), 2u);

  f.c.AddModel(f.c.NextModelVersion(), "models/v1", {{"method", "pca"}}, {a.id, b.id});
  f.c.AddModel(f.c.NextModelVersion(), "models/v2", {{"method", "pca"}}, {b.id});
  f.c.AddModel(f.c.NextModelVersion(), "models/v3", {{"method", "pca"}}, {a.id});
  auto models = f.c.ListModels();
  ASSERT_EQ(models.size(), 3u);
  EXPECT_EQ(models[0].status, "current");
  EXPECT_EQ(models[1].status, "superseded");

  const std::vector<int> flagged = f.c.RetireScan(b.id, "consent withdrawn by phone", f.cur);
  EXPECT_EQ(flagged, (std::vector<int>{1, 2}));
  models = f.c.ListModels();
  EXPECT_EQ(models[0].status, "current");        // v3 was not built from b
  EXPECT_EQ(models[1].status, "needs_rebuild");  // v2
  EXPECT_EQ(models[2].status, "needs_rebuild");  // v1
  EXPECT_NE(models[1].status_reason.find(b.opaque_id), std::string::npos);
  EXPECT_FALSE(f.c.FindScan(b.id)->in_training_set);
  EXPECT_THROW(f.c.SetInTrainingSet(b.id, true, f.cur), InputError);
  EXPECT_THROW(f.c.RetireScan(b.id, "again", f.cur), InputError);
  EXPECT_EQ(f.c.ListAudit(1)[0].action, "scan.retire");
}

TEST(Catalogue, WithdrawingConsentRetiresTheSubjectsScans) {
  Fixture f;
  const Scan a = f.AddScanWithMesh("P-W", Consent::kGiven);
  f.c.SetInTrainingSet(a.id, true, f.cur);
  f.c.AddModel(1, "models/v1", nlohmann::json::object(), {a.id});
  f.c.SetConsent(a.subject_id, Consent::kWithdrawn, "letter of 2026-12-01", f.cur);
  EXPECT_TRUE(f.c.FindScan(a.id)->retired);
  EXPECT_EQ(f.c.ListModels()[0].status, "needs_rebuild");
  const auto history = f.c.ConsentHistory(a.subject_id);
  ASSERT_EQ(history.size(), 2u);
  EXPECT_EQ(history[1].consent, Consent::kWithdrawn);
  EXPECT_EQ(history[1].actor, "cur");
}

TEST(Catalogue, ExportHasNoPatientIdentifiers) {
  Fixture f;
  const Scan a = f.AddScanWithMesh("PATIENT-4711", Consent::kGiven);
  const Scan b = f.AddScanWithMesh("PATIENT-4712", Consent::kGiven);
  f.AddScanWithMesh("PATIENT-4713", Consent::kGiven);  // not in the training set
  f.c.SetInTrainingSet(a.id, true, f.cur);
  f.c.SetInTrainingSet(b.id, true, f.cur);
  const fs::path out = f.dir.path / "exports" / "e1";
  const ExportResult r = f.c.ExportTrainingSet(out, f.cur);
  EXPECT_EQ(r.num_exported, 2);
  int files = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    ++files;
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find("PATIENT"), std::string::npos) << name;
    std::string text = ReadTextFile(e.path());
    if (name == "manifest.json") {
      EXPECT_EQ(text.find("PATIENT"), std::string::npos) << text;
      EXPECT_NE(text.find(a.opaque_id), std::string::npos);
      EXPECT_EQ(text.find("subject"), std::string::npos) << text;
    }
  }
  EXPECT_EQ(files, 3);
  EXPECT_THROW(f.c.ExportTrainingSet(out, f.cur), InputError);  // never overwrites an export
  EXPECT_EQ(f.c.ListAudit(1)[0].action, "export.training_set");
}

TEST(Catalogue, JobsAreRequeuedOnlyWhenInterruptedOrFailed) {
  Fixture f;
  const Job j = f.c.CreateJob("test", {{"steps", 3}}, f.tech, 0);
  EXPECT_EQ(j.state, "queued");
  f.c.UpdateJob(j.id, "running", 0.5, "step 2");
  EXPECT_THROW(f.c.RequeueJob(j.id), InputError);
  const RecoveryReport r = f.c.MarkInterruptedWork();
  EXPECT_EQ(r.interrupted_jobs, 1);
  EXPECT_EQ(f.c.FindJob(j.id)->state, "interrupted");
  const Job again = f.c.RequeueJob(j.id);
  EXPECT_EQ(again.state, "queued");
  EXPECT_EQ(again.attempts, 2);
  EXPECT_EQ(again.params["steps"], 3);
}

}  // namespace
}  // namespace hs::catalogue
