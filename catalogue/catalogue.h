#pragma once
// The station's catalogue: one SQLite database (WAL, foreign keys on) in the
// data folder, plus the files it points at (always relative to the data folder).
//
//   <data>/catalogue.sqlite        subjects, consent history, scan sessions, scans,
//                                  models and lineage, accounts, login sessions, jobs, audit log
//   <data>/captures/...            scan files (written atomically by the stages)
//   <data>/models/v<N>/...         one folder per model version
//   <data>/exports/...             training-set exports (no patient identifiers)
//
// Every write is one transaction, so a process killed at any point leaves either
// the whole change or none of it. Jobs that were queued or running when the
// process died are marked "interrupted" by MarkInterruptedWork() and can be
// queued again (stage work is written to be re-run from the start).
//
// Thread-safe: one connection guarded by a mutex (calls are short; stage work
// never runs while the catalogue is locked).
#include <sqlite3.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace hs::catalogue {

enum class Role { kTechnician, kCurator, kAdmin };
std::string RoleName(Role role);               // "technician", "curator", "admin"
Role ParseRole(const std::string& name);       // InputError naming the value
enum class Consent { kPending, kGiven, kWithdrawn };
std::string ConsentName(Consent consent);      // "pending", "given", "withdrawn"
Consent ParseConsent(const std::string& name); // InputError naming the value

struct CatalogueOptions {
  // Argon2id cost for new account passwords (verification reads the cost from the
  // stored hash). kInteractive (default): libsodium's INTERACTIVE limits, 2 passes
  // over 64 MiB, ~0.1 s on an idle core; on the 2-core station several logins at
  // once must not stall the UI, and each guess still costs 64 MiB. kModerate: 3
  // passes over 256 MiB (~0.7 s). kTestOnly: libsodium's minimum, for test suites
  // that create many accounts; never for a real station.
  enum class PasswordCost { kInteractive, kModerate, kTestOnly };
  PasswordCost password_cost = PasswordCost::kInteractive;
  int busy_timeout_ms = 5000;  // > 0: how long a write waits for another process's lock
  void Check() const;
};

struct Account {
  int64_t id = 0;
  std::string username;
  Role role = Role::kTechnician;
  bool disabled = false;  // by an admin: no login, and its login sessions are gone
};

struct LoginSession {
  std::string token;       // only returned on creation; the catalogue stores its hash
  std::string csrf_token;  // sent back by the client on every state-changing request
  int64_t expires_unix = 0;
  Account account;
};

enum class LookupStatus { kOk, kUnknown, kExpired };
struct SessionLookup {
  LookupStatus status = LookupStatus::kUnknown;
  LoginSession session;  // token left empty
};

struct Subject {
  int64_t id = 0;
  std::string pseudonym;
  Consent consent = Consent::kPending;
  std::string created_utc;
  int num_scans = 0;
};

struct ConsentChange {
  Consent consent = Consent::kPending;
  std::string actor, note, at_utc;
};

// Stage states of a scan session: "pending", "queued", "running", "done", "failed", "interrupted".
struct ScanSession {
  int64_t id = 0;
  int64_t subject_id = 0;
  std::string pseudonym;
  std::string technician;
  std::string capture_state = "pending", reconstruct_state = "pending", register_state = "pending";
  std::string created_utc, updated_utc;
};

struct Scan {
  int64_t id = 0;
  std::string opaque_id;  // random; the only identifier that leaves the station
  int64_t session_id = 0, subject_id = 0;
  std::string pseudonym;
  std::string path;       // relative to the data folder
  std::string checksum;   // BLAKE2b-256 of the files (see ChecksumPath)
  std::string mesh_path;  // template-topology mesh relative to the data folder, empty if none yet
  bool in_training_set = false, retired = false;
  std::string retired_reason, created_utc;
  std::string source = "capture";  // "capture" (the station's chain) or "import" (uploaded by a curator)
};

// Model status: "current" (the newest good one), "superseded", "needs_rebuild"
// (a scan it was built from was retired), "failed".
struct Model {
  int64_t id = 0;
  int version = 0;
  std::string status, status_reason, path, created_utc;
  nlohmann::json parameters;
  std::vector<int64_t> scan_ids;
};

// Job states: "queued", "running", "done", "failed", "interrupted".
struct Job {
  int64_t id = 0;
  std::string kind;
  nlohmann::json params;
  std::string owner;
  int64_t owner_id = 0;
  int64_t session_id = 0;  // 0: none
  std::string state;
  double progress = 0;
  std::string message;
  nlohmann::json result;
  int attempts = 0;
  std::string created_utc, updated_utc;
};

struct AuditEntry {
  int64_t id = 0;
  std::string at_utc, actor, action;
  int64_t subject_id = 0;  // 0: not about one subject
  std::string details;
};

struct ExportResult {
  std::filesystem::path folder;
  int num_exported = 0;
  std::vector<std::string> skipped;  // opaque ids with the reason
};

// The failed logins of one username, one client address or one username at one address
// (web/login_throttle.h decides what they mean); all zero when there were none. Wall-clock
// milliseconds.
struct LoginFailures {
  int failures = 0;                   // in a row
  int64_t refused_until_unix_ms = 0;  // attempts before this are refused
  int64_t last_failure_unix_ms = 0;
  int64_t last_success_unix_ms = 0;   // the username at the address: its last successful login there
};
struct LoginFailurePair {
  LoginFailures by_username, by_address, by_username_at_address;
};

struct RecoveryReport {
  int interrupted_jobs = 0;
  int interrupted_stages = 0;
};

class Catalogue {
 public:
  static constexpr int kSchemaVersion = 5;

  // Opens (creating if needed) <data_dir>/catalogue.sqlite and applies missing
  // migrations. InputError naming the file if it is not a catalogue or is newer
  // than this program.
  explicit Catalogue(const std::filesystem::path& data_dir, CatalogueOptions options = {});
  ~Catalogue();
  Catalogue(const Catalogue&) = delete;
  Catalogue& operator=(const Catalogue&) = delete;

  const std::filesystem::path& data_dir() const { return data_dir_; }
  int SchemaVersion();
  std::string IntegrityCheck();  // "ok" when the database is sound

  // Accounts. InputError for an empty/duplicate username or a password under 8 characters.
  Account CreateAccount(const std::string& username, const std::string& password, Role role);
  // The account when the password is right (check `disabled` before letting it in).
  std::optional<Account> Authenticate(const std::string& username, const std::string& password);
  int NumAccounts();
  std::vector<Account> ListAccounts();
  // InputError for a password under 8 characters; ends the account's other login sessions.
  void ChangePassword(const Account& account, const std::string& new_password, const std::string& keep_token);
  // nullopt for an unknown id; disabling ends the account's login sessions.
  std::optional<Account> SetAccountDisabled(int64_t account_id, bool disabled, const Account& actor);

  LoginSession CreateLoginSession(const Account& account, std::chrono::seconds ttl);
  SessionLookup LookupLoginSession(const std::string& token);
  void DeleteLoginSession(const std::string& token);

  // Failed logins, kept in the catalogue so that a restart does not clear them.
  LoginFailurePair FindLoginFailures(const std::string& username, const std::string& address);
  // Reads the three records, lets `update` change them and writes them back, in one transaction
  // (`update` runs under the catalogue lock: keep it short). A record left all zero is deleted.
  void UpdateLoginFailures(const std::string& username, const std::string& address,
                           const std::function<void(LoginFailurePair&)>& update);
  void ClearLoginFailures(const std::string& username);
  // Deletes the records whose last failure, wait and last success all ended before `before_unix_ms`;
  // returns how many.
  int ForgetLoginFailures(int64_t before_unix_ms);

  // Subjects. The pseudonym is the only identifier the station stores: 1 to 64 of [A-Za-z0-9_-].
  Subject GetOrCreateSubject(const std::string& pseudonym, Consent initial, const Account& actor);
  std::optional<Subject> FindSubject(int64_t subject_id);
  std::vector<Subject> ListSubjects();
  std::vector<ConsentChange> ConsentHistory(int64_t subject_id);
  // Withdrawing consent retires every scan of the subject (and flags the models built from them).
  void SetConsent(int64_t subject_id, Consent consent, const std::string& note, const Account& actor);

  // Scan sessions.
  ScanSession StartScanSession(int64_t subject_id, const Account& technician);
  std::optional<ScanSession> FindScanSession(int64_t session_id);
  std::vector<ScanSession> ListScanSessions(int64_t technician_id = 0);  // 0: all
  void SetStageState(int64_t session_id, const std::string& stage, const std::string& state);

  // Scans. `path` and `mesh_path` are relative to the data folder.
  Scan AddScan(int64_t session_id, const std::string& path, const std::string& checksum,
               const std::string& mesh_path);
  // An external scan mesh a curator uploaded, its files already written (atomically) to the
  // folder `path`: a scan session of the subject (its technician the curator, capture done,
  // no stage runs) and a scan with source "import" and no template-topology mesh, in one
  // transaction, audited as scan.import with `details`. InputError for an unknown subject, one
  // that has withdrawn consent, or a path that is not relative to the data folder.
  Scan ImportScan(int64_t subject_id, const std::string& path, const std::string& checksum, const Account& curator,
                  const std::string& details);
  // An imported scan registered to the template: its template-topology mesh (written first,
  // atomically) and its session's reconstruct and register states done, in one transaction,
  // audited as scan.register. InputError for an unknown scan, a path outside the data folder,
  // or a scan registered to another mesh already.
  Scan SetScanRegistered(int64_t scan_id, const std::string& mesh_path, const Account& actor);
  std::optional<Scan> FindScan(int64_t scan_id);
  std::vector<Scan> ListScans();
  // InputError if the scan is retired, imported and not registered yet, or its subject has not given consent.
  void SetInTrainingSet(int64_t scan_id, bool in, const Account& actor);
  // Retires the scan (leaves the training set) and flags every model built from
  // it needs_rebuild; returns the model versions flagged.
  std::vector<int> RetireScan(int64_t scan_id, const std::string& reason, const Account& actor);
  std::vector<Scan> TrainingSet();  // in the set, not retired, consent given

  // Models. AddModel records a finished build: the new version becomes current,
  // the previous current one superseded, and lineage rows link it to its scans.
  int NextModelVersion();
  Model AddModel(int version, const std::string& path, const nlohmann::json& parameters,
                 const std::vector<int64_t>& scan_ids);
  std::vector<Model> ListModels();

  // Jobs.
  Job CreateJob(const std::string& kind, const nlohmann::json& params, const Account& owner, int64_t session_id);
  std::optional<Job> FindJob(int64_t job_id);
  std::vector<Job> ListJobs(int64_t owner_id = 0, int limit = 100);  // newest first; 0: everyone's
  std::optional<Job> LatestJobOfSession(int64_t session_id, const std::string& kind);
  void UpdateJob(int64_t job_id, const std::string& state, double progress, const std::string& message,
                 const nlohmann::json& result = nullptr);
  // interrupted -> queued (attempts + 1); InputError if the job is not interrupted or failed.
  // params_patch (an RFC 7386 merge patch: null removes a key) changes the job's parameters.
  Job RequeueJob(int64_t job_id, const nlohmann::json& params_patch = nullptr);
  // After a crash: jobs queued or running -> interrupted, stage states queued/running -> interrupted.
  RecoveryReport MarkInterruptedWork();

  // Audit log: who saw, changed or exported which subject's data.
  void Audit(const Account& actor, const std::string& action, int64_t subject_id, const std::string& details);
  // Newest first; subject_id > 0: only the entries about that subject.
  std::vector<AuditEntry> ListAudit(int limit = 200, int64_t subject_id = 0);

  // Writes <out_dir>/<opaque id>.<ext> (the template-topology mesh) for every
  // scan in the training set and <out_dir>/manifest.json listing opaque ids and
  // checksums only: no pseudonyms, no session or subject numbers. Audited.
  ExportResult ExportTrainingSet(const std::filesystem::path& out_dir, const Account& actor);

 private:
  class Statement;
  class Transaction;
  void Exec(const std::string& sql);
  void Migrate();
  std::string HashPassword(const std::string& password) const;  // Argon2id; InputError for a bad length
  std::vector<int> FlagModelsOfScanLocked(int64_t scan_id, const std::string& reason);
  std::vector<int> RetireScanLocked(int64_t scan_id, const std::string& reason);
  LoginFailures FindLoginFailuresLocked(const char* kind, const std::string& key);
  void WriteLoginFailuresLocked(const char* kind, const std::string& key, const LoginFailures& failures);
  void AuditLocked(const Account& actor, const std::string& action, int64_t subject_id, const std::string& details);

  std::filesystem::path data_dir_;
  CatalogueOptions options_;
  sqlite3* db_ = nullptr;
  std::recursive_mutex mutex_;
};

// Random bytes as lowercase hex (libsodium randombytes_buf).
std::string RandomHex(size_t num_bytes);
// BLAKE2b-256 hex of a file, or of every regular file under a folder (sorted relative paths and contents).
std::string ChecksumPath(const std::filesystem::path& path);
// "2026-12-13T07:50:01Z"
std::string UtcNow();

}  // namespace hs::catalogue
