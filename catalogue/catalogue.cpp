#include "catalogue/catalogue.h"

#include <sodium.h>

#include <algorithm>
#include <ctime>
#include <fstream>
#include <regex>

#include "core/durable.h"
#include "core/error.h"
#include "core/file_util.h"

namespace hs::catalogue {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

void EnsureSodium() {
  static const int rc = sodium_init();
  HS_CHECK(rc >= 0, "sodium_init failed");
}

int64_t NowUnix() {
  return std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string HashToken(const std::string& token) {
  unsigned char out[32];
  crypto_generichash(out, sizeof out, reinterpret_cast<const unsigned char*>(token.data()), token.size(), nullptr, 0);
  char hex[65];
  sodium_bin2hex(hex, sizeof hex, out, sizeof out);
  return hex;
}

bool ValidPseudonym(const std::string& s) {
  static const std::regex re("[A-Za-z0-9_-]{1,64}");
  return std::regex_match(s, re);
}

bool ValidStageState(const std::string& s) {
  return s == "pending" || s == "queued" || s == "running" || s == "done" || s == "failed" || s == "interrupted";
}

// Each entry moves the schema from version i to i + 1, inside one transaction.
const std::vector<std::string>& Migrations() {
  static const std::vector<std::string> migrations = {
      R"sql(
CREATE TABLE accounts(
  id INTEGER PRIMARY KEY,
  username TEXT NOT NULL UNIQUE,
  role TEXT NOT NULL CHECK(role IN ('technician','curator','admin')),
  password_hash TEXT NOT NULL,
  created_utc TEXT NOT NULL);
CREATE TABLE login_sessions(
  id INTEGER PRIMARY KEY,
  token_hash TEXT NOT NULL UNIQUE,
  account_id INTEGER NOT NULL REFERENCES accounts(id),
  csrf_token TEXT NOT NULL,
  created_utc TEXT NOT NULL,
  expires_unix INTEGER NOT NULL);
CREATE TABLE subjects(
  id INTEGER PRIMARY KEY,
  pseudonym TEXT NOT NULL UNIQUE,
  consent TEXT NOT NULL CHECK(consent IN ('pending','given','withdrawn')),
  created_utc TEXT NOT NULL);
CREATE TABLE consent_history(
  id INTEGER PRIMARY KEY,
  subject_id INTEGER NOT NULL REFERENCES subjects(id),
  consent TEXT NOT NULL,
  actor_id INTEGER NOT NULL REFERENCES accounts(id),
  note TEXT NOT NULL,
  at_utc TEXT NOT NULL);
CREATE TABLE scan_sessions(
  id INTEGER PRIMARY KEY,
  subject_id INTEGER NOT NULL REFERENCES subjects(id),
  technician_id INTEGER NOT NULL REFERENCES accounts(id),
  capture_state TEXT NOT NULL DEFAULT 'pending',
  reconstruct_state TEXT NOT NULL DEFAULT 'pending',
  register_state TEXT NOT NULL DEFAULT 'pending',
  created_utc TEXT NOT NULL,
  updated_utc TEXT NOT NULL);
CREATE TABLE scans(
  id INTEGER PRIMARY KEY,
  opaque_id TEXT NOT NULL UNIQUE,
  session_id INTEGER NOT NULL REFERENCES scan_sessions(id),
  subject_id INTEGER NOT NULL REFERENCES subjects(id),
  path TEXT NOT NULL,
  checksum TEXT NOT NULL,
  mesh_path TEXT NOT NULL,
  in_training_set INTEGER NOT NULL DEFAULT 0,
  retired INTEGER NOT NULL DEFAULT 0,
  retired_reason TEXT NOT NULL DEFAULT '',
  created_utc TEXT NOT NULL);
CREATE TABLE models(
  id INTEGER PRIMARY KEY,
  version INTEGER NOT NULL UNIQUE,
  status TEXT NOT NULL CHECK(status IN ('current','superseded','needs_rebuild','failed')),
  status_reason TEXT NOT NULL DEFAULT '',
  path TEXT NOT NULL,
  parameters TEXT NOT NULL,
  created_utc TEXT NOT NULL);
CREATE TABLE model_scans(
  model_id INTEGER NOT NULL REFERENCES models(id),
  scan_id INTEGER NOT NULL REFERENCES scans(id),
  PRIMARY KEY(model_id, scan_id));
CREATE TABLE jobs(
  id INTEGER PRIMARY KEY,
  kind TEXT NOT NULL,
  params TEXT NOT NULL,
  owner_id INTEGER NOT NULL REFERENCES accounts(id),
  session_id INTEGER REFERENCES scan_sessions(id),
  state TEXT NOT NULL CHECK(state IN ('queued','running','done','failed','interrupted')),
  progress REAL NOT NULL DEFAULT 0,
  message TEXT NOT NULL DEFAULT '',
  result TEXT NOT NULL DEFAULT 'null',
  attempts INTEGER NOT NULL DEFAULT 1,
  created_utc TEXT NOT NULL,
  updated_utc TEXT NOT NULL);
CREATE TABLE audit_log(
  id INTEGER PRIMARY KEY,
  at_utc TEXT NOT NULL,
  actor_id INTEGER REFERENCES accounts(id),
  actor TEXT NOT NULL,
  action TEXT NOT NULL,
  subject_id INTEGER REFERENCES subjects(id),
  details TEXT NOT NULL);
CREATE INDEX scans_subject ON scans(subject_id);
CREATE INDEX model_scans_scan ON model_scans(scan_id);
CREATE INDEX jobs_owner ON jobs(owner_id);
CREATE INDEX audit_subject ON audit_log(subject_id);
)sql",
      // 2: accounts can be disabled (an admin's decision; their login sessions end with it).
      R"sql(
ALTER TABLE accounts ADD COLUMN disabled INTEGER NOT NULL DEFAULT 0;
)sql",
      // 3: failed logins outlive the process (web/login_throttle.h), per username and per client address.
      R"sql(
CREATE TABLE login_failures(
  kind TEXT NOT NULL CHECK(kind IN ('username','address')),
  key TEXT NOT NULL,
  failures INTEGER NOT NULL,
  refused_until_unix_ms INTEGER NOT NULL,
  last_failure_unix_ms INTEGER NOT NULL,
  PRIMARY KEY(kind, key)) WITHOUT ROWID;
CREATE INDEX login_failures_last ON login_failures(last_failure_unix_ms);
)sql",
      // 4: where a scan came from: 'capture' (the station's chain) or 'import' (a curator's upload).
      R"sql(
ALTER TABLE scans ADD COLUMN source TEXT NOT NULL DEFAULT 'capture';
)sql",
      // 5: failed logins also per username at one address ('pair', key "<address> <username>"), with
      // the time of that account's last successful login from there (web/login_throttle.h).
      R"sql(
CREATE TABLE login_failures_5(
  kind TEXT NOT NULL CHECK(kind IN ('username','address','pair')),
  key TEXT NOT NULL,
  failures INTEGER NOT NULL,
  refused_until_unix_ms INTEGER NOT NULL,
  last_failure_unix_ms INTEGER NOT NULL,
  last_success_unix_ms INTEGER NOT NULL DEFAULT 0,
  PRIMARY KEY(kind, key)) WITHOUT ROWID;
INSERT INTO login_failures_5(kind, key, failures, refused_until_unix_ms, last_failure_unix_ms)
  SELECT kind, key, failures, refused_until_unix_ms, last_failure_unix_ms FROM login_failures;
DROP TABLE login_failures;
ALTER TABLE login_failures_5 RENAME TO login_failures;
CREATE INDEX login_failures_last ON login_failures(last_failure_unix_ms);
)sql",
  };
  return migrations;
}

}  // namespace

std::string RoleName(Role role) {
  switch (role) {
    case Role::kTechnician: return "technician";
    case Role::kCurator: return "curator";
    case Role::kAdmin: return "admin";
  }
  return "?";
}
Role ParseRole(const std::string& name) {
  if (name == "technician") return Role::kTechnician;
  if (name == "curator") return Role::kCurator;
  if (name == "admin") return Role::kAdmin;
  throw InputError(Concat("role '", name, "': expected technician, curator or admin"));
}
std::string ConsentName(Consent c) {
  switch (c) {
    case Consent::kPending: return "pending";
    case Consent::kGiven: return "given";
    case Consent::kWithdrawn: return "withdrawn";
  }
  return "?";
}
Consent ParseConsent(const std::string& name) {
  if (name == "pending") return Consent::kPending;
  if (name == "given") return Consent::kGiven;
  if (name == "withdrawn") return Consent::kWithdrawn;
  throw InputError(Concat("consent '", name, "': expected pending, given or withdrawn"));
}

void CatalogueOptions::Check() const {
  HS_CHECK(busy_timeout_ms > 0, "busy_timeout_ms=", busy_timeout_ms);
}

std::string RandomHex(size_t num_bytes) {
  EnsureSodium();
  std::vector<unsigned char> buf(num_bytes);
  randombytes_buf(buf.data(), buf.size());
  std::string hex(2 * num_bytes + 1, '\0');
  sodium_bin2hex(hex.data(), hex.size(), buf.data(), buf.size());
  hex.pop_back();
  return hex;
}

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string ChecksumPath(const fs::path& path) {
  EnsureSodium();
  crypto_generichash_state state;
  crypto_generichash_init(&state, nullptr, 0, 32);
  std::vector<fs::path> files;
  if (fs::is_directory(path)) {
    for (const auto& e : fs::recursive_directory_iterator(path))
      if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
  } else if (fs::is_regular_file(path)) {
    files.push_back(path);
  } else {
    throw InputError(Concat(path.string(), ": no such file or folder"));
  }
  std::vector<char> buf(1 << 16);
  for (const fs::path& f : files) {
    const std::string rel = fs::is_directory(path) ? fs::relative(f, path).generic_string() : std::string();
    crypto_generichash_update(&state, reinterpret_cast<const unsigned char*>(rel.c_str()), rel.size() + 1);
    std::ifstream in(f, std::ios::binary);
    if (!in) throw InputError(Concat(f.string(), ": cannot read"));
    while (in) {
      in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
      crypto_generichash_update(&state, reinterpret_cast<const unsigned char*>(buf.data()),
                                static_cast<unsigned long long>(in.gcount()));
    }
  }
  unsigned char out[32];
  crypto_generichash_final(&state, out, sizeof out);
  char hex[65];
  sodium_bin2hex(hex, sizeof hex, out, sizeof out);
  return hex;
}

// A prepared statement with positional binds; throws with the SQL and SQLite's message.
class Catalogue::Statement {
 public:
  Statement(sqlite3* db, const std::string& sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt_, nullptr) != SQLITE_OK)
      throw std::runtime_error(Concat("catalogue: prepare '", sql, "': ", sqlite3_errmsg(db)));
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement& Bind(int i, int64_t v) { return Check(sqlite3_bind_int64(stmt_, i, v)); }
  Statement& Bind(int i, int v) { return Bind(i, static_cast<int64_t>(v)); }
  Statement& Bind(int i, double v) { return Check(sqlite3_bind_double(stmt_, i, v)); }
  Statement& Bind(int i, const std::string& v) {
    return Check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
  }
  Statement& BindNull(int i) { return Check(sqlite3_bind_null(stmt_, i)); }
  Statement& BindIdOrNull(int i, int64_t v) { return v > 0 ? Bind(i, v) : BindNull(i); }
  // true while there is a row.
  bool Step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    if (rc == SQLITE_CONSTRAINT)
      throw InputError(Concat("catalogue: constraint failed: ", sqlite3_errmsg(db_)));
    throw std::runtime_error(Concat("catalogue: ", sqlite3_errmsg(db_)));
  }
  void Run() { Step(); }
  int64_t Int(int col) { return sqlite3_column_int64(stmt_, col); }
  double Real(int col) { return sqlite3_column_double(stmt_, col); }
  std::string Text(int col) {
    const unsigned char* t = sqlite3_column_text(stmt_, col);
    return t ? reinterpret_cast<const char*>(t) : "";
  }

 private:
  Statement& Check(int rc) {
    if (rc != SQLITE_OK) throw std::runtime_error(Concat("catalogue: bind: ", sqlite3_errmsg(db_)));
    return *this;
  }
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

// BEGIN IMMEDIATE ... COMMIT; rolls back unless Commit() was reached.
class Catalogue::Transaction {
 public:
  explicit Transaction(Catalogue& c) : c_(c) { c_.Exec("BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (!done_) sqlite3_exec(c_.db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  void Commit() {
    c_.Exec("COMMIT");
    done_ = true;
  }

 private:
  Catalogue& c_;
  bool done_ = false;
};

Catalogue::Catalogue(const fs::path& data_dir, CatalogueOptions options) : data_dir_(data_dir), options_(options) {
  options_.Check();
  EnsureSodium();
  EnsureDirectory(data_dir_);
  const fs::path file = data_dir_ / "catalogue.sqlite";
  if (sqlite3_open_v2(file.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                      nullptr) != SQLITE_OK) {
    const std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw InputError(Concat(file.string(), ": cannot open: ", msg));
  }
  sqlite3_busy_timeout(db_, options_.busy_timeout_ms);
  try {
    Exec("PRAGMA foreign_keys = ON");
    Exec("PRAGMA journal_mode = WAL");
    // WAL + FULL: every commit is fsynced, so a row written after its files were synced
    // (core/durable.h) survives a power cut with them. NORMAL would lose the last commits
    // to a cut (never corrupt); a login or a job's progress could go, and so could the
    // row of a model whose files are already in place. The cost: docs/BENCHMARKS.md.
    Exec("PRAGMA synchronous = FULL");
    Migrate();
  } catch (const std::exception& e) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw InputError(Concat(file.string(), ": ", e.what()));
  }
}

Catalogue::~Catalogue() {
  if (db_) sqlite3_close(db_);
}

void Catalogue::Exec(const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err ? err : sqlite3_errmsg(db_);
    sqlite3_free(err);
    throw std::runtime_error(Concat("catalogue: ", msg));
  }
}

void Catalogue::Migrate() {
  std::lock_guard lock(mutex_);
  {
    Transaction t(*this);
    Exec("CREATE TABLE IF NOT EXISTS schema_version(version INTEGER NOT NULL, applied_utc TEXT NOT NULL)");
    t.Commit();
  }
  const int current = SchemaVersion();
  const int target = static_cast<int>(Migrations().size());
  if (current > target)
    throw InputError(Concat("schema version ", current, " is newer than this program (", target, ")"));
  for (int v = current; v < target; ++v) {
    Transaction t(*this);
    Exec(Migrations()[v]);
    Statement(db_, "INSERT INTO schema_version(version, applied_utc) VALUES(?, ?)").Bind(1, v + 1).Bind(2, UtcNow()).Run();
    t.Commit();
  }
}

int Catalogue::SchemaVersion() {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT COALESCE(MAX(version), 0) FROM schema_version");
  s.Step();
  return static_cast<int>(s.Int(0));
}

std::string Catalogue::IntegrityCheck() {
  std::lock_guard lock(mutex_);
  Statement s(db_, "PRAGMA integrity_check");
  std::string out;
  while (s.Step()) out += (out.empty() ? "" : "; ") + s.Text(0);
  Statement fk(db_, "PRAGMA foreign_key_check");
  if (fk.Step()) out += "; foreign key violation in " + fk.Text(0);
  return out;
}

// ---------------------------------------------------------------- accounts

std::string Catalogue::HashPassword(const std::string& password) const {
  if (password.size() < 8) throw InputError("password: at least 8 characters");
  if (password.size() > 1024) throw InputError("password: at most 1024 characters");
  char hash[crypto_pwhash_STRBYTES];
  using Cost = CatalogueOptions::PasswordCost;
  const auto ops = options_.password_cost == Cost::kModerate   ? crypto_pwhash_OPSLIMIT_MODERATE
                   : options_.password_cost == Cost::kTestOnly ? crypto_pwhash_OPSLIMIT_MIN
                                                               : crypto_pwhash_OPSLIMIT_INTERACTIVE;
  const size_t mem = options_.password_cost == Cost::kModerate   ? crypto_pwhash_MEMLIMIT_MODERATE
                     : options_.password_cost == Cost::kTestOnly ? crypto_pwhash_MEMLIMIT_MIN
                                                                 : crypto_pwhash_MEMLIMIT_INTERACTIVE;
  if (crypto_pwhash_str_alg(hash, password.data(), password.size(), ops, mem, crypto_pwhash_ALG_ARGON2ID13) != 0)
    throw std::runtime_error("crypto_pwhash_str: out of memory");
  return hash;
}

Account Catalogue::CreateAccount(const std::string& username, const std::string& password, Role role) {
  static const std::regex re("[A-Za-z0-9_.-]{1,64}");
  if (!std::regex_match(username, re))
    throw InputError(Concat("username '", username, "': 1 to 64 of A-Z a-z 0-9 _ . -"));
  const std::string hash = HashPassword(password);
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  {
    Statement dup(db_, "SELECT 1 FROM accounts WHERE username = ?");
    dup.Bind(1, username);
    if (dup.Step()) throw InputError(Concat("username '", username, "': already exists"));
  }
  Statement(db_, "INSERT INTO accounts(username, role, password_hash, created_utc) VALUES(?, ?, ?, ?)")
      .Bind(1, username).Bind(2, RoleName(role)).Bind(3, hash).Bind(4, UtcNow()).Run();
  Account a{sqlite3_last_insert_rowid(db_), username, role};
  AuditLocked(a, "account.create", 0, Concat("role ", RoleName(role)));
  t.Commit();
  return a;
}

std::optional<Account> Catalogue::Authenticate(const std::string& username, const std::string& password) {
  Account a;
  std::string hash;
  {
    std::lock_guard lock(mutex_);
    Statement s(db_, "SELECT id, username, role, password_hash, disabled FROM accounts WHERE username = ?");
    s.Bind(1, username);
    if (!s.Step()) {
      // Same cost as a real check, so response time does not reveal which usernames exist.
      static const std::string dummy = [] {
        char h[crypto_pwhash_STRBYTES];
        HS_CHECK(crypto_pwhash_str_alg(h, "x", 1, crypto_pwhash_OPSLIMIT_INTERACTIVE, crypto_pwhash_MEMLIMIT_INTERACTIVE,
                                       crypto_pwhash_ALG_ARGON2ID13) == 0);
        return std::string(h);
      }();
      hash = dummy;
    } else {
      a = Account{s.Int(0), s.Text(1), ParseRole(s.Text(2)), s.Int(4) != 0};
      hash = s.Text(3);
    }
  }
  // Verified outside the lock: Argon2id takes ~0.1 s and must not stall other requests.
  const bool ok = crypto_pwhash_str_verify(hash.c_str(), password.data(), password.size()) == 0;
  if (!ok || a.id == 0) return std::nullopt;
  return a;
}

int Catalogue::NumAccounts() {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT COUNT(*) FROM accounts");
  s.Step();
  return static_cast<int>(s.Int(0));
}

std::vector<Account> Catalogue::ListAccounts() {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, username, role, disabled FROM accounts ORDER BY username");
  std::vector<Account> out;
  while (s.Step()) out.push_back({s.Int(0), s.Text(1), ParseRole(s.Text(2)), s.Int(3) != 0});
  return out;
}

void Catalogue::ChangePassword(const Account& account, const std::string& new_password, const std::string& keep_token) {
  const std::string hash = HashPassword(new_password);
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  Statement(db_, "UPDATE accounts SET password_hash = ? WHERE id = ?").Bind(1, hash).Bind(2, account.id).Run();
  // Every other login of the account ends: whoever knew the old password is out.
  Statement(db_, "DELETE FROM login_sessions WHERE account_id = ? AND token_hash <> ?")
      .Bind(1, account.id).Bind(2, HashToken(keep_token)).Run();
  AuditLocked(account, "account.password_change", 0, "");
  t.Commit();
}

std::optional<Account> Catalogue::SetAccountDisabled(int64_t account_id, bool disabled, const Account& actor) {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  Statement find(db_, "SELECT id, username, role FROM accounts WHERE id = ?");
  find.Bind(1, account_id);
  if (!find.Step()) return std::nullopt;
  const Account a{find.Int(0), find.Text(1), ParseRole(find.Text(2)), disabled};
  Statement(db_, "UPDATE accounts SET disabled = ? WHERE id = ?").Bind(1, disabled ? 1 : 0).Bind(2, account_id).Run();
  if (disabled) Statement(db_, "DELETE FROM login_sessions WHERE account_id = ?").Bind(1, account_id).Run();
  AuditLocked(actor, disabled ? "account.disable" : "account.enable", 0, a.username);
  t.Commit();
  return a;
}

LoginSession Catalogue::CreateLoginSession(const Account& account, std::chrono::seconds ttl) {
  HS_CHECK(ttl.count() > 0, "ttl=", ttl.count());
  LoginSession ls;
  ls.token = RandomHex(32);
  ls.csrf_token = RandomHex(32);
  ls.expires_unix = NowUnix() + ttl.count();
  ls.account = account;
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  Statement(db_, "DELETE FROM login_sessions WHERE expires_unix < ?").Bind(1, NowUnix()).Run();
  Statement(db_, "INSERT INTO login_sessions(token_hash, account_id, csrf_token, created_utc, expires_unix) VALUES(?,?,?,?,?)")
      .Bind(1, HashToken(ls.token)).Bind(2, account.id).Bind(3, ls.csrf_token).Bind(4, UtcNow()).Bind(5, ls.expires_unix).Run();
  AuditLocked(account, "login", 0, "");
  t.Commit();
  return ls;
}

SessionLookup Catalogue::LookupLoginSession(const std::string& token) {
  SessionLookup out;
  if (token.empty() || token.size() > 256) return out;
  std::lock_guard lock(mutex_);
  Statement s(db_,
              "SELECT l.csrf_token, l.expires_unix, a.id, a.username, a.role FROM login_sessions l "
              "JOIN accounts a ON a.id = l.account_id WHERE l.token_hash = ? AND a.disabled = 0");
  s.Bind(1, HashToken(token));
  if (!s.Step()) return out;
  out.session.csrf_token = s.Text(0);
  out.session.expires_unix = s.Int(1);
  out.session.account = Account{s.Int(2), s.Text(3), ParseRole(s.Text(4))};
  out.status = out.session.expires_unix <= NowUnix() ? LookupStatus::kExpired : LookupStatus::kOk;
  return out;
}

void Catalogue::DeleteLoginSession(const std::string& token) {
  std::lock_guard lock(mutex_);
  Statement(db_, "DELETE FROM login_sessions WHERE token_hash = ?").Bind(1, HashToken(token)).Run();
}

// ---------------------------------------------------------------- failed logins

namespace {
constexpr const char* kUsernameKind = "username";
constexpr const char* kAddressKind = "address";
constexpr const char* kPairKind = "pair";
std::string PairKey(const std::string& username, const std::string& address) { return address + " " + username; }
}  // namespace

LoginFailures Catalogue::FindLoginFailuresLocked(const char* kind, const std::string& key) {
  Statement s(db_, "SELECT failures, refused_until_unix_ms, last_failure_unix_ms, last_success_unix_ms FROM login_failures "
                   "WHERE kind = ? AND key = ?");
  s.Bind(1, std::string(kind)).Bind(2, key);
  if (!s.Step()) return {};
  return {static_cast<int>(s.Int(0)), s.Int(1), s.Int(2), s.Int(3)};
}

void Catalogue::WriteLoginFailuresLocked(const char* kind, const std::string& key, const LoginFailures& f) {
  if (f.failures == 0 && f.refused_until_unix_ms == 0 && f.last_success_unix_ms == 0) {  // nothing to remember
    Statement(db_, "DELETE FROM login_failures WHERE kind = ? AND key = ?").Bind(1, std::string(kind)).Bind(2, key).Run();
    return;
  }
  Statement(db_,
            "INSERT INTO login_failures(kind, key, failures, refused_until_unix_ms, last_failure_unix_ms, last_success_unix_ms) "
            "VALUES(?,?,?,?,?,?) ON CONFLICT(kind, key) DO UPDATE SET failures = excluded.failures, "
            "refused_until_unix_ms = excluded.refused_until_unix_ms, last_failure_unix_ms = excluded.last_failure_unix_ms, "
            "last_success_unix_ms = excluded.last_success_unix_ms")
      .Bind(1, std::string(kind)).Bind(2, key).Bind(3, f.failures).Bind(4, f.refused_until_unix_ms)
      .Bind(5, f.last_failure_unix_ms).Bind(6, f.last_success_unix_ms).Run();
}

LoginFailurePair Catalogue::FindLoginFailures(const std::string& username, const std::string& address) {
  std::lock_guard lock(mutex_);
  return {FindLoginFailuresLocked(kUsernameKind, username), FindLoginFailuresLocked(kAddressKind, address),
          FindLoginFailuresLocked(kPairKind, PairKey(username, address))};
}

void Catalogue::UpdateLoginFailures(const std::string& username, const std::string& address,
                                    const std::function<void(LoginFailurePair&)>& update) {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  const std::string pair_key = PairKey(username, address);
  LoginFailurePair p{FindLoginFailuresLocked(kUsernameKind, username), FindLoginFailuresLocked(kAddressKind, address),
                     FindLoginFailuresLocked(kPairKind, pair_key)};
  update(p);
  WriteLoginFailuresLocked(kUsernameKind, username, p.by_username);
  WriteLoginFailuresLocked(kAddressKind, address, p.by_address);
  WriteLoginFailuresLocked(kPairKind, pair_key, p.by_username_at_address);
  t.Commit();
}

void Catalogue::ClearLoginFailures(const std::string& username) {
  std::lock_guard lock(mutex_);
  Statement(db_, "DELETE FROM login_failures WHERE kind = ? AND key = ?").Bind(1, std::string(kUsernameKind)).Bind(2, username).Run();
}

int Catalogue::ForgetLoginFailures(int64_t before_unix_ms) {
  std::lock_guard lock(mutex_);
  Statement(db_, "DELETE FROM login_failures WHERE last_failure_unix_ms < ? AND refused_until_unix_ms < ? "
                 "AND last_success_unix_ms < ?")
      .Bind(1, before_unix_ms).Bind(2, before_unix_ms).Bind(3, before_unix_ms).Run();
  return sqlite3_changes(db_);
}

// ---------------------------------------------------------------- subjects

namespace {
Subject ReadSubject(auto& s) {
  Subject x;
  x.id = s.Int(0);
  x.pseudonym = s.Text(1);
  x.consent = ParseConsent(s.Text(2));
  x.created_utc = s.Text(3);
  x.num_scans = static_cast<int>(s.Int(4));
  return x;
}
const char* kSubjectSelect =
    "SELECT s.id, s.pseudonym, s.consent, s.created_utc, "
    "(SELECT COUNT(*) FROM scans c WHERE c.subject_id = s.id) FROM subjects s ";
}  // namespace

Subject Catalogue::GetOrCreateSubject(const std::string& pseudonym, Consent initial, const Account& actor) {
  if (!ValidPseudonym(pseudonym))
    throw InputError("pseudonym: 1 to 64 of A-Z a-z 0-9 _ - (a pseudonymous id, never a name)");
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  {
    Statement s(db_, std::string(kSubjectSelect) + "WHERE s.pseudonym = ?");
    s.Bind(1, pseudonym);
    if (s.Step()) return ReadSubject(s);
  }
  const std::string now = UtcNow();
  Statement(db_, "INSERT INTO subjects(pseudonym, consent, created_utc) VALUES(?,?,?)")
      .Bind(1, pseudonym).Bind(2, ConsentName(initial)).Bind(3, now).Run();
  const int64_t id = sqlite3_last_insert_rowid(db_);
  Statement(db_, "INSERT INTO consent_history(subject_id, consent, actor_id, note, at_utc) VALUES(?,?,?,?,?)")
      .Bind(1, id).Bind(2, ConsentName(initial)).Bind(3, actor.id).Bind(4, std::string("recorded at registration")).Bind(5, now).Run();
  AuditLocked(actor, "subject.create", id, Concat("consent ", ConsentName(initial)));
  t.Commit();
  return Subject{id, pseudonym, initial, now, 0};
}

std::optional<Subject> Catalogue::FindSubject(int64_t subject_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kSubjectSelect) + "WHERE s.id = ?");
  s.Bind(1, subject_id);
  if (!s.Step()) return std::nullopt;
  return ReadSubject(s);
}

std::vector<Subject> Catalogue::ListSubjects() {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kSubjectSelect) + "ORDER BY s.id");
  std::vector<Subject> out;
  while (s.Step()) out.push_back(ReadSubject(s));
  return out;
}

std::vector<ConsentChange> Catalogue::ConsentHistory(int64_t subject_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_,
              "SELECT h.consent, a.username, h.note, h.at_utc FROM consent_history h JOIN accounts a ON a.id = h.actor_id "
              "WHERE h.subject_id = ? ORDER BY h.id");
  s.Bind(1, subject_id);
  std::vector<ConsentChange> out;
  while (s.Step()) out.push_back({ParseConsent(s.Text(0)), s.Text(1), s.Text(2), s.Text(3)});
  return out;
}

void Catalogue::SetConsent(int64_t subject_id, Consent consent, const std::string& note, const Account& actor) {
  if (note.size() > 1000) throw InputError("note: at most 1000 characters");
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  {
    Statement s(db_, "SELECT 1 FROM subjects WHERE id = ?");
    s.Bind(1, subject_id);
    if (!s.Step()) throw InputError(Concat("subject ", subject_id, ": not found"));
  }
  Statement(db_, "UPDATE subjects SET consent = ? WHERE id = ?").Bind(1, ConsentName(consent)).Bind(2, subject_id).Run();
  Statement(db_, "INSERT INTO consent_history(subject_id, consent, actor_id, note, at_utc) VALUES(?,?,?,?,?)")
      .Bind(1, subject_id).Bind(2, ConsentName(consent)).Bind(3, actor.id).Bind(4, note).Bind(5, UtcNow()).Run();
  std::string details = Concat("consent ", ConsentName(consent));
  if (consent == Consent::kWithdrawn) {
    std::vector<int64_t> scan_ids;
    {
      Statement s(db_, "SELECT id FROM scans WHERE subject_id = ? AND retired = 0");
      s.Bind(1, subject_id);
      while (s.Step()) scan_ids.push_back(s.Int(0));
    }
    for (int64_t id : scan_ids) RetireScanLocked(id, "consent withdrawn");
    details += Concat("; ", scan_ids.size(), " scan(s) retired");
  }
  AuditLocked(actor, "subject.consent", subject_id, details);
  t.Commit();
}

// ---------------------------------------------------------------- scan sessions

namespace {
const char* kSessionSelect =
    "SELECT x.id, x.subject_id, s.pseudonym, a.username, x.capture_state, x.reconstruct_state, x.register_state, "
    "x.created_utc, x.updated_utc FROM scan_sessions x JOIN subjects s ON s.id = x.subject_id "
    "JOIN accounts a ON a.id = x.technician_id ";
ScanSession ReadSession(auto& s) {
  return ScanSession{s.Int(0), s.Int(1), s.Text(2), s.Text(3), s.Text(4), s.Text(5), s.Text(6), s.Text(7), s.Text(8)};
}
}  // namespace

ScanSession Catalogue::StartScanSession(int64_t subject_id, const Account& technician) {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  const std::string now = UtcNow();
  Statement(db_, "INSERT INTO scan_sessions(subject_id, technician_id, created_utc, updated_utc) VALUES(?,?,?,?)")
      .Bind(1, subject_id).Bind(2, technician.id).Bind(3, now).Bind(4, now).Run();
  const int64_t id = sqlite3_last_insert_rowid(db_);
  AuditLocked(technician, "session.start", subject_id, Concat("session ", id));
  t.Commit();
  return *FindScanSession(id);
}

std::optional<ScanSession> Catalogue::FindScanSession(int64_t session_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kSessionSelect) + "WHERE x.id = ?");
  s.Bind(1, session_id);
  if (!s.Step()) return std::nullopt;
  return ReadSession(s);
}

std::vector<ScanSession> Catalogue::ListScanSessions(int64_t technician_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kSessionSelect) + "WHERE (? = 0 OR x.technician_id = ?) ORDER BY x.id DESC");
  s.Bind(1, technician_id).Bind(2, technician_id);
  std::vector<ScanSession> out;
  while (s.Step()) out.push_back(ReadSession(s));
  return out;
}

void Catalogue::SetStageState(int64_t session_id, const std::string& stage, const std::string& state) {
  if (stage != "capture" && stage != "reconstruct" && stage != "register")
    throw InputError(Concat("stage '", stage, "': expected capture, reconstruct or register"));
  if (!ValidStageState(state)) throw InputError(Concat("stage state '", state, "': unknown"));
  std::lock_guard lock(mutex_);
  Statement(db_, Concat("UPDATE scan_sessions SET ", stage, "_state = ?, updated_utc = ? WHERE id = ?"))
      .Bind(1, state).Bind(2, UtcNow()).Bind(3, session_id).Run();
}

// ---------------------------------------------------------------- scans

namespace {
const char* kScanSelect =
    "SELECT c.id, c.opaque_id, c.session_id, c.subject_id, s.pseudonym, c.path, c.checksum, c.mesh_path, "
    "c.in_training_set, c.retired, c.retired_reason, c.created_utc, c.source FROM scans c "
    "JOIN subjects s ON s.id = c.subject_id ";
Scan ReadScan(auto& s) {
  Scan x;
  x.id = s.Int(0);
  x.opaque_id = s.Text(1);
  x.session_id = s.Int(2);
  x.subject_id = s.Int(3);
  x.pseudonym = s.Text(4);
  x.path = s.Text(5);
  x.checksum = s.Text(6);
  x.mesh_path = s.Text(7);
  x.in_training_set = s.Int(8) != 0;
  x.retired = s.Int(9) != 0;
  x.retired_reason = s.Text(10);
  x.created_utc = s.Text(11);
  x.source = s.Text(12);
  return x;
}

// A scan's path in the catalogue: relative to the data folder and never above it.
void RequireDataRelative(const std::string& path) {
  const fs::path rel(path);
  if (rel.is_absolute() || std::any_of(rel.begin(), rel.end(), [](const fs::path& c) { return c == ".."; }))
    throw InputError(Concat("scan path '", path, "': must be relative to the data folder"));
}
}  // namespace

Scan Catalogue::AddScan(int64_t session_id, const std::string& path, const std::string& checksum,
                        const std::string& mesh_path) {
  for (const std::string* p : {&path, &mesh_path}) RequireDataRelative(*p);
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  int64_t subject_id = 0;
  {
    Statement s(db_, "SELECT subject_id FROM scan_sessions WHERE id = ?");
    s.Bind(1, session_id);
    if (!s.Step()) throw InputError(Concat("session ", session_id, ": not found"));
    subject_id = s.Int(0);
  }
  Statement(db_, "INSERT INTO scans(opaque_id, session_id, subject_id, path, checksum, mesh_path, created_utc) VALUES(?,?,?,?,?,?,?)")
      .Bind(1, "scan-" + RandomHex(8)).Bind(2, session_id).Bind(3, subject_id).Bind(4, path).Bind(5, checksum)
      .Bind(6, mesh_path).Bind(7, UtcNow()).Run();
  const int64_t id = sqlite3_last_insert_rowid(db_);
  t.Commit();
  return *FindScan(id);
}

Scan Catalogue::ImportScan(int64_t subject_id, const std::string& path, const std::string& checksum,
                           const Account& curator, const std::string& details) {
  if (path.empty()) throw InputError("scan path: empty");
  RequireDataRelative(path);
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  {
    Statement s(db_, "SELECT consent FROM subjects WHERE id = ?");
    s.Bind(1, subject_id);
    if (!s.Step()) throw InputError(Concat("subject ", subject_id, ": not found"));
    if (ParseConsent(s.Text(0)) == Consent::kWithdrawn)
      throw InputError(Concat("subject ", subject_id, ": consent withdrawn, no new scans"));
  }
  const std::string now = UtcNow();
  Statement(db_,
            "INSERT INTO scan_sessions(subject_id, technician_id, capture_state, created_utc, updated_utc) "
            "VALUES(?, ?, 'done', ?, ?)")
      .Bind(1, subject_id).Bind(2, curator.id).Bind(3, now).Bind(4, now).Run();
  const int64_t session_id = sqlite3_last_insert_rowid(db_);
  const std::string opaque = "scan-" + RandomHex(8);
  Statement(db_, "INSERT INTO scans(opaque_id, session_id, subject_id, path, checksum, mesh_path, created_utc, source) "
                 "VALUES(?,?,?,?,?,'',?,'import')")
      .Bind(1, opaque).Bind(2, session_id).Bind(3, subject_id).Bind(4, path).Bind(5, checksum).Bind(6, now).Run();
  const int64_t id = sqlite3_last_insert_rowid(db_);
  AuditLocked(curator, "scan.import", subject_id, Concat(opaque, " (session ", session_id, "): ", details));
  t.Commit();
  return *FindScan(id);
}

Scan Catalogue::SetScanRegistered(int64_t scan_id, const std::string& mesh_path, const Account& actor) {
  if (mesh_path.empty()) throw InputError("registered mesh path: empty");
  RequireDataRelative(mesh_path);
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  const std::optional<Scan> scan = FindScan(scan_id);
  if (!scan) throw InputError(Concat("scan ", scan_id, ": not found"));
  if (!scan->mesh_path.empty() && scan->mesh_path != mesh_path)
    throw InputError(Concat("scan ", scan_id, ": registered already (", scan->mesh_path, ")"));
  Statement(db_, "UPDATE scans SET mesh_path = ? WHERE id = ?").Bind(1, mesh_path).Bind(2, scan_id).Run();
  Statement(db_, "UPDATE scan_sessions SET reconstruct_state = 'done', register_state = 'done', updated_utc = ? WHERE id = ?")
      .Bind(1, UtcNow()).Bind(2, scan->session_id).Run();
  AuditLocked(actor, "scan.register", scan->subject_id, Concat(scan->opaque_id, " (session ", scan->session_id, "): ", mesh_path));
  t.Commit();
  return *FindScan(scan_id);
}

std::optional<Scan> Catalogue::FindScan(int64_t scan_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kScanSelect) + "WHERE c.id = ?");
  s.Bind(1, scan_id);
  if (!s.Step()) return std::nullopt;
  return ReadScan(s);
}

std::vector<Scan> Catalogue::ListScans() {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kScanSelect) + "ORDER BY c.id");
  std::vector<Scan> out;
  while (s.Step()) out.push_back(ReadScan(s));
  return out;
}

void Catalogue::SetInTrainingSet(int64_t scan_id, bool in, const Account& actor) {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  const std::optional<Scan> scan = FindScan(scan_id);
  if (!scan) throw InputError(Concat("scan ", scan_id, ": not found"));
  if (in) {
    if (scan->retired) throw InputError(Concat("scan ", scan_id, ": retired (", scan->retired_reason, ")"));
    if (scan->source == "import" && scan->mesh_path.empty())
      throw InputError(Concat("scan ", scan_id, ": imported, not registered to the template yet: it cannot enter the training set"));
    const Subject subject = *FindSubject(scan->subject_id);
    if (subject.consent != Consent::kGiven)
      throw InputError(Concat("scan ", scan_id, ": subject consent is ", ConsentName(subject.consent),
                              ", not given"));
  }
  Statement(db_, "UPDATE scans SET in_training_set = ? WHERE id = ?").Bind(1, in ? 1 : 0).Bind(2, scan_id).Run();
  AuditLocked(actor, in ? "scan.training_add" : "scan.training_remove", scan->subject_id, scan->opaque_id);
  t.Commit();
}

std::vector<int> Catalogue::FlagModelsOfScanLocked(int64_t scan_id, const std::string& reason) {
  std::vector<int> versions;
  {
    Statement s(db_,
                "SELECT m.version FROM models m JOIN model_scans ms ON ms.model_id = m.id "
                "WHERE ms.scan_id = ? AND m.status IN ('current','superseded') ORDER BY m.version");
    s.Bind(1, scan_id);
    while (s.Step()) versions.push_back(static_cast<int>(s.Int(0)));
  }
  Statement(db_,
            "UPDATE models SET status = 'needs_rebuild', status_reason = ? WHERE status IN ('current','superseded') "
            "AND id IN (SELECT model_id FROM model_scans WHERE scan_id = ?)")
      .Bind(1, reason).Bind(2, scan_id).Run();
  return versions;
}

std::vector<int> Catalogue::RetireScanLocked(int64_t scan_id, const std::string& reason) {
  const std::optional<Scan> scan = FindScan(scan_id);
  if (!scan) throw InputError(Concat("scan ", scan_id, ": not found"));
  if (scan->retired) throw InputError(Concat("scan ", scan_id, ": already retired"));
  Statement(db_, "UPDATE scans SET retired = 1, in_training_set = 0, retired_reason = ? WHERE id = ?")
      .Bind(1, reason).Bind(2, scan_id).Run();
  return FlagModelsOfScanLocked(scan_id, Concat("scan ", scan->opaque_id, " retired: ", reason));
}

std::vector<int> Catalogue::RetireScan(int64_t scan_id, const std::string& reason, const Account& actor) {
  if (reason.empty() || reason.size() > 500) throw InputError("reason: 1 to 500 characters");
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  const std::vector<int> versions = RetireScanLocked(scan_id, reason);
  std::string flagged;
  for (int v : versions) flagged += (flagged.empty() ? "" : ",") + std::to_string(v);
  AuditLocked(actor, "scan.retire", FindScan(scan_id)->subject_id,
              Concat("scan ", scan_id, ": ", reason, "; models flagged: [", flagged, "]"));
  t.Commit();
  return versions;
}

std::vector<Scan> Catalogue::TrainingSet() {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kScanSelect) +
                       "WHERE c.in_training_set = 1 AND c.retired = 0 AND s.consent = 'given' ORDER BY c.id");
  std::vector<Scan> out;
  while (s.Step()) out.push_back(ReadScan(s));
  return out;
}

// ---------------------------------------------------------------- models

int Catalogue::NextModelVersion() {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT COALESCE(MAX(version), 0) + 1 FROM models");
  s.Step();
  return static_cast<int>(s.Int(0));
}

Model Catalogue::AddModel(int version, const std::string& path, const json& parameters,
                          const std::vector<int64_t>& scan_ids) {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  Statement(db_, "UPDATE models SET status = 'superseded' WHERE status = 'current'").Run();
  Statement(db_, "INSERT INTO models(version, status, path, parameters, created_utc) VALUES(?, 'current', ?, ?, ?)")
      .Bind(1, version).Bind(2, path).Bind(3, parameters.dump()).Bind(4, UtcNow()).Run();
  const int64_t id = sqlite3_last_insert_rowid(db_);
  for (int64_t scan : scan_ids)
    Statement(db_, "INSERT INTO model_scans(model_id, scan_id) VALUES(?, ?)").Bind(1, id).Bind(2, scan).Run();
  t.Commit();
  Model m;
  m.id = id;
  m.version = version;
  m.status = "current";
  m.path = path;
  m.parameters = parameters;
  m.scan_ids = scan_ids;
  return m;
}

std::vector<Model> Catalogue::ListModels() {
  std::lock_guard lock(mutex_);
  std::vector<Model> out;
  Statement s(db_, "SELECT id, version, status, status_reason, path, created_utc, parameters FROM models ORDER BY version DESC");
  while (s.Step()) {
    Model m;
    m.id = s.Int(0);
    m.version = static_cast<int>(s.Int(1));
    m.status = s.Text(2);
    m.status_reason = s.Text(3);
    m.path = s.Text(4);
    m.created_utc = s.Text(5);
    m.parameters = json::parse(s.Text(6), nullptr, false);
    out.push_back(std::move(m));
  }
  for (Model& m : out) {
    Statement l(db_, "SELECT scan_id FROM model_scans WHERE model_id = ? ORDER BY scan_id");
    l.Bind(1, m.id);
    while (l.Step()) m.scan_ids.push_back(l.Int(0));
  }
  return out;
}

// ---------------------------------------------------------------- jobs

namespace {
const char* kJobSelect =
    "SELECT j.id, j.kind, j.params, a.username, j.owner_id, COALESCE(j.session_id, 0), j.state, j.progress, j.message, "
    "j.result, j.attempts, j.created_utc, j.updated_utc FROM jobs j JOIN accounts a ON a.id = j.owner_id ";
Job ReadJob(auto& s) {
  Job j;
  j.id = s.Int(0);
  j.kind = s.Text(1);
  j.params = json::parse(s.Text(2), nullptr, false);
  j.owner = s.Text(3);
  j.owner_id = s.Int(4);
  j.session_id = s.Int(5);
  j.state = s.Text(6);
  j.progress = s.Real(7);
  j.message = s.Text(8);
  j.result = json::parse(s.Text(9), nullptr, false);
  j.attempts = static_cast<int>(s.Int(10));
  j.created_utc = s.Text(11);
  j.updated_utc = s.Text(12);
  return j;
}
}  // namespace

Job Catalogue::CreateJob(const std::string& kind, const json& params, const Account& owner, int64_t session_id) {
  std::lock_guard lock(mutex_);
  const std::string now = UtcNow();
  Statement(db_, "INSERT INTO jobs(kind, params, owner_id, session_id, state, created_utc, updated_utc) VALUES(?,?,?,?,'queued',?,?)")
      .Bind(1, kind).Bind(2, params.dump()).Bind(3, owner.id).BindIdOrNull(4, session_id).Bind(5, now).Bind(6, now).Run();
  return *FindJob(sqlite3_last_insert_rowid(db_));
}

std::optional<Job> Catalogue::FindJob(int64_t job_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kJobSelect) + "WHERE j.id = ?");
  s.Bind(1, job_id);
  if (!s.Step()) return std::nullopt;
  return ReadJob(s);
}

std::optional<Job> Catalogue::LatestJobOfSession(int64_t session_id, const std::string& kind) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kJobSelect) + "WHERE j.session_id = ? AND j.kind = ? ORDER BY j.id DESC LIMIT 1");
  s.Bind(1, session_id).Bind(2, kind);
  if (!s.Step()) return std::nullopt;
  return ReadJob(s);
}

std::vector<Job> Catalogue::ListJobs(int64_t owner_id, int limit) {
  std::lock_guard lock(mutex_);
  Statement s(db_, std::string(kJobSelect) + "WHERE (? = 0 OR j.owner_id = ?) ORDER BY j.id DESC LIMIT ?");
  s.Bind(1, owner_id).Bind(2, owner_id).Bind(3, limit);
  std::vector<Job> out;
  while (s.Step()) out.push_back(ReadJob(s));
  return out;
}

void Catalogue::UpdateJob(int64_t job_id, const std::string& state, double progress, const std::string& message,
                          const json& result) {
  HS_CHECK(state == "queued" || state == "running" || state == "done" || state == "failed" || state == "interrupted",
           "state=", state);
  std::lock_guard lock(mutex_);
  Statement(db_, "UPDATE jobs SET state = ?, progress = ?, message = ?, result = ?, updated_utc = ? WHERE id = ?")
      .Bind(1, state).Bind(2, std::clamp(progress, 0.0, 1.0)).Bind(3, message).Bind(4, result.dump())
      .Bind(5, UtcNow()).Bind(6, job_id).Run();
}

Job Catalogue::RequeueJob(int64_t job_id, const json& params_patch) {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  const std::optional<Job> job = FindJob(job_id);
  if (!job) throw InputError(Concat("job ", job_id, ": not found"));
  if (job->state != "interrupted" && job->state != "failed")
    throw InputError(Concat("job ", job_id, ": is ", job->state, "; only interrupted or failed jobs can be resumed"));
  json params = job->params.is_object() ? job->params : json::object();
  if (params_patch.is_object()) params.merge_patch(params_patch);
  Statement(db_, "UPDATE jobs SET state = 'queued', progress = 0, message = 'resumed', attempts = attempts + 1, "
                 "params = ?, updated_utc = ? WHERE id = ?")
      .Bind(1, params.dump()).Bind(2, UtcNow()).Bind(3, job_id).Run();
  t.Commit();
  return *FindJob(job_id);
}

RecoveryReport Catalogue::MarkInterruptedWork() {
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  RecoveryReport r;
  Statement(db_, "UPDATE jobs SET state = 'interrupted', message = 'the station stopped while this job was ' || state, "
                 "updated_utc = ? WHERE state IN ('queued','running')")
      .Bind(1, UtcNow()).Run();
  r.interrupted_jobs = sqlite3_changes(db_);
  for (const char* stage : {"capture", "reconstruct", "register"}) {
    Statement(db_, Concat("UPDATE scan_sessions SET ", stage, "_state = 'interrupted' WHERE ", stage,
                          "_state IN ('queued','running')")).Run();
    r.interrupted_stages += sqlite3_changes(db_);
  }
  t.Commit();
  return r;
}

// ---------------------------------------------------------------- audit

void Catalogue::AuditLocked(const Account& actor, const std::string& action, int64_t subject_id,
                            const std::string& details) {
  Statement(db_, "INSERT INTO audit_log(at_utc, actor_id, actor, action, subject_id, details) VALUES(?,?,?,?,?,?)")
      .Bind(1, UtcNow()).BindIdOrNull(2, actor.id).Bind(3, actor.username.empty() ? "system" : actor.username)
      .Bind(4, action).BindIdOrNull(5, subject_id).Bind(6, details).Run();
}

void Catalogue::Audit(const Account& actor, const std::string& action, int64_t subject_id, const std::string& details) {
  std::lock_guard lock(mutex_);
  AuditLocked(actor, action, subject_id, details);
}

std::vector<AuditEntry> Catalogue::ListAudit(int limit, int64_t subject_id) {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, at_utc, actor, action, COALESCE(subject_id, 0), details FROM audit_log "
                   "WHERE ? = 0 OR subject_id = ? ORDER BY id DESC LIMIT ?");
  s.Bind(1, subject_id).Bind(2, subject_id).Bind(3, limit);
  std::vector<AuditEntry> out;
  while (s.Step()) out.push_back({s.Int(0), s.Text(1), s.Text(2), s.Text(3), s.Int(4), s.Text(5)});
  return out;
}

// ---------------------------------------------------------------- export

ExportResult Catalogue::ExportTrainingSet(const fs::path& out_dir, const Account& actor) {
  ExportResult r;
  r.folder = out_dir;
  if (fs::exists(out_dir)) throw InputError(Concat(out_dir.string(), ": already exists"));
  const fs::path partial = out_dir.string() + ".partial";
  fs::remove_all(partial);
  EnsureDirectory(partial);
  json items = json::array();
  std::vector<int64_t> subjects;
  for (const Scan& scan : TrainingSet()) {
    if (scan.mesh_path.empty()) {
      r.skipped.push_back(scan.opaque_id + ": no template-topology mesh yet");
      continue;
    }
    const fs::path src = data_dir_ / scan.mesh_path;
    if (!fs::is_regular_file(src)) {
      r.skipped.push_back(scan.opaque_id + ": mesh file missing");
      continue;
    }
    const std::string name = scan.opaque_id + src.extension().string();
    fs::copy_file(src, partial / name);
    items.push_back({{"scan", scan.opaque_id}, {"mesh", name}, {"blake2b", ChecksumPath(partial / name)}});
    subjects.push_back(scan.subject_id);
    ++r.num_exported;
  }
  WriteJson(partial / "manifest.json",
            {{"format", "handstation.training_set/1"}, {"created_utc", UtcNow()}, {"scans", items}});
  RenameDurably(partial, out_dir);
  std::lock_guard lock(mutex_);
  Transaction t(*this);
  for (int64_t subject : subjects) AuditLocked(actor, "export.training_set", subject, out_dir.filename().string());
  if (subjects.empty()) AuditLocked(actor, "export.training_set", 0, out_dir.filename().string() + " (empty)");
  t.Commit();
  return r;
}

}  // namespace hs::catalogue
