// The HTTP API in-process: the server on an ephemeral loopback port, httplib::Client as the browser.
#include "web/server.h"

// Eigen before httplib.h: httplib includes <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "tests/core/test_meshes.h"

#include <gtest/gtest.h>
#include <httplib.h>
#include <openssl/pem.h>
#include <openssl/x509v3.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <regex>
#include <chrono>
#include <thread>
#include <set>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include "core/error.h"
#include "core/file_util.h"
#include "tests/catalogue/test_dir.h"

namespace hs::web {
namespace {
namespace fs = std::filesystem;
using catalogue::Role;
using nlohmann::json;
using namespace std::chrono_literals;

struct Login {
  std::string cookie, csrf;
};

class Station {
 public:
  explicit Station(const std::string& name, ServerOptions o = {}, Stages stages = TestStages(20ms, 3))
      : dir(name) {
    o.data_dir = dir.path / "data";
    o.ui_dir = HS_WEB_STATIC_DIR;
    o.catalogue.password_cost = catalogue::CatalogueOptions::PasswordCost::kTestOnly;
    options = o;
    server = std::make_unique<Server>(o, std::move(stages));
    auto& c = server->catalogue();
    c.CreateAccount("tech1", "tech1-password", Role::kTechnician);
    c.CreateAccount("tech2", "tech2-password", Role::kTechnician);
    c.CreateAccount("cur", "cur-password", Role::kCurator);
    c.CreateAccount("admin", "admin-password", Role::kAdmin);
    port = server->Start();
  }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port);
    c.set_url_encode(false);
    c.set_read_timeout(20, 0);
    return c;
  }
  Login LogIn(const std::string& user) {
    auto c = Client();
    const auto r = c.Post("/api/login", json{{"username", user}, {"password", user + "-password"}}.dump(), "application/json");
    EXPECT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
    const std::string set_cookie = r->get_header_value("Set-Cookie");
    EXPECT_NE(set_cookie.find("HttpOnly"), std::string::npos);
    EXPECT_NE(set_cookie.find("SameSite=Strict"), std::string::npos);
    return {set_cookie.substr(0, set_cookie.find(';')), json::parse(r->body)["csrf_token"]};
  }
  httplib::Result Get(const Login& l, const std::string& path) {
    auto c = Client();
    return c.Get(path.c_str(), {{"Cookie", l.cookie}});
  }
  httplib::Result Post(const Login& l, const std::string& path, const json& body, bool with_csrf = true) {
    auto c = Client();
    httplib::Headers h{{"Cookie", l.cookie}};
    if (with_csrf) h.emplace("X-CSRF-Token", l.csrf);
    return c.Post(path.c_str(), h, body.dump(), "application/json");
  }
  json WaitJob(const Login& l, int64_t id) {
    for (int i = 0; i < 500; ++i) {
      const auto r = Get(l, "/api/jobs/" + std::to_string(id));
      const json j = json::parse(r->body);
      if (j["state"] != "queued" && j["state"] != "running") return j;
      std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "job " << id << " did not finish";
    return {};
  }

  // The station process ends and a new one starts on the same data folder.
  void Restart(Stages stages = TestStages(20ms, 3)) {
    server.reset();
    server = std::make_unique<Server>(options, std::move(stages));
    port = server->Start();
  }

  TempDir dir;
  ServerOptions options;
  std::unique_ptr<Server> server;
  int port = 0;
};

// A TCP connection to the station on loopback, for requests httplib will not send as written
// (raw request lines, malformed headers); -1 when it fails.
int ConnectLoopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    if (fd >= 0) ::close(fd);
    return -1;
  }
  return fd;
}

void ExpectJsonError(const httplib::Result& r, int status, const std::string& contains) {
  ASSERT_TRUE(r) << "no response";
  EXPECT_EQ(r->status, status) << r->body;
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/json") << r->body;
  const json j = json::parse(r->body, nullptr, false);
  ASSERT_TRUE(j.is_object()) << r->body;
  EXPECT_EQ(j["status"], status);
  EXPECT_NE(j["error"].get<std::string>().find(contains), std::string::npos) << j["error"];
}

TEST(WebServer, LoginMeLogout) {
  Station s("web_login");
  auto c = s.Client();
  ExpectJsonError(c.Get("/api/me"), 401, "not logged in");
  ExpectJsonError(c.Post("/api/login", R"({"username":"tech1","password":"wrong-password"})", "application/json"), 401,
                  "wrong username or password");
  ExpectJsonError(c.Post("/api/login", R"({"username":"nobody","password":"wrong-password"})", "application/json"), 401,
                  "wrong username or password");
  const Login l = s.LogIn("tech1");
  const auto me = s.Get(l, "/api/me");
  ASSERT_EQ(me->status, 200);
  EXPECT_EQ(json::parse(me->body)["role"], "technician");
  EXPECT_EQ(s.Post(l, "/api/logout", json::object())->status, 200);
  ExpectJsonError(s.Get(l, "/api/me"), 401, "not logged in");
}

TEST(LoginThrottle, WaitsDoubleAfterTheFreeFailuresAndASuccessClearsThem) {
  TempDir dir("throttle_unit");
  catalogue::Catalogue store(dir.path);
  LoginThrottle t(store, {.free_failures = 3, .first_wait = 10s, .max_wait = 60s, .address_free_failures = 5});
  const auto t0 = LoginThrottle::Clock::now();
  for (int i = 0; i < 2; ++i) {
    EXPECT_FALSE(t.Refused("tina", "10.0.0.1", t0));
    t.Failed("tina", "10.0.0.1", t0);
  }
  EXPECT_FALSE(t.Refused("tina", "10.0.0.1", t0));
  t.Failed("tina", "10.0.0.1", t0);  // the third in a row: 10 s
  EXPECT_EQ(t.Refused("tina", "10.0.0.2", t0 + 1s), 9s);  // from anywhere
  EXPECT_FALSE(t.Refused("tom", "10.0.0.2", t0 + 1s));    // other accounts are not locked out
  EXPECT_FALSE(t.Refused("tina", "10.0.0.1", t0 + 10s));
  t.Failed("tina", "10.0.0.1", t0 + 10s);  // 20 s, then 40 s, then at most 60 s
  EXPECT_EQ(t.Refused("tina", "10.0.0.1", t0 + 10s), 20s);
  t.Failed("tina", "10.0.0.1", t0 + 30s);
  EXPECT_EQ(t.Refused("tina", "10.0.0.1", t0 + 30s), 40s);
  // The address has failed 5 times now, over any usernames: it waits too, from its own first wait.
  EXPECT_EQ(t.Refused("tom", "10.0.0.1", t0 + 30s), 10s);
  t.Failed("tina", "10.0.0.1", t0 + 70s);
  EXPECT_EQ(t.Refused("tina", "10.0.0.9", t0 + 70s), 60s);
  t.Succeeded("tina", "10.0.0.1", t0 + 70s);
  EXPECT_FALSE(t.Refused("tina", "10.0.0.9", t0 + 70s));
  EXPECT_THROW(LoginThrottle(store, {.free_failures = 0}), InputError);
  EXPECT_THROW(LoginThrottle(store, {.first_wait = 10s, .max_wait = 5s}), InputError);
  EXPECT_THROW(LoginThrottle(store, {.forget_after = std::chrono::hours(0)}), InputError);
}

TEST(LoginThrottle, CountsOutliveTheThrottleAndOldRecordsAreForgotten) {
  TempDir dir("throttle_store");
  const LoginThrottleOptions o{.free_failures = 2, .first_wait = 10s, .max_wait = 60s, .address_free_failures = 3,
                               .forget_after = std::chrono::hours(1)};
  const auto t0 = LoginThrottle::Clock::now();
  {
    catalogue::Catalogue store(dir.path);
    LoginThrottle t(store, o);
    t.Failed("tina", "10.0.0.1", t0);
    t.Failed("tina", "10.0.0.1", t0);
    EXPECT_EQ(t.Refused("tina", "10.0.0.2", t0 + 1s), 9s);
  }
  catalogue::Catalogue store(dir.path);  // a new process on the same data folder
  LoginThrottle t(store, o);
  EXPECT_EQ(t.Refused("tina", "10.0.0.2", t0 + 1s), 9s);
  EXPECT_EQ(store.FindLoginFailures("tina", "10.0.0.1").by_address.failures, 2);
  t.Failed("tina", "10.0.0.1", t0 + 10s);  // the third in a row (20 s), the address's third (10 s)
  EXPECT_EQ(t.Refused("tom", "10.0.0.1", t0 + 10s), 10s);
  EXPECT_EQ(t.Refused("tina", "10.0.0.2", t0 + 10s), 20s);
  // The wall clock set back by a day: the wait is cut to max_wait from now, not a day longer.
  EXPECT_EQ(t.Refused("tina", "10.0.0.2", t0 - std::chrono::hours(24)), 60s);
  EXPECT_EQ(t.Refused("tina", "10.0.0.2", t0 - std::chrono::hours(24) + 30s), 30s);
  // An hour after the last failure (the waits long over) the records are dropped at the next failure.
  t.Failed("tom", "10.0.0.7", t0 + std::chrono::hours(2));
  EXPECT_EQ(store.FindLoginFailures("tina", "10.0.0.1").by_username.failures, 0);
  EXPECT_EQ(store.FindLoginFailures("tina", "10.0.0.1").by_address.failures, 0);
  EXPECT_EQ(store.FindLoginFailures("tom", "10.0.0.7").by_username.failures, 1);
}

TEST(WebServer, RepeatedWrongPasswordsAreThrottledEvenBeforeTheRightOne) {
  ServerOptions o;
  o.login_throttle.free_failures = 3;
  o.login_throttle.first_wait = 2s;
  Station s("web_throttle", o);
  auto c = s.Client();
  const std::string wrong = R"({"username":"tech1","password":"wrong-password"})";
  for (int i = 0; i < 3; ++i) ExpectJsonError(c.Post("/api/login", wrong, "application/json"), 401, "wrong username or password");
  const auto refused = c.Post("/api/login", R"({"username":"tech1","password":"tech1-password"})", "application/json");
  ExpectJsonError(refused, 429, "too many failed logins: try again in 2 s");
  EXPECT_EQ(refused->get_header_value("Retry-After"), "2");
  s.LogIn("tech2");  // another account logs in meanwhile
  std::this_thread::sleep_for(2100ms);
  s.LogIn("tech1");
}

TEST(WebServer, TheLoginThrottleStillRefusesAfterARestartAndASuccessClearsIt) {
  ServerOptions o;
  o.login_throttle.free_failures = 3;
  o.login_throttle.first_wait = 2s;
  Station s("web_throttle_restart", o);
  const std::string wrong = R"({"username":"tech1","password":"wrong-password"})";
  const std::string right = R"({"username":"tech1","password":"tech1-password"})";
  {
    auto c = s.Client();
    for (int i = 0; i < 3; ++i) ExpectJsonError(c.Post("/api/login", wrong, "application/json"), 401, "wrong username or password");
  }
  const auto failed_at = std::chrono::steady_clock::now();
  s.Restart();
  {
    auto c = s.Client();
    const auto refused = c.Post("/api/login", right, "application/json");
    ExpectJsonError(refused, 429, "too many failed logins: try again in ");
    const int retry_after = std::stoi(refused->get_header_value("Retry-After"));
    EXPECT_GE(retry_after, 1);
    EXPECT_LE(retry_after, 2);
  }
  s.LogIn("tech2");  // another account is not held up
  std::this_thread::sleep_until(failed_at + 2100ms);
  s.LogIn("tech1");  // clears tech1's count ...
  s.Restart();
  {
    auto c = s.Client();  // ... for good: one more wrong password is the first of a new series, not the fourth
    ExpectJsonError(c.Post("/api/login", wrong, "application/json"), 401, "wrong username or password");
  }
  s.LogIn("tech1");
}

TEST(WebServer, TheAddressLimitOfTheLoginThrottleOutlivesARestart) {
  ServerOptions o;
  o.login_throttle.free_failures = 10;
  o.login_throttle.address_free_failures = 4;
  o.login_throttle.first_wait = 2s;
  Station s("web_throttle_address", o);
  {
    auto c = s.Client();  // a guesser tries one password on each of four usernames
    for (const char* user : {"tech1", "tech2", "cur", "nobody"})
      ExpectJsonError(c.Post("/api/login", json{{"username", user}, {"password", "guess-guess"}}.dump(), "application/json"),
                      401, "wrong username or password");
  }
  const auto failed_at = std::chrono::steady_clock::now();
  s.Restart();
  {
    auto c = s.Client();  // every login from that address waits now, the right password of an untried account too
    const auto refused = c.Post("/api/login", R"({"username":"admin","password":"admin-password"})", "application/json");
    ExpectJsonError(refused, 429, "too many failed logins: try again in ");
    EXPECT_FALSE(refused->get_header_value("Retry-After").empty());
  }
  std::this_thread::sleep_until(failed_at + 2100ms);
  s.LogIn("admin");
}

// 16 wrong passwords at once: each attempt is counted before its password is checked, in one
// transaction with the check of the wait, so only the free ones reach the check.
TEST(WebServer, ParallelWrongPasswordsAreCountedBeforeTheyAreChecked) {
  ServerOptions o;
  o.login_throttle.free_failures = 5;
  Station s("web_throttle_parallel", o);
  std::atomic<int> wrong{0}, refused{0}, other{0};
  std::vector<std::thread> guessers;
  for (int i = 0; i < 16; ++i)
    guessers.emplace_back([&] {
      auto c = s.Client();
      // A request that got no answer at all never reached the throttle: 16 at once can overflow
      // the listen backlog on a loaded machine (issue 23, item 4), so it is sent again.
      auto r = c.Post("/api/login", R"({"username":"tech1","password":"wrong-password"})", "application/json");
      for (int retry = 0; !r && retry < 5; ++retry)
        r = c.Post("/api/login", R"({"username":"tech1","password":"wrong-password"})", "application/json");
      (!r ? other : r->status == 401 ? wrong : r->status == 429 ? refused : other)++;
    });
  for (auto& t : guessers) t.join();
  EXPECT_EQ(wrong, 5) << "wrong passwords checked";
  EXPECT_EQ(refused, 11);
  EXPECT_EQ(other, 0);
  s.LogIn("tech2");  // the address is not held up (its cap is looser)
}

// Behind one proxy address: a guesser's failures hold up that address, but not the accounts
// that logged in from it lately, and a user's own mistyped passwords are taken back by the
// success that follows them.
TEST(WebServer, AGuesserBehindAProxyAddressDoesNotLockOutItsUsers) {
  ServerOptions o;
  o.login_throttle.free_failures = 10;
  o.login_throttle.address_free_failures = 4;
  o.login_throttle.first_wait = 60s;
  Station s("web_throttle_proxy", o);
  auto login = [&](const std::string& user, const std::string& password) {
    auto c = s.Client();
    const auto r = c.Post("/api/login", json{{"username", user}, {"password", password}}.dump(), "application/json");
    return r ? r->status : -1;
  };
  for (int i = 0; i < 3; ++i) EXPECT_EQ(login("tech1", "mistyped-password"), 401);
  EXPECT_EQ(login("tech1", "tech1-password"), 200);  // takes its three failures off the address's count
  for (const char* user : {"tech2", "nobody", "root"}) EXPECT_EQ(login(user, "guess-guess"), 401);
  EXPECT_EQ(login("cur", "guess-guess"), 401);  // the fourth counted at the address: it waits now
  EXPECT_EQ(login("admin", "admin-password"), 429) << "an account not seen at this address waits with it";
  EXPECT_EQ(login("tech1", "tech1-password"), 200) << "an account that logged in from here is not held up";
  s.Restart();  // the same after a restart
  EXPECT_EQ(login("tech2", "tech2-password"), 429);
  EXPECT_EQ(login("tech1", "tech1-password"), 200);
  // The per-account limit still holds for a known account: ten wrong ones, then it waits too.
  for (int i = 0; i < 10; ++i) EXPECT_EQ(login("tech1", "wrong-password"), 401);
  EXPECT_EQ(login("tech1", "tech1-password"), 429);
}

// One server per data folder: a second one (a second `serve --data D`, or a restart while the old
// process still finishes its jobs) is refused with the holder's pid, and nothing of the first is
// touched: its running job and that job's partial folder stay, and the job ends done.
TEST(WebServer, ASecondServerOnABusyDataFolderIsRefusedAndTouchesNothing) {
  std::mutex m;
  std::condition_variable cv;
  bool started = false, release = false;
  Stages stages = TestStages(1ms, 1);
  stages.capture = [&, inner = stages.capture](const StageContext& ctx, const std::string& out_rel) {
    EnsureDirectory(ctx.data_dir / (out_rel + ".partial"));  // what a real capture has half written
    {
      std::unique_lock lock(m);
      started = true;
      cv.notify_all();
      cv.wait(lock, [&] { return release; });
    }
    fs::remove_all(ctx.data_dir / (out_rel + ".partial"));
    return inner(ctx, out_rel);
  };
  Station s("web_data_lock", {}, stages);
  const Login tech = s.LogIn("tech1");
  const json job = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "LOCK-1"}, {"consent", "given"}})->body)["job"];
  {
    std::unique_lock lock(m);
    ASSERT_TRUE(cv.wait_for(lock, 60s, [&] { return started; }));
  }
  const fs::path data = s.dir.path / "data";
  const fs::path partial = data / Concat("captures/session_", job["session_id"].get<int64_t>(), ".partial");
  ASSERT_TRUE(fs::is_directory(partial));
  try {
    Server second(s.options, TestStages());
    ADD_FAILURE() << "a second server opened the busy data folder";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(Concat("is in use by process ", ::getpid())), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find((data / "serve.lock").string()), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_directory(partial)) << "the second server removed the running job's partial folder";
  EXPECT_EQ(json::parse(s.Get(tech, Concat("/api/jobs/", job["id"].get<int64_t>()))->body)["state"], "running");
  EXPECT_EQ(s.server->catalogue().FindJob(job["id"])->state, "running");

  // A restart that waits: the new server gets the folder once the old one's job has finished.
  ServerOptions waiting = s.options;
  waiting.data_lock_wait = 60s;
  std::unique_ptr<Server> next;
  std::thread restart([&] { next = std::make_unique<Server>(waiting, TestStages()); });
  {
    std::lock_guard lock(m);
    release = true;
    cv.notify_all();
  }
  s.server.reset();  // stops: the running job finishes first, then the lock goes
  restart.join();
  ASSERT_TRUE(next);
  EXPECT_EQ(next->recovery().interrupted_jobs, 0);
  EXPECT_EQ(next->catalogue().FindJob(job["id"])->state, "done");
}

TEST(WebServer, PasswordChangeNeedsTheCurrentOneAndEndsTheOtherLogins) {
  Station s("web_password");
  const Login here = s.LogIn("tech1"), elsewhere = s.LogIn("tech1");
  ExpectJsonError(s.Post(here, "/api/me/password", {{"current_password", "nope-nope"}, {"new_password", "a new passphrase"}}),
                  403, "current password is wrong");
  ExpectJsonError(s.Post(here, "/api/me/password", {{"current_password", "tech1-password"}, {"new_password", "short"}}),
                  400, "new_password: password: at least 8 characters");
  ExpectJsonError(s.Post(here, "/api/me/password", {{"current_password", "tech1-password"}}), 400, "new_password");
  ExpectJsonError(s.Post(here, "/api/me/password", {{"current_password", "tech1-password"}, {"new_password", "x1x2x3x4x5"}}, false),
                  403, "X-CSRF-Token");
  EXPECT_EQ(s.Get(elsewhere, "/api/me")->status, 200);  // nothing changed so far
  const auto changed =
      s.Post(here, "/api/me/password", {{"current_password", "tech1-password"}, {"new_password", "a new passphrase"}});
  ASSERT_EQ(changed->status, 200) << changed->body;
  EXPECT_EQ(s.Get(here, "/api/me")->status, 200);
  ExpectJsonError(s.Get(elsewhere, "/api/me"), 401, "");
  auto c = s.Client();
  ExpectJsonError(c.Post("/api/login", R"({"username":"tech1","password":"tech1-password"})", "application/json"), 401, "wrong");
  EXPECT_EQ(c.Post("/api/login", R"({"username":"tech1","password":"a new passphrase"})", "application/json")->status, 200);
}

TEST(WebServer, TheAuditTrailExportsAsCsvWholeOrForOneSubject) {
  Station s("web_audit_csv");
  const Login admin = s.LogIn("admin"), tech = s.LogIn("tech1");
  const json started = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "AUD-1"}, {"consent", "given"}})->body);
  const int64_t subject = started["session"]["subject_id"];
  s.Post(tech, "/api/sessions", {{"pseudonym", "AUD-2"}, {"consent", "given"}});
  // A detail that a spreadsheet would run as a formula, and one with quotes and a comma.
  s.server->catalogue().Audit(s.server->catalogue().ListAccounts()[0], "test.note", subject, "=HYPERLINK(\"x\"), said \"hi\"");
  const auto all = s.Get(admin, "/api/audit.csv");
  ASSERT_EQ(all->status, 200) << all->body;
  EXPECT_EQ(all->get_header_value("Content-Type"), "text/csv; charset=utf-8");
  EXPECT_NE(all->get_header_value("Content-Disposition").find("attachment; filename=\"audit_"), std::string::npos);
  EXPECT_EQ(all->body.rfind("id,at_utc,actor,action,subject_id,details\r\n", 0), 0u) << all->body.substr(0, 80);
  EXPECT_NE(all->body.find("\"login\""), std::string::npos);
  EXPECT_NE(all->body.find("\"'=HYPERLINK(\"\"x\"\"), said \"\"hi\"\"\""), std::string::npos) << all->body;
  const auto one = s.Get(admin, "/api/audit.csv?subject=" + std::to_string(subject));
  ASSERT_EQ(one->status, 200) << one->body;
  EXPECT_NE(one->body.find("\"session.start\""), std::string::npos);
  EXPECT_EQ(one->body.find("\"login\""), std::string::npos) << "entries about no subject in a subject's export";
  for (std::size_t at = one->body.find("\r\n") + 2; at < one->body.size(); at = one->body.find("\r\n", at) + 2) {
    const std::string line = one->body.substr(at, one->body.find("\r\n", at) - at);
    int commas = 0;
    std::size_t field = 0;
    for (std::size_t i = 0; i < line.size() && commas < 4; ++i)  // the subject id is the fifth field
      if (line[i] == ',') field = i + 1, ++commas;
    EXPECT_EQ(line.substr(field, line.find(',', field) - field), std::to_string(subject)) << line;
  }
  ExpectJsonError(s.Get(admin, "/api/audit.csv?subject=x1"), 400, "subject: expected a subject id");
  ExpectJsonError(s.Get(admin, "/api/audit.csv?subject=999"), 404, "no such subject");
  ExpectJsonError(s.Get(tech, "/api/audit.csv"), 403, "");
  const json audit = json::parse(s.Get(admin, "/api/audit")->body);
  EXPECT_EQ(audit[0]["action"], "audit.export");  // the export of one subject's trail, audited under that subject
  EXPECT_EQ(audit[0]["subject_id"], subject);
}

TEST(WebServer, AnAdminDisablesAnAccountAndItsLoginsEnd) {
  Station s("web_disable");
  const Login admin = s.LogIn("admin"), tech = s.LogIn("tech1"), cur = s.LogIn("cur");
  const json accounts = json::parse(s.Get(admin, "/api/accounts")->body);
  int64_t tech_id = 0, admin_id = 0;
  for (const auto& a : accounts) {
    EXPECT_EQ(a["disabled"], false);
    if (a["username"] == "tech1") tech_id = a["id"];
    if (a["username"] == "admin") admin_id = a["id"];
  }
  const std::string path = "/api/accounts/" + std::to_string(tech_id) + "/disabled";
  ExpectJsonError(s.Post(cur, path, {{"disabled", true}}), 403, "");
  ExpectJsonError(s.Post(admin, path, {{"disabled", "yes"}}), 400, "disabled: expected true or false");
  ExpectJsonError(s.Post(admin, "/api/accounts/999/disabled", {{"disabled", true}}), 404, "no such account");
  ExpectJsonError(s.Post(admin, "/api/accounts/" + std::to_string(admin_id) + "/disabled", {{"disabled", true}}), 409,
                  "cannot disable their own account");
  EXPECT_EQ(s.Get(tech, "/api/me")->status, 200);
  const auto off = s.Post(admin, path, {{"disabled", true}});
  ASSERT_EQ(off->status, 200) << off->body;
  EXPECT_EQ(json::parse(off->body)["disabled"], true);
  ExpectJsonError(s.Get(tech, "/api/me"), 401, "");
  auto c = s.Client();
  ExpectJsonError(c.Post("/api/login", R"({"username":"tech1","password":"tech1-password"})", "application/json"), 403,
                  "this account is disabled");
  ExpectJsonError(c.Post("/api/login", R"({"username":"tech1","password":"wrong-password"})", "application/json"), 401,
                  "wrong username or password");  // says nothing more without the password
  ASSERT_EQ(s.Post(admin, path, {{"disabled", false}})->status, 200);
  s.LogIn("tech1");
  const json audit = json::parse(s.Get(admin, "/api/audit")->body);
  int changes = 0;
  for (const auto& a : audit) changes += a["action"] == "account.disable" || a["action"] == "account.enable";
  EXPECT_EQ(changes, 2);
}

TEST(WebServer, StateChangesNeedTheCsrfToken) {
  Station s("web_csrf");
  const Login l = s.LogIn("tech1");
  ExpectJsonError(s.Post(l, "/api/sessions", {{"pseudonym", "P-1"}}, false), 403, "X-CSRF-Token");
  Login wrong = l;
  wrong.csrf = std::string(l.csrf.size(), '0');
  ExpectJsonError(s.Post(wrong, "/api/sessions", {{"pseudonym", "P-1"}}), 403, "X-CSRF-Token");
  const Login other = s.LogIn("tech2");  // another session's token is not this session's
  wrong.csrf = other.csrf;
  ExpectJsonError(s.Post(wrong, "/api/sessions", {{"pseudonym", "P-1"}}), 403, "X-CSRF-Token");
  EXPECT_TRUE(s.server->catalogue().ListSubjects().empty());
  EXPECT_EQ(s.Post(l, "/api/sessions", {{"pseudonym", "P-1"}})->status, 201);
}

TEST(WebServer, RolesAreEnforced) {
  Station s("web_roles");
  const Login tech = s.LogIn("tech1"), cur = s.LogIn("cur"), admin = s.LogIn("admin");
  ExpectJsonError(s.Get(tech, "/api/subjects"), 403, "role technician");
  ExpectJsonError(s.Get(tech, "/api/scans"), 403, "role technician");
  ExpectJsonError(s.Post(tech, "/api/models/rebuild", json::object()), 403, "role technician");
  ExpectJsonError(s.Post(tech, "/api/scans/1/retire", {{"reason", "x"}}), 403, "role technician");
  ExpectJsonError(s.Post(cur, "/api/accounts", {{"username", "eve"}, {"password", "eve-password"}, {"role", "admin"}}), 403,
                  "role curator");
  ExpectJsonError(s.Get(cur, "/api/audit"), 403, "role curator");
  ExpectJsonError(s.Post(cur, "/api/sessions", {{"pseudonym", "P-2"}}), 403, "role curator");
  EXPECT_EQ(s.server->catalogue().NumAccounts(), 4);
  EXPECT_EQ(s.Get(cur, "/api/subjects")->status, 200);
  EXPECT_EQ(s.Post(admin, "/api/accounts", {{"username", "tech3"}, {"password", "tech3-password"}, {"role", "technician"}})->status, 200);
  EXPECT_EQ(s.Get(admin, "/api/audit")->status, 200);
  // A technician sees only their own sessions and jobs.
  const auto started = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "P-3"}})->body);
  const Login tech2 = s.LogIn("tech2");
  ExpectJsonError(s.Get(tech2, "/api/sessions/" + std::to_string(started["session"]["id"].get<int>())), 404, "no such session");
  ExpectJsonError(s.Get(tech2, "/api/jobs/" + std::to_string(started["job"]["id"].get<int>())), 404, "no such job");
}

TEST(WebServer, ExpiredSessionsGet401) {
  ServerOptions o;
  o.session_ttl = 1s;
  Station s("web_expiry", o);
  const Login l = s.LogIn("cur");
  EXPECT_EQ(s.Get(l, "/api/subjects")->status, 200);
  std::this_thread::sleep_for(2100ms);
  ExpectJsonError(s.Get(l, "/api/subjects"), 401, "session expired");
  ExpectJsonError(s.Post(l, "/api/models/rebuild", json::object()), 401, "session expired");
}

TEST(WebServer, MalformedRequestsGet4xxAndChangeNothing) {
  ServerOptions o;
  o.max_body_bytes = 4096;
  Station s("web_malformed", o);
  const Login l = s.LogIn("tech1");
  auto c = s.Client();
  const httplib::Headers h{{"Cookie", l.cookie}, {"X-CSRF-Token", l.csrf}};
  ExpectJsonError(c.Post("/api/sessions", h, "{\"pseudonym\": ", "application/json"), 400, "malformed JSON");
  ExpectJsonError(c.Post("/api/sessions", h, "[1,2]", "application/json"), 400, "must be an object");
  ExpectJsonError(c.Post("/api/sessions", h, R"({"pseudonym": 42})", "application/json"), 400, "expected a string");
  ExpectJsonError(c.Post("/api/sessions", h, R"({})", "application/json"), 400, "'pseudonym': missing");
  ExpectJsonError(c.Post("/api/sessions", h, R"({"pseudonym": "Jane Doe"})", "application/json"), 400, "pseudonym");
  ExpectJsonError(c.Post("/api/sessions", h, R"({"pseudonym": "P-1", "consent": "maybe"})", "application/json"), 400, "consent 'maybe'");
  ExpectJsonError(c.Post("/api/sessions", h, "pseudonym=P-1", "application/x-www-form-urlencoded"), 415, "application/json");
  const std::string big = json{{"pseudonym", std::string(10000, 'A')}}.dump();
  ExpectJsonError(c.Post("/api/sessions", h, big, "application/json"), 413, "too large");
  ExpectJsonError(c.Post("/api/login", std::string(100000, '{'), "application/json"), 413, "too large");
  ExpectJsonError(s.Get(l, "/api/sessions/99999999999999999999"), 400, "bad id");
  ExpectJsonError(s.Get(l, "/api/nothing-here"), 404, "no such route");
  ExpectJsonError(s.Post(l, "/api/nothing-here", json::object()), 404, "no such route");
  EXPECT_TRUE(s.server->catalogue().ListSubjects().empty());
  EXPECT_TRUE(s.server->catalogue().ListJobs().empty());
}

TEST(WebServer, StaticFilesStayInsideTheUiFolder) {
  Station s("web_traversal");
  // A file that must never be served: the catalogue itself, one level above.
  auto c = s.Client();
  const auto index = c.Get("/");
  ASSERT_EQ(index->status, 200);
  EXPECT_NE(index->get_header_value("Content-Type").find("text/html"), std::string::npos);
  EXPECT_EQ(index->get_header_value("X-Frame-Options"), "DENY");
  EXPECT_EQ(c.Get("/app.js")->status, 200);
  for (const std::string path :
       {"/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd",
        "//etc/passwd", "/%2fetc%2fpasswd", "/./index.html", "/static/..%2f..%2fcatalogue.sqlite",
        "/..%5c..%5cetc%5cpasswd", "/index.html%00.png"}) {
    const auto r = c.Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_TRUE(r->status == 400 || r->status == 404) << path << " -> " << r->status;
    EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
    EXPECT_EQ(r->body.find("SQLite format"), std::string::npos) << path;
  }
  // A raw request line with an absolute path and a dot-dot path, unchanged by any client.
  for (const std::string line : {"GET /../catalogue.sqlite HTTP/1.1", "GET /etc/passwd HTTP/1.1", "GET %2e%2e/x HTTP/1.1"}) {
    // httplib always sends a leading '/', so send the bytes ourselves.
    const int fd = ConnectLoopback(s.port);
    ASSERT_GE(fd, 0);
    const std::string msg = line + "\r\nHost: x\r\nConnection: close\r\n\r\n";
    ASSERT_EQ(::send(fd, msg.data(), msg.size(), 0), static_cast<ssize_t>(msg.size()));
    std::string reply;
    char buf[4096];
    for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) reply.append(buf, n);
    ::close(fd);
    EXPECT_TRUE(reply.rfind("HTTP/1.1 400", 0) == 0 || reply.rfind("HTTP/1.1 404", 0) == 0) << line << ":\n" << reply;
    EXPECT_EQ(reply.find("SQLite format"), std::string::npos) << line;
  }
}

TEST(WebServer, SessionScanTrainingRebuildRetireExport) {
  Station s("web_flow");
  const Login tech = s.LogIn("tech1"), cur = s.LogIn("cur");
  std::vector<int64_t> scan_ids;
  for (const std::string p : {"PAT-0001", "PAT-0002"}) {
    const auto r = s.Post(tech, "/api/sessions", {{"pseudonym", p}, {"consent", "given"}});
    ASSERT_EQ(r->status, 201) << r->body;
    const json job = s.WaitJob(tech, json::parse(r->body)["job"]["id"]);
    ASSERT_EQ(job["state"], "done") << job.dump();
    EXPECT_EQ(job["progress"], 1.0);
    scan_ids.push_back(job["result"]["scan_id"]);
    const auto session = json::parse(s.Get(tech, "/api/sessions/" + std::to_string(json::parse(r->body)["session"]["id"].get<int>()))->body);
    EXPECT_EQ(session["stages"]["capture"], "done");
    EXPECT_EQ(session["report"], true);
    // The session's report, to its technician, curators and admins (not other technicians);
    // one file name, nothing outside export/.
    const std::string files = "/api/sessions/" + std::to_string(session["id"].get<int>()) + "/files/";
    const auto report = s.Get(tech, files + "report.html");
    ASSERT_EQ(report->status, 200) << report->body;
    EXPECT_EQ(report->get_header_value("Content-Type"), "text/html; charset=utf-8");
    EXPECT_NE(report->body.find("test report"), std::string::npos);
    // The report's own inline style sheet applies; no script runs in it, nothing else loads.
    const std::string csp = report->get_header_value("Content-Security-Policy");
    EXPECT_NE(csp.find("default-src 'none'"), std::string::npos) << csp;
    EXPECT_NE(csp.find("style-src 'unsafe-inline'"), std::string::npos) << csp;
    EXPECT_NE(csp.find("form-action 'none'"), std::string::npos) << csp;
    EXPECT_EQ(csp.find("script-src"), std::string::npos) << csp;
    EXPECT_EQ(report->get_header_value_count("Content-Security-Policy"), 1u);
    // The list of the export's files, to the same readers.
    const auto listed = s.Get(tech, files.substr(0, files.size() - 1));
    ASSERT_EQ(listed->status, 200) << listed->body;
    const json list = json::parse(listed->body)["files"];
    ASSERT_EQ(list.size(), 1u) << list.dump();
    EXPECT_EQ(list[0]["name"], "report.html");
    EXPECT_EQ(list[0]["bytes"], report->body.size());
    ExpectJsonError(s.Get(s.LogIn("tech2"), files.substr(0, files.size() - 1)), 404, "no such session");
    EXPECT_EQ(s.Get(cur, files.substr(0, files.size() - 1))->status, 200);
    ExpectJsonError(s.Get(tech, files + "missing.pdf"), 404, "no such file");
    ExpectJsonError(s.Get(tech, files + "..%2Fcapture.json"), 404, "no such route");
    ExpectJsonError(s.Get(tech, files + "x..html"), 404, "no such file");
    ExpectJsonError(s.Get(s.LogIn("tech2"), files + "report.html"), 404, "no such session");
    EXPECT_EQ(s.Get(cur, files + "report.html")->status, 200);
    EXPECT_EQ(s.Get(cur, "/api/sessions/" + std::to_string(session["id"].get<int>()))->status, 200);
    EXPECT_FALSE(json::parse(s.Get(cur, "/api/sessions")->body).empty());  // curators see every session
  }
  ExpectJsonError(s.Post(cur, "/api/models/rebuild", json::object()), 409, "training set is empty");
  for (int64_t id : scan_ids)
    ASSERT_EQ(s.Post(cur, "/api/scans/" + std::to_string(id) + "/training", {{"in", true}})->status, 200);
  const auto rebuild = s.Post(cur, "/api/models/rebuild", json::object());
  ASSERT_EQ(rebuild->status, 202) << rebuild->body;
  EXPECT_EQ(s.WaitJob(cur, json::parse(rebuild->body)["id"])["state"], "done");
  json models = json::parse(s.Get(cur, "/api/models")->body);
  ASSERT_EQ(models.size(), 1u);
  EXPECT_EQ(models[0]["status"], "current");
  EXPECT_TRUE(fs::exists(s.dir.path / "data" / models[0]["path"].get<std::string>() / "model.json"));
  // The version's files, to curators; one file name, nothing outside the version's folder.
  const auto model_file = s.Get(cur, "/api/models/1/files/model.json");
  ASSERT_EQ(model_file->status, 200) << model_file->body;
  EXPECT_EQ(model_file->get_header_value("Content-Type"), "application/json");
  ExpectJsonError(s.Get(cur, "/api/models/1/files/compactness.png"), 404, "no such file");
  ExpectJsonError(s.Get(cur, "/api/models/7/files/model.json"), 404, "no such model");
  ExpectJsonError(s.Get(cur, "/api/models/1/files/..%2F..%2Fcatalogue.sqlite"), 404, "no such route");
  ExpectJsonError(s.Get(tech, "/api/models/1/files/model.json"), 403, "");

  const auto retire = s.Post(cur, "/api/scans/" + std::to_string(scan_ids[0]) + "/retire", {{"reason", "consent withdrawn"}});
  ASSERT_EQ(retire->status, 200) << retire->body;
  EXPECT_EQ(json::parse(retire->body)["models_flagged"], json::array({1}));
  models = json::parse(s.Get(cur, "/api/models")->body);
  EXPECT_EQ(models[0]["status"], "needs_rebuild");
  ExpectJsonError(s.Post(cur, "/api/scans/" + std::to_string(scan_ids[0]) + "/retire", {{"reason", "again"}}), 400, "already retired");
  ExpectJsonError(s.Post(cur, "/api/scans/424242/retire", {{"reason", "x"}}), 404, "no such scan");

  const auto exp = s.Post(cur, "/api/export", json::object());
  ASSERT_EQ(exp->status, 200) << exp->body;
  const json e = json::parse(exp->body);
  EXPECT_EQ(e["num_exported"], 1);
  const fs::path folder = s.dir.path / "data" / e["folder"].get<std::string>();
  for (const auto& f : fs::directory_iterator(folder)) {
    EXPECT_EQ(f.path().filename().string().find("PAT-"), std::string::npos);
    EXPECT_EQ(ReadTextFile(f.path()).find("PAT-"), std::string::npos) << f.path();
  }
  // The audit log names who saw and changed which subject.
  const Login admin = s.LogIn("admin");
  const json audit = json::parse(s.Get(admin, "/api/audit")->body);
  std::set<std::string> actions;
  for (const auto& a : audit) actions.insert(a["actor"].get<std::string>() + ":" + a["action"].get<std::string>());
  for (const std::string want : {"tech1:session.start", "tech1:view.session", "tech1:view.session_file", "cur:scan.training_add", "cur:scan.retire", "cur:view.model_file",
                                 "cur:model.rebuild", "cur:export.training_set"})
    EXPECT_TRUE(actions.count(want)) << want;
}

TEST(WebServer, FullQueueGets503) {
  ServerOptions o;
  o.jobs = {.num_workers = 1, .capacity = 1};
  Station s("web_full", o, TestStages(300ms, 2));
  const Login tech = s.LogIn("tech1");
  EXPECT_EQ(s.Post(tech, "/api/sessions", {{"pseudonym", "Q-1"}})->status, 201);
  std::this_thread::sleep_for(100ms);  // the first one is running, the second waits
  EXPECT_EQ(s.Post(tech, "/api/sessions", {{"pseudonym", "Q-2"}})->status, 201);
  ExpectJsonError(s.Post(tech, "/api/sessions", {{"pseudonym", "Q-3"}}), 503, "job queue full");
  const json jobs = json::parse(s.Get(tech, "/api/jobs")->body)["jobs"];
  ASSERT_EQ(jobs.size(), 3u);
  EXPECT_EQ(jobs[0]["state"], "interrupted");  // resumable later, not lost
  const json refused = json::parse(s.Get(tech, "/api/sessions/" + std::to_string(jobs[0]["session_id"].get<int>()))->body);
  EXPECT_EQ(refused["stages"]["capture"], "interrupted");
  s.server->WaitForJobs();
  const auto resumed = s.Post(tech, "/api/jobs/" + std::to_string(jobs[0]["id"].get<int>()) + "/resume", json::object());
  ASSERT_EQ(resumed->status, 200) << resumed->body;
  EXPECT_EQ(s.WaitJob(tech, jobs[0]["id"])["state"], "done");
}

TEST(WebServer, TwoTechniciansAndACuratorRebuildRunConcurrently) {
  ServerOptions o;
  o.jobs = {.num_workers = 3, .capacity = 8};
  Station s("web_concurrent", o, TestStages(150ms, 4));
  const Login t1 = s.LogIn("tech1"), t2 = s.LogIn("tech2"), cur = s.LogIn("cur");
  // A consented scan in the training set so the curator has something to rebuild.
  const auto first = json::parse(s.Post(t1, "/api/sessions", {{"pseudonym", "C-0"}, {"consent", "given"}})->body);
  const json j0 = s.WaitJob(t1, first["job"]["id"]);
  ASSERT_EQ(s.Post(cur, "/api/scans/" + std::to_string(j0["result"]["scan_id"].get<int>()) + "/training", {{"in", true}})->status, 200);

  const auto start = std::chrono::steady_clock::now();
  json a, b, r;
  std::thread ta([&] { a = json::parse(s.Post(t1, "/api/sessions", {{"pseudonym", "C-1"}})->body); });
  std::thread tb([&] { b = json::parse(s.Post(t2, "/api/sessions", {{"pseudonym", "C-2"}})->body); });
  std::thread tr([&] { r = json::parse(s.Post(cur, "/api/models/rebuild", json::object())->body); });
  ta.join(), tb.join(), tr.join();
  // While all three run (each 4 x 150 ms), status requests answer at once.
  double worst_ms = 0;
  int running_seen = 0;
  for (int i = 0; i < 20; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto st = s.Get(t1, "/api/jobs");
    worst_ms = std::max(worst_ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_EQ(st->status, 200);
    running_seen = std::max(running_seen, json::parse(st->body)["queue"]["running"].get<int>());
    std::this_thread::sleep_for(10ms);
  }
  EXPECT_EQ(running_seen, 3) << "the three jobs did not run at the same time";
  EXPECT_EQ(s.WaitJob(t1, a["job"]["id"])["state"], "done");
  EXPECT_EQ(s.WaitJob(t2, b["job"]["id"])["state"], "done");
  EXPECT_EQ(s.WaitJob(cur, r["id"])["state"], "done");
  const double total_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_LT(total_s, 3 * 0.6) << "jobs ran one after another";
  std::cout << "[ figures  ] 3 concurrent jobs of 0.6 s done in " << total_s << " s; worst /api/jobs latency "
            << worst_ms << " ms\n";
}

// A retake: the scan job stopped by the quality gate is queued again with the stage to
// start from, which the stage gets in its parameters; a later plain resume drops it.
TEST(WebServer, AFailedScanJobIsRetakenFromTheStageAsked) {
  Stages stages = TestStages(1ms, 1);
  auto seen = std::make_shared<std::vector<json>>();
  auto mutex = std::make_shared<std::mutex>();
  stages.capture = [seen, mutex, inner = stages.capture](const StageContext& ctx, const std::string& out) {
    {
      std::lock_guard lock(*mutex);
      seen->push_back(ctx.params);
      if (seen->size() <= 2) throw InputError("stage quality failed: quality gate says retake: sync skew 6.2 ms exceeds 5 ms");
    }
    return inner(ctx, out);
  };
  Station s("web_retake", {}, stages);
  const Login tech = s.LogIn("tech1"), other = s.LogIn("tech2");
  const json started = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "RT-1"}})->body);
  const int64_t job = started["job"]["id"];
  EXPECT_EQ(s.WaitJob(tech, job)["state"], "failed");
  const std::string resume = "/api/jobs/" + std::to_string(job) + "/resume";
  ExpectJsonError(s.Post(tech, resume, {{"rerun_from", 3}}), 400, "rerun_from: expected a stage name");
  ExpectJsonError(s.Post(tech, resume, {{"rerun_from", "../capture"}}), 400, "rerun_from: expected a stage name");
  ExpectJsonError(s.Post(other, resume, {{"rerun_from", "capture"}}), 404, "no such job");
  EXPECT_EQ(s.WaitJob(tech, job)["state"], "failed");  // none of those changed anything
  ASSERT_EQ(s.Post(tech, resume, {{"rerun_from", "capture"}})->status, 200);
  EXPECT_EQ(s.WaitJob(tech, job)["state"], "failed");  // the retake failed too
  ASSERT_EQ(s.Post(tech, resume, json::object())->status, 200);
  EXPECT_EQ(s.WaitJob(tech, job)["state"], "done");
  {
    std::lock_guard lock(*mutex);
    ASSERT_EQ(seen->size(), 3u);
    EXPECT_FALSE((*seen)[0].contains("rerun_from"));
    EXPECT_EQ((*seen)[1]["rerun_from"], "capture");
    EXPECT_EQ((*seen)[1]["pseudonym"], "RT-1");  // the job's own parameters are kept
    EXPECT_FALSE((*seen)[2].contains("rerun_from")) << "a plain resume re-ran from the retake's stage";
  }
  const json audit = json::parse(s.Get(s.LogIn("admin"), "/api/audit")->body);
  bool logged = false;
  for (const auto& a : audit) logged |= a["action"] == "job.resume" && a["details"].get<std::string>().find("from capture") != std::string::npos;
  EXPECT_TRUE(logged);
}

// A Stop() right after Start() once hung (httplib ignores stop() until its listener thread
// runs), seen first as a hang of the resume test below in a loaded CI run.
TEST(WebServer, StopRightAfterStartReturns) {
  TempDir dir("web_stop_start");
  ServerOptions o;
  o.data_dir = dir.path / "data";
  o.ui_dir = HS_WEB_STATIC_DIR;
  for (int i = 0; i < 50; ++i) {
    Server server(o, TestStages(1ms, 1));
    server.Start();
    server.Stop();
  }
}

TEST(WebServer, WorkInterruptedByAKillIsResumable) {
  TempDir pre("web_resume_pre");
  int64_t job_id = 0;
  ServerOptions o;
  {
    // The state a SIGKILL mid-capture leaves (see tests/catalogue/crash_test.cpp for the real kill).
    Station s("web_resume", o);
    auto& cat = s.server->catalogue();
    const catalogue::Account tech = *cat.Authenticate("tech1", "tech1-password");
    const auto subject = cat.GetOrCreateSubject("R-1", catalogue::Consent::kGiven, tech);
    const auto session = cat.StartScanSession(subject.id, tech);
    job_id = cat.CreateJob("capture", {{"session_id", session.id}}, tech, session.id).id;
    cat.UpdateJob(job_id, "running", 0.4, "capturing");
    cat.SetStageState(session.id, "capture", "running");
    EnsureDirectory(s.dir.path / "data" / "captures" / ("session_" + std::to_string(session.id)));  // half-written leftover
    s.server->Stop();
    // Reopen the same data folder: a new server marks the work interrupted.
    ServerOptions o2;
    o2.data_dir = s.dir.path / "data";
    o2.ui_dir = HS_WEB_STATIC_DIR;
    Server again(o2, TestStages(20ms, 2));
    EXPECT_EQ(again.recovery().interrupted_jobs, 1);
    EXPECT_EQ(again.recovery().interrupted_stages, 1);
    EXPECT_EQ(again.catalogue().FindJob(job_id)->state, "interrupted");
    const int port = again.Start();
    httplib::Client c("127.0.0.1", port);
    const auto login = c.Post("/api/login", R"({"username":"tech1","password":"tech1-password"})", "application/json");
    const std::string cookie = login->get_header_value("Set-Cookie").substr(0, login->get_header_value("Set-Cookie").find(';'));
    const std::string csrf = json::parse(login->body)["csrf_token"];
    const auto resumed = c.Post(("/api/jobs/" + std::to_string(job_id) + "/resume").c_str(),
                                {{"Cookie", cookie}, {"X-CSRF-Token", csrf}}, "{}", "application/json");
    ASSERT_EQ(resumed->status, 200) << resumed->body;
    again.WaitForJobs();
    const auto job = again.catalogue().FindJob(job_id);
    EXPECT_EQ(job->state, "done");
    EXPECT_EQ(job->attempts, 2);
    EXPECT_EQ(again.catalogue().ListScans().size(), 1u);
    EXPECT_EQ(again.catalogue().IntegrityCheck(), "ok");
    const auto twice = c.Post(("/api/jobs/" + std::to_string(job_id) + "/resume").c_str(),
                              {{"Cookie", cookie}, {"X-CSRF-Token", csrf}}, "{}", "application/json");
    ExpectJsonError(twice, 400, "only interrupted or failed");
  }
}


// A stand-in rig preview that counts its grabs and releases.
struct FakePreview {
  std::atomic<int> grabs{0}, releases{0};
  std::atomic<bool> fail{false};
  PreviewSource Source() {
    PreviewSource p;
    p.grab = [this] {
      if (fail) throw std::runtime_error("camera bus down");
      std::this_thread::sleep_for(30ms);
      const int n = ++grabs;
      return PreviewImage{Concat("\xFF\xD8 fake mosaic ", n), Concat("\xFF\xD8 small ", n),
                          {{"columns", 2}, {"rows", 1}, {"cameras", {{{"id", "cam00"}, {"ok", true}, {"reason", ""}},
                                                                     {{"id", "cam01"}, {"ok", false}, {"reason", "timeout"}}}}}};
    };
    p.release = [this] { ++releases; };
    return p;
  }
};

TEST(WebServer, LivePreviewIsCachedSharedAndPausedDuringCapture) {
  ServerOptions o;
  o.preview_interval = 400ms;
  FakePreview fake;
  Stages stages = TestStages(200ms, 5);
  stages.preview = fake.Source();
  Station s("web_preview", o, stages);
  const Login tech = s.LogIn("tech1");
  ExpectJsonError(s.Client().Get("/api/preview"), 401, "not logged in");
  ExpectJsonError(s.Get(s.LogIn("cur"), "/api/preview/mosaic.jpg"), 403, "may not");
  json p = json::parse(s.Get(tech, "/api/preview")->body);
  EXPECT_EQ(p["available"], true);
  EXPECT_EQ(p["paused"], false);
  EXPECT_EQ(p["frame"], 1);
  EXPECT_EQ(p["cameras"].size(), 2u);
  EXPECT_EQ(p["image"], "/api/preview/mosaic.jpg?frame=1");
  const auto img = s.Get(tech, "/api/preview/mosaic.jpg?frame=1");
  ASSERT_EQ(img->status, 200);
  EXPECT_EQ(img->get_header_value("Content-Type"), "image/jpeg");
  EXPECT_EQ(img->get_header_value("Cache-Control"), "no-store");
  EXPECT_EQ(img->body, "\xFF\xD8 fake mosaic 1");
  // The half-size picture of the same frame, for a slow network.
  EXPECT_EQ(p["image_small"], "/api/preview/mosaic.jpg?size=small&frame=1");
  EXPECT_EQ(s.Get(tech, "/api/preview/mosaic.jpg?size=small&frame=1")->body, "\xFF\xD8 small 1");
  ExpectJsonError(s.Get(tech, "/api/preview/mosaic.jpg?size=huge"), 400, "size must be full or small");
  EXPECT_EQ(fake.grabs, 1) << "a second request within the interval grabbed again";

  // After the interval, a burst of requests shares one new grab.
  std::this_thread::sleep_for(450ms);
  std::vector<std::thread> burst;
  std::atomic<int> ok{0};
  const auto burst_start = std::chrono::steady_clock::now();
  for (int i = 0; i < 8; ++i)
    burst.emplace_back([&] { ok += s.Get(tech, "/api/preview/mosaic.jpg")->status == 200; });
  for (auto& t : burst) t.join();
  const auto burst_time = std::chrono::steady_clock::now() - burst_start;
  EXPECT_EQ(ok, 8);
  // One grab per interval: exactly one new grab when the burst fits in the interval (it
  // does on an idle machine; under CI load the 8 logins' checks can take longer).
  const int after_burst = fake.grabs;
  if (burst_time < o.preview_interval) {
    EXPECT_EQ(after_burst, 2);
  } else {
    EXPECT_LE(after_burst, 2 + static_cast<int>(burst_time / o.preview_interval)) << "more grabs than intervals";
  }

  // A capture frees the cameras and pauses the preview until it ends.
  const auto started = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "PV-1"}})->body);
  std::this_thread::sleep_for(450ms);
  p = json::parse(s.Get(tech, "/api/preview")->body);
  EXPECT_EQ(p["paused"], true);
  EXPECT_EQ(p["frame"], after_burst);
  EXPECT_GE(fake.releases, 1);
  EXPECT_EQ(fake.grabs, after_burst) << "the preview grabbed while a capture ran";
  EXPECT_EQ(s.WaitJob(tech, started["job"]["id"])["state"], "done");
  std::this_thread::sleep_for(450ms);
  p = json::parse(s.Get(tech, "/api/preview")->body);
  EXPECT_EQ(p["paused"], false);
  EXPECT_EQ(p["frame"], after_burst + 1);

  fake.fail = true;
  std::this_thread::sleep_for(450ms);
  ExpectJsonError(s.Get(tech, "/api/preview/mosaic.jpg"), 503, "preview failed: camera bus down");

  // A stage that is done with the cameras early (the scan chain after its capture
  // stage) lets the preview resume while the job goes on.
  Stages early = TestStages(20ms, 1);
  early.preview = fake.Source();
  early.capture = [](const StageContext& ctx, const std::string& out_rel) {
    std::this_thread::sleep_for(200ms);
    ctx.cameras_done();
    std::this_thread::sleep_for(1200ms);
    EnsureDirectory(ctx.data_dir / out_rel);
    return CaptureOutput{out_rel, "", json::object()};
  };
  fake.fail = false;
  Station chain("web_preview_chain", o, early);
  const Login tc = chain.LogIn("tech1");
  const auto job = json::parse(chain.Post(tc, "/api/sessions", {{"pseudonym", "PV-2"}})->body)["job"];
  std::this_thread::sleep_for(100ms);
  ExpectJsonError(chain.Get(tc, "/api/preview"), 409, "a capture is running");  // no picture yet
  std::this_thread::sleep_for(400ms);
  p = json::parse(chain.Get(tc, "/api/preview")->body);
  EXPECT_EQ(p["paused"], false) << "the preview did not resume after the stage released the cameras";
  EXPECT_EQ(json::parse(chain.Get(tc, Concat("/api/jobs/", job["id"].get<int>()))->body)["state"], "running");
  EXPECT_EQ(chain.WaitJob(tc, job["id"])["state"], "done");

  Station none("web_no_preview");
  const Login t = none.LogIn("tech1");
  EXPECT_EQ(json::parse(none.Get(t, "/api/preview")->body)["available"], false);
  ExpectJsonError(none.Get(t, "/api/preview/mosaic.jpg"), 404, "no rig preview");
}

TEST(WebServer, QualityVerdictWithTheFailedCamerasImages) {
  Stages stages = TestStages(20ms, 2);
  std::vector<fs::path> thumbnailed;
  std::mutex m;
  stages.thumbnail = [&](const fs::path& image, int max_px) {
    std::lock_guard lock(m);
    thumbnailed.push_back(image);
    return Concat("thumb ", image.filename().string(), " ", max_px);
  };
  Station s("web_quality", {}, stages);
  const Login tech = s.LogIn("tech1"), other = s.LogIn("tech2"), cur = s.LogIn("cur");
  const auto r = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "QG-1"}})->body);
  ASSERT_EQ(s.WaitJob(tech, r["job"]["id"])["state"], "done");
  const std::string base = Concat("/api/sessions/", r["session"]["id"].get<int>());
  EXPECT_EQ(json::parse(s.Get(tech, base + "/quality")->body)["available"], false);
  ExpectJsonError(s.Get(tech, base + "/images/cam01.jpg"), 404, "no captured images");

  // A capture-only session: the set's images and quality.json beside them.
  const fs::path folder = s.dir.path / "data" / "captures" / Concat("session_", r["session"]["id"].get<int>());
  WriteTextAtomically(folder / "cam00.png", "png 0");
  WriteTextAtomically(folder / "cam01.png", "png 1");
  fs::create_symlink(s.dir.path / "data" / "catalogue.sqlite", folder / "link.png");
  WriteJson(folder / "metadata.json",
            {{"cameras", {{{"id", "cam00"}, {"file", "cam00.png"}}, {{"id", "cam01"}, {"file", "cam01.png"}},
                          {{"id", "evil"}, {"file", "../../catalogue.sqlite"}}, {{"id", "dots"}, {"file", ".."}},
                          {{"id", "link"}, {"file", "link.png"}}}}});
  WriteJson(folder / "quality.json",
            {{"verdict", "retake"}, {"reasons", {"1 blurred image (cam01)", "1 camera missing (cam02)"}},
             {"missing", {"cam02"}}, {"sync_skew_ms", 0.4},
             {"cameras", {{{"id", "cam00"}, {"problems", json::array()}, {"sharpness", 300}},
                          {{"id", "cam01"}, {"problems", {"blurred: sharpness 12 < 50"}}, {"sharpness", 12}}}}});
  const auto q = s.Get(tech, base + "/quality");
  ASSERT_EQ(q->status, 200) << q->body;
  const json qj = json::parse(q->body);
  EXPECT_EQ(qj["verdict"], "retake");
  EXPECT_EQ(qj["source"], "image checks after the capture");
  EXPECT_EQ(qj["cameras_checked"], 2);
  EXPECT_EQ(qj["reasons"].size(), 2u);
  ASSERT_EQ(qj["failed"].size(), 2u);
  EXPECT_EQ(qj["failed"][0]["id"], "cam01");
  EXPECT_EQ(qj["failed"][0]["image"], base + "/images/cam01.jpg");
  EXPECT_EQ(qj["failed"][1]["id"], "cam02");
  EXPECT_TRUE(qj["failed"][1]["image"].is_null());
  EXPECT_EQ(json::parse(s.Get(tech, base)->body)["quality"], "retake");

  const auto thumb = s.Get(tech, base + "/images/cam01.jpg");
  ASSERT_EQ(thumb->status, 200) << thumb->body;
  EXPECT_EQ(thumb->get_header_value("Content-Type"), "image/jpeg");
  EXPECT_EQ(thumb->body, "thumb cam01.png 320");
  EXPECT_EQ(s.Get(cur, base + "/images/cam01.jpg")->status, 200);  // curators read every session
  const Login admin = s.LogIn("admin");
  EXPECT_EQ(s.Get(admin, base + "/images/cam01.jpg")->status, 200);  // admins read every session
  ExpectJsonError(s.Get(other, base + "/images/cam01.jpg"), 404, "no such session");
  ExpectJsonError(s.Get(other, base + "/quality"), 404, "no such session");
  ExpectJsonError(s.Get(tech, base + "/images/cam09.jpg"), 404, "no image of camera cam09");
  ExpectJsonError(s.Get(tech, base + "/images/evil.jpg"), 400, "outside the session folder");
  ExpectJsonError(s.Get(tech, base + "/images/dots.jpg"), 400, "outside the session folder");
  ExpectJsonError(s.Get(tech, base + "/images/link.jpg"), 400, "outside the session folder");
  ExpectJsonError(s.Get(tech, base + "/images/..%2Fcam01.jpg"), 404, "no such route");
  ExpectJsonError(s.Get(tech, base + "/images/cam01.png"), 404, "no such route");
  ExpectJsonError(s.Get(tech, "/api/sessions/999/images/cam01.jpg"), 404, "no such session");
  for (const fs::path& p : thumbnailed) EXPECT_EQ(p.filename(), "cam01.png");

  // The scan chain's layout: a retake verdict stops the chain in quality.failed/.
  fs::remove(folder / "quality.json");
  EnsureDirectory(folder / "quality.failed");
  EnsureDirectory(folder / "capture" / "set");
  WriteJson(folder / "quality.failed" / "report.json",
            {{"verdict", "retake"}, {"reasons", {"hand coverage"}}, {"missing", json::array()},
             {"cameras", {{{"id", "cam05"}, {"problems", {"hand coverage 0.01 < 0.05"}}}}}});
  WriteTextAtomically(folder / "capture" / "set" / "cam05.png", "png 5");
  WriteJson(folder / "capture" / "set" / "metadata.json", {{"cameras", {{{"id", "cam05"}, {"file", "cam05.png"}}}}});
  const json chain = json::parse(s.Get(tech, base + "/quality")->body);
  EXPECT_NE(chain["source"].get<std::string>().find("stopped the chain"), std::string::npos) << chain.dump();
  EXPECT_EQ(chain["failed"][0]["image"], base + "/images/cam05.jpg");
  EXPECT_EQ(s.Get(tech, base + "/images/cam05.jpg")->body, "thumb cam05.png 320");

  // Without a thumbnail function the image itself is served.
  Station raw("web_quality_raw");
  const Login t = raw.LogIn("tech1");
  const auto r2 = json::parse(raw.Post(t, "/api/sessions", {{"pseudonym", "QG-2"}})->body);
  ASSERT_EQ(raw.WaitJob(t, r2["job"]["id"])["state"], "done");
  const fs::path f2 = raw.dir.path / "data" / "captures" / Concat("session_", r2["session"]["id"].get<int>());
  WriteTextAtomically(f2 / "cam00.png", "png 0");
  WriteJson(f2 / "metadata.json", {{"cameras", {{{"id", "cam00"}, {"file", "cam00.png"}}}}});
  const auto plain = raw.Get(t, Concat("/api/sessions/", r2["session"]["id"].get<int>(), "/images/cam00.jpg"));
  EXPECT_EQ(plain->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(plain->body, "png 0");

  std::set<std::string> actions;
  for (const auto& a : json::parse(s.Get(admin, "/api/audit")->body))
    actions.insert(a["actor"].get<std::string>() + ":" + a["action"].get<std::string>());
  EXPECT_TRUE(actions.count("tech1:view.session_quality"));
  EXPECT_TRUE(actions.count("tech1:view.session_image"));
  EXPECT_TRUE(actions.count("admin:view.session_image"));
}

TEST(WebServer, SessionsSayWhenTheDeviationMeshExists) {
  Station s("web_deviation");
  const Login tech = s.LogIn("tech1");
  const auto r = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "DV-1"}})->body);
  ASSERT_EQ(s.WaitJob(tech, r["job"]["id"])["state"], "done");
  const std::string base = Concat("/api/sessions/", r["session"]["id"].get<int>());
  EXPECT_EQ(json::parse(s.Get(tech, base)->body)["deviation"], false);
  const fs::path ply = s.dir.path / "data" / "captures" / Concat("session_", r["session"]["id"].get<int>()) / "export" / "deviation.ply";
  WriteTextAtomically(ply, "ply\nformat ascii 1.0\nend_header\n");
  EXPECT_EQ(json::parse(s.Get(tech, base)->body)["deviation"], true);
  const auto f = s.Get(tech, base + "/files/deviation.ply");
  ASSERT_EQ(f->status, 200);
  EXPECT_EQ(f->body.rfind("ply\n", 0), 0u);
}

// A deviation PLY as the export writes it: a sphere of radius 50 mm with a heat map
// along z (red at the top, blue at the bottom), binary, double coordinates.
TriangleMesh HeatSphere(int subdivisions) {
  TriangleMesh m = test::Icosphere(50, subdivisions);
  m.colors.resize(m.NumVertices(), 3);
  for (int v = 0; v < m.NumVertices(); ++v) {
    const int red = static_cast<int>(std::lround(255.0 * (m.V(v, 2) + 50.0) / 100.0));
    m.colors.row(v) << static_cast<std::uint8_t>(red), 0, static_cast<std::uint8_t>(255 - red);
  }
  return m;
}

TEST(WebServer, TheViewerGetsADecimatedMeshCachedUntilTheOriginalChanges) {
  Station s("web_decimate");
  const Login tech = s.LogIn("tech1"), other = s.LogIn("tech2"), cur = s.LogIn("cur"), admin = s.LogIn("admin");
  const auto r = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "DM-1"}})->body);
  ASSERT_EQ(s.WaitJob(tech, r["job"]["id"])["state"], "done");
  const int session = r["session"]["id"];
  const std::string file = Concat("/api/sessions/", session, "/files/deviation.ply");
  const fs::path data = s.dir.path / "data";
  const fs::path ply = data / "captures" / Concat("session_", session) / "export" / "deviation.ply";
  const TriangleMesh original = HeatSphere(5);  // 20 480 faces
  WriteMesh(ply, original);
  const std::string scan_files = catalogue::ChecksumPath(ply.parent_path().parent_path());

  const auto full = s.Get(tech, file);
  ASSERT_EQ(full->status, 200);
  const auto small = s.Get(tech, file + "?faces=2000");
  ASSERT_EQ(small->status, 200) << small->body;
  EXPECT_EQ(small->get_header_value("X-Mesh-Original-Faces"), "20480");
  const TriangleMesh got = ParseMesh(small->body, MeshFormat::kPlyBinary, "decimated response");
  EXPECT_EQ(small->get_header_value("X-Mesh-Faces"), std::to_string(got.NumFaces()));
  EXPECT_LE(got.NumFaces(), 2000);
  EXPECT_GE(got.NumFaces(), 1900);
  EXPECT_LT(small->body.size() * 5, full->body.size()) << small->body.size() << " vs " << full->body.size() << " bytes";
  EXPECT_LT(CompareSurfaces(got, original).hausdorff, 0.5) << "mm from the original";
  ASSERT_TRUE(got.HasColors());
  for (int v = 0; v < got.NumVertices(); ++v) {  // the heat map stays where it was
    const double red = 255.0 * (got.V(v, 2) + 50.0) / 100.0;
    ASSERT_NEAR(got.colors(v, 0), red, 4.0) << "vertex " << v << " at z " << got.V(v, 2);
    ASSERT_NEAR(got.colors(v, 2), 255.0 - red, 4.0) << "vertex " << v;
  }

  // Cached outside the session folder (whose checksum is the scan's), served again as it was.
  const fs::path cache = data / "cache" / Concat("session_", session);
  ASSERT_TRUE(fs::is_directory(cache));
  const auto again = s.Get(cur, file + "?faces=2000");
  ASSERT_EQ(again->status, 200);
  EXPECT_EQ(again->body, small->body);
  EXPECT_EQ(catalogue::ChecksumPath(ply.parent_path().parent_path()), scan_files) << "the session folder changed";
  for (const auto& e : fs::directory_iterator(cache)) EXPECT_EQ(e.path().string().find(".tmp-"), std::string::npos) << e.path();

  // A new original replaces the cached copy (and its old entries are removed).
  const TriangleMesh coarser = HeatSphere(4);  // 5 120 faces
  WriteMesh(ply, coarser);
  const auto changed = s.Get(tech, file + "?faces=2000");
  ASSERT_EQ(changed->status, 200);
  EXPECT_EQ(changed->get_header_value("X-Mesh-Original-Faces"), "5120");
  int entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(cache)) ++entries;
  EXPECT_EQ(entries, 2) << "one mesh and its face counts";
  // More faces asked than the file has: the file as it is.
  const auto whole = s.Get(tech, file + "?faces=100000");
  ASSERT_EQ(whole->status, 200);
  EXPECT_EQ(whole->get_header_value("X-Mesh-Faces"), "5120");
  EXPECT_EQ(whole->body, ReadTextFile(ply));

  for (const char* bad : {"", "abc", "0", "-5", "99", "12.5", "2000x", "3000000", "99999999999999999999"})
    ExpectJsonError(s.Get(tech, file + "?faces=" + bad), 400, "faces: ");
  ExpectJsonError(s.Get(tech, Concat("/api/sessions/", session, "/files/report.html?faces=2000")), 400,
                  "only mesh files (.ply, .obj, .stl) can be decimated, not 'report.html'");
  ExpectJsonError(s.Get(other, file + "?faces=2000"), 404, "no such session");
  ExpectJsonError(s.Client().Get((file + "?faces=2000").c_str()), 401, "not logged in");
  ExpectJsonError(s.Get(tech, Concat("/api/sessions/", session, "/files/missing.ply?faces=2000")), 404, "no such file");
  EXPECT_EQ(s.Get(admin, file + "?faces=2000")->status, 200);

  std::vector<std::string> rows;
  for (const auto& a : json::parse(s.Get(admin, "/api/audit")->body))
    if (a["action"] == "view.session_file") rows.push_back(a["actor"].get<std::string>() + ": " + a["details"].get<std::string>());
  const auto has = [&](const std::string& row) { return std::find(rows.begin(), rows.end(), row) != rows.end(); };
  EXPECT_TRUE(has(Concat("tech1: session ", session, ": deviation.ply (", got.NumFaces(), " of 20480 faces)")));
  EXPECT_TRUE(has(Concat("cur: session ", session, ": deviation.ply (", got.NumFaces(), " of 20480 faces, cached)")));
  EXPECT_TRUE(has(Concat("tech1: session ", session, ": deviation.ply (5120 of 5120 faces)")));
}

// A curator's upload: one multipart part named "mesh" (and "units" unless empty).
httplib::Result Upload(Station& s, const Login& l, int64_t subject, const std::string& file_name, const std::string& bytes,
                       bool with_csrf = true, const std::optional<std::string>& units = {}) {
  auto c = s.Client();
  httplib::Headers h{{"Cookie", l.cookie}};
  if (with_csrf) h.emplace("X-CSRF-Token", l.csrf);
  httplib::MultipartFormDataItems items{{"mesh", bytes, file_name, "application/octet-stream"}};
  if (units) items.push_back({"units", *units, "", ""});
  return c.Post(Concat("/api/subjects/", subject, "/scans").c_str(), h, items);
}

// Every file under the data folder but the catalogue's own, and the catalogue's session and scan counts.
std::string DataSnapshot(Station& s) {
  std::set<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(s.dir.path / "data"))
    if (e.path().filename().string().rfind("catalogue.sqlite", 0) != 0) files.insert(e.path().string());
  std::string out = Concat(s.server->catalogue().ListScanSessions().size(), " sessions, ",
                           s.server->catalogue().ListScans().size(), " scans:");
  for (const auto& f : files) out += " " + f;
  return out;
}

std::string MeshBytes(const TriangleMesh& mesh, const std::string& ext) {
  TempDir tmp("web_mesh_bytes");
  WriteMesh(tmp.path / ("m" + ext), mesh);
  return ReadTextFile(tmp.path / ("m" + ext));
}

TEST(WebServer, ACuratorUploadsAScanMeshStoredUnderANameOfTheServersChoosing) {
  Stages no_registration = TestStages(20ms, 3);  // the import alone (its registration: the tests below)
  no_registration.register_import = nullptr;
  Station s("web_upload", {}, no_registration);
  const Login cur = s.LogIn("cur"), admin = s.LogIn("admin");
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("UP-1", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const std::string ply = MeshBytes(HeatSphere(3), ".ply");  // 1280 faces, with colours
  const auto r = Upload(s, cur, subject.id, "Jane Doe right hand.PLY", ply);
  ASSERT_EQ(r->status, 201) << r->body;
  const json j = json::parse(r->body);
  EXPECT_EQ(j["scan"]["source"], "import");
  EXPECT_EQ(j["scan"]["subject_id"], subject.id);
  EXPECT_EQ(j["scan"]["has_mesh"], false) << "not of the template's topology";
  EXPECT_EQ(j["scan"]["registration"]["state"], "unavailable") << "a station without a registration stage queues none";
  EXPECT_TRUE(j["job"].is_null());
  EXPECT_EQ(j["mesh"]["format"], "ply");
  EXPECT_EQ(j["mesh"]["faces"], 1280);
  EXPECT_EQ(j["mesh"]["colors"], true);
  EXPECT_EQ(j["mesh"]["bytes"], ply.size());
  const std::string rel = j["scan"]["path"];
  EXPECT_TRUE(std::regex_match(rel, std::regex("imports/import_[0-9a-f]{16}"))) << rel;
  const fs::path folder = s.dir.path / "data" / rel;
  EXPECT_EQ(ReadTextFile(folder / "scan.ply"), ply);
  EXPECT_EQ(j["scan"]["checksum"], catalogue::ChecksumPath(folder));
  const json meta = ReadJson(folder / "import.json");
  EXPECT_EQ(meta["faces"], 1280);
  EXPECT_EQ(meta["imported_by"], "cur");
  EXPECT_EQ(meta.dump().find("Jane"), std::string::npos) << "the client's file name is stored nowhere";
  const auto scans = json::parse(s.Get(cur, "/api/scans")->body);
  ASSERT_EQ(scans.size(), 1u);
  EXPECT_EQ(scans[0]["source"], "import");
  ExpectJsonError(s.Post(cur, Concat("/api/scans/", scans[0]["id"].get<int>(), "/training"), {{"in", true}}), 400,
                  "imported, not registered to the template yet");
  const auto session = cat.FindScanSession(j["scan"]["session_id"].get<int64_t>());
  ASSERT_TRUE(session.has_value());
  EXPECT_EQ(session->technician, "cur");
  bool audited = false;
  for (const auto& a : json::parse(s.Get(admin, "/api/audit")->body)) {
    EXPECT_EQ(a["details"].get<std::string>().find("Jane"), std::string::npos);
    if (a["action"] == "scan.import" && a["subject_id"] == subject.id && a["actor"] == "cur") {
      audited = true;
      EXPECT_NE(a["details"].get<std::string>().find(j["scan"]["opaque_id"].get<std::string>()), std::string::npos);
      EXPECT_NE(a["details"].get<std::string>().find("1280 faces"), std::string::npos) << a["details"];
    }
  }
  EXPECT_TRUE(audited);

  // OBJ and STL too (any case of the extension), and an admin may import.
  const std::string obj = "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  const auto o = Upload(s, cur, subject.id, "scan.obj", obj);
  ASSERT_EQ(o->status, 201) << o->body;
  EXPECT_EQ(ReadTextFile(s.dir.path / "data" / json::parse(o->body)["scan"]["path"].get<std::string>() / "scan.obj"), obj);
  const auto stl = Upload(s, admin, subject.id, "SCAN.Stl", MeshBytes(test::Icosphere(40, 2), ".stl"));
  ASSERT_EQ(stl->status, 201) << stl->body;
  EXPECT_EQ(json::parse(stl->body)["mesh"]["faces"], 320);
  EXPECT_EQ(json::parse(s.Get(admin, "/api/health")->body)["max_upload_bytes"], s.options.max_upload_bytes);

  // File names that would leave the folder change nothing: the name is never a path.
  const std::string outside = Concat("hs_upload_escape_", ::getpid(), ".ply");
  for (const std::string& name : {"../../../../../../tmp/" + outside, "..\\..\\" + outside, "/tmp/" + outside,
                                 "imports/../../" + outside, "./.././" + outside, "%2e%2e%2f" + outside}) {
    const auto t = Upload(s, cur, subject.id, name, ply);
    ASSERT_EQ(t->status, 201) << name << ": " << t->body;
    const std::string p = json::parse(t->body)["scan"]["path"];
    EXPECT_TRUE(std::regex_match(p, std::regex("imports/import_[0-9a-f]{16}"))) << name << " -> " << p;
  }
  EXPECT_FALSE(fs::exists(fs::temp_directory_path() / outside));
  EXPECT_FALSE(fs::exists(s.dir.path / outside));
  EXPECT_FALSE(fs::exists(s.dir.path / "data" / outside));
  int folders = 0;
  for (const auto& e : fs::directory_iterator(s.dir.path / "data" / "imports")) {
    EXPECT_TRUE(std::regex_match(e.path().filename().string(), std::regex("import_[0-9a-f]{16}"))) << e.path();
    std::set<std::string> inside;
    for (const auto& f : fs::directory_iterator(e.path())) inside.insert(f.path().filename().string());
    EXPECT_EQ(inside.size(), 2u) << e.path();
    EXPECT_EQ(inside.count("import.json"), 1u) << e.path();
    ++folders;
  }
  EXPECT_EQ(folders, 9);
  EXPECT_EQ(cat.ListScans().size(), 9u);
}

TEST(WebServer, RefusedUploadsSayWhyAndLeaveNothingBehind) {
  ServerOptions o;
  o.max_upload_bytes = 256 * 1024;
  Station s("web_upload_refused", o);
  const Login cur = s.LogIn("cur"), tech = s.LogIn("tech1");
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("UP-2", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const catalogue::Subject gone = cat.GetOrCreateSubject("UP-3", catalogue::Consent::kWithdrawn, cat.ListAccounts()[0]);
  const std::string ply = MeshBytes(HeatSphere(3), ".ply");
  std::string point_cloud = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                            "end_header\n0 0 0\n1 0 0\n0 1 0\n";
  const std::string before = DataSnapshot(s);
  const auto expect_refused = [&](const httplib::Result& r, int status, const std::string& contains, const std::string& what) {
    SCOPED_TRACE(what);
    ExpectJsonError(r, status, contains);
    EXPECT_EQ(DataSnapshot(s), before) << "something was left behind";
  };
  expect_refused(Upload(s, cur, subject.id, "big.ply", std::string(300 * 1024, 'x')), 413,
                 "upload too large: the limit is 256 KiB (262144 bytes)", "oversized");
  expect_refused(Upload(s, cur, subject.id, "half.ply", ply.substr(0, ply.size() / 2)), 400, "mesh", "truncated PLY");
  expect_refused(Upload(s, cur, subject.id, "bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n"), 400, "mesh", "OBJ index out of range");
  expect_refused(Upload(s, cur, subject.id, "nan.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), 400, "mesh", "NaN");
  expect_refused(Upload(s, cur, subject.id, "junk.stl", "hello, this is not a mesh"), 400, "mesh", "junk STL");
  expect_refused(Upload(s, cur, subject.id, "empty.ply", ""), 400, "mesh: the file is empty", "empty");
  expect_refused(Upload(s, cur, subject.id, "cloud.ply", point_cloud), 400, "mesh: has no faces", "point cloud");
  expect_refused(Upload(s, cur, subject.id, "scan.txt", ply), 400, "must end in .ply, .obj or .stl", "extension");
  expect_refused(Upload(s, cur, subject.id, "scan", ply), 400, "must end in .ply, .obj or .stl", "no extension");
  expect_refused(Upload(s, cur, subject.id, "scan.ply/", ply), 400, "must end in .ply, .obj or .stl", "a folder");
  expect_refused(Upload(s, tech, subject.id, "scan.ply", ply), 403, "role technician may not", "technician");
  expect_refused(Upload(s, cur, subject.id, "scan.ply", ply, false), 403, "X-CSRF-Token", "no CSRF token");
  expect_refused(Upload(s, Login{"hs_session=nope", "x"}, subject.id, "scan.ply", ply), 401, "not logged in", "no login");
  expect_refused(s.Post(cur, Concat("/api/subjects/", subject.id, "/scans"), {{"mesh", "v 0 0 0"}}), 415,
                 "multipart/form-data", "JSON instead of a file");
  expect_refused(Upload(s, cur, 999, "scan.ply", ply), 404, "no such subject", "unknown subject");
  expect_refused(Upload(s, cur, gone.id, "scan.ply", ply), 409, "withdrawn consent", "withdrawn consent");
  {
    auto c = s.Client();
    const httplib::Headers h{{"Cookie", cur.cookie}, {"X-CSRF-Token", cur.csrf}};
    const std::string path = Concat("/api/subjects/", subject.id, "/scans");
    expect_refused(c.Post(path.c_str(), h, httplib::MultipartFormDataItems{{"mesh", ply, "a.ply", ""}, {"note", "x", "", ""}}),
                   400, "unexpected part 'note'", "a second part");
    expect_refused(c.Post(path.c_str(), h, httplib::MultipartFormDataItems{{"file", ply, "a.ply", ""}}), 400,
                   "unexpected part 'file'", "a part of another name");
    // A part name that is not UTF-8 is echoed with replacement characters, still as JSON.
    expect_refused(c.Post(path.c_str(), h, httplib::MultipartFormDataItems{{"mesh", ply, "a.ply", ""}, {"n\xff\xfe", "x", "", ""}}),
                   400, "unexpected part 'n\xef\xbf\xbd\xef\xbf\xbd'", "a part name not in UTF-8");
    expect_refused(c.Post(path.c_str(), h, httplib::MultipartFormDataItems{{"mesh", ply, "a.ply", ""}, {"mesh", ply, "b.ply", ""}}),
                   400, "one file part named 'mesh'", "two meshes");
  }
  // The unit of the coordinates: mm, cm or m, nothing else, once.
  for (const std::string units : {"inch", "", "MM", "mm ", "metres"})
    expect_refused(Upload(s, cur, subject.id, "scan.ply", ply, true, units), 400,
                   Concat("units: '", units, "' is not one of mm, cm, m"), "units '" + units + "'");
  expect_refused(Upload(s, cur, subject.id, "scan.ply", ply, true, std::string("\xff\xfe<script>")), 400,
                 "units: the value given is not one of mm, cm, m", "units not printable");
  {
    auto c = s.Client();
    const httplib::Headers h{{"Cookie", cur.cookie}, {"X-CSRF-Token", cur.csrf}};
    expect_refused(c.Post(Concat("/api/subjects/", subject.id, "/scans").c_str(), h,
                          httplib::MultipartFormDataItems{{"mesh", ply, "a.ply", ""}, {"units", "m", "", ""}, {"units", "mm", "", ""}}),
                   400, "units: given more than once", "two units");
  }
  {  // A Content-Length that is not a number is the client's error, not the station's.
    const int fd = ConnectLoopback(s.port);
    ASSERT_GE(fd, 0);
    const std::string msg = "POST /api/login HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Type: application/json\r\n"
                            "Content-Length: 12abc\r\n\r\n{}";
    ASSERT_EQ(::send(fd, msg.data(), msg.size(), 0), static_cast<ssize_t>(msg.size()));
    std::string reply;
    char buf[4096];
    for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) reply.append(buf, n);
    ::close(fd);
    EXPECT_EQ(reply.rfind("HTTP/1.1 400", 0), 0u) << reply;
  }
  // Other routes keep their own small limit; the upload's own limit is not theirs.
  ExpectJsonError(s.Post(cur, Concat("/api/subjects/", subject.id, "/consent"), {{"consent", "given"}, {"note", std::string(70000, 'n')}}),
                  413, "request body too large: the limit is 64 KiB (65536 bytes)");
  EXPECT_EQ(Upload(s, cur, subject.id, "scan.ply", ply)->status, 201) << "the same station takes a good one";
}

// A mesh the size of a hand (the stand-in registration's check: 80 to 700 mm bounding-box
// diagonal) and one that is not: a 10 mm tetrahedron, a well-formed file.
const std::string kTinyTetrahedron = "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

json ScanRow(Station& s, const Login& l, int64_t scan_id) {
  for (const json& scan : json::parse(s.Get(l, "/api/scans")->body))
    if (scan["id"] == scan_id) return scan;
  ADD_FAILURE() << "scan " << scan_id << " not listed";
  return {};
}

TEST(WebServer, AnImportedScanIsRegisteredByAJobAndThenJoinsTheTrainingSet) {
  Station s("web_import_register", {}, TestStages(150ms, 3));
  const Login cur = s.LogIn("cur"), tech = s.LogIn("tech1");
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("IR-1", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const auto r = Upload(s, cur, subject.id, "hand.ply", MeshBytes(HeatSphere(3), ".ply"));  // 173 mm diagonal
  ASSERT_EQ(r->status, 201) << r->body;
  const json imported = json::parse(r->body);
  const int64_t scan_id = imported["scan"]["id"], session_id = imported["scan"]["session_id"];
  ASSERT_TRUE(imported["job"].is_object()) << r->body;
  EXPECT_EQ(imported["job"]["kind"], "register");
  EXPECT_EQ(imported["job"]["session_id"], session_id);
  const int64_t job_id = imported["job"]["id"];
  EXPECT_TRUE(imported["scan"]["registration"]["state"] == "queued" || imported["scan"]["registration"]["state"] == "running")
      << imported["scan"]["registration"];

  // Its progress through the job API and the scan list while it runs; not in the training set yet.
  bool seen_running = false;
  for (int i = 0; i < 200 && !seen_running; ++i) {
    const json j = json::parse(s.Get(cur, Concat("/api/jobs/", job_id))->body);
    const json row = ScanRow(s, cur, scan_id);
    if (j["state"] == "running" && j["progress"].get<double>() > 0 && row["registration"]["state"] == "running") {
      seen_running = true;
      EXPECT_NE(row["registration"]["message"].get<std::string>().find("test registration step"), std::string::npos) << row;
      ExpectJsonError(s.Post(cur, Concat("/api/scans/", scan_id, "/training"), {{"in", true}}), 400, "not registered");
    }
    std::this_thread::sleep_for(10ms);
  }
  EXPECT_TRUE(seen_running);
  ExpectJsonError(s.Get(tech, Concat("/api/jobs/", job_id)), 404, "no such job");  // the curator's job
  const json done = s.WaitJob(cur, job_id);
  ASSERT_EQ(done["state"], "done") << done;
  EXPECT_EQ(done["result"]["scan_id"], scan_id);

  const json row = ScanRow(s, cur, scan_id);
  EXPECT_EQ(row["registration"]["state"], "registered") << row;
  EXPECT_EQ(row["has_mesh"], true);
  EXPECT_EQ(row["source"], "import");
  const auto scan = cat.FindScan(scan_id);
  EXPECT_EQ(scan->mesh_path, Concat("captures/session_", session_id, "/registered.ply"));
  EXPECT_TRUE(fs::is_regular_file(s.dir.path / "data" / scan->mesh_path));
  EXPECT_EQ(scan->checksum, catalogue::ChecksumPath(s.dir.path / "data" / scan->path)) << "the upload is unchanged";
  const auto session = cat.FindScanSession(session_id);
  EXPECT_EQ(session->register_state, "done");
  EXPECT_EQ(session->reconstruct_state, "done");

  // Now it joins the training set like a captured scan, and a model is built from it.
  const auto in = s.Post(cur, Concat("/api/scans/", scan_id, "/training"), {{"in", true}});
  ASSERT_EQ(in->status, 200) << in->body;
  EXPECT_EQ(json::parse(in->body)["in_training_set"], true);
  ASSERT_EQ(cat.TrainingSet().size(), 1u);
  const json rebuild = json::parse(s.Post(cur, "/api/models/rebuild", json::object())->body);
  EXPECT_EQ(s.WaitJob(cur, rebuild["id"])["state"], "done");
  EXPECT_EQ(cat.ListModels().at(0).scan_ids, std::vector<int64_t>{scan_id});
  bool audited = false;
  for (const auto& a : json::parse(s.Get(s.LogIn("admin"), "/api/audit")->body))
    audited |= a["action"] == "scan.register" && a["subject_id"] == subject.id && a["actor"] == "cur";
  EXPECT_TRUE(audited);
}

// A hand-sized mesh in metres (or centimetres), said so by its units: converted to mm for the
// registration, which then succeeds; without the units the same file is no hand in mm.
TEST(WebServer, AnImportInMetresIsRegisteredWhenItsUnitsSaySo) {
  Station s("web_import_units", {}, TestStages(10ms, 1));
  const Login cur = s.LogIn("cur"), admin = s.LogIn("admin");
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("IU-1", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const TriangleMesh hand = HeatSphere(3);  // 173 mm across
  const double diagonal_mm = BoundingBox(hand.V).diagonal().norm();
  const auto in_units = [&](double mm_per_unit) {
    TriangleMesh m = hand;
    m.V /= mm_per_unit;
    return MeshBytes(m, ".ply");
  };
  struct Case {
    std::optional<std::string> units;
    double mm_per_unit;
    bool registers;
  };
  for (const Case& c : {Case{"m", 1000, true}, Case{"cm", 10, true}, Case{"mm", 1, true}, Case{{}, 1000, false}}) {
    const std::string label = c.units.value_or("(none)");
    SCOPED_TRACE(label);
    const std::string bytes = in_units(c.mm_per_unit);
    const auto r = Upload(s, cur, subject.id, "hand.ply", bytes, true, c.units);
    ASSERT_EQ(r->status, 201) << r->body;
    const json imported = json::parse(r->body);
    const std::string units = c.units.value_or("mm");  // the default
    EXPECT_EQ(imported["mesh"]["units"], units);
    const fs::path folder = s.dir.path / "data" / imported["scan"]["path"].get<std::string>();
    EXPECT_EQ(ReadTextFile(folder / "scan.ply"), bytes) << "stored as uploaded, in its own units";
    const json meta = ReadJson(folder / "import.json");
    EXPECT_EQ(meta["units"], units);
    EXPECT_EQ(meta["scale_to_mm"], units == "m" ? 1000.0 : units == "cm" ? 10.0 : 1.0);
    const json job = s.WaitJob(cur, imported["job"]["id"]);
    const int64_t scan_id = imported["scan"]["id"];
    if (c.registers) {
      ASSERT_EQ(job["state"], "done") << job;
      const auto scan = cat.FindScan(scan_id);
      const TriangleMesh registered = ReadMesh(s.dir.path / "data" / scan->mesh_path);
      EXPECT_NEAR(BoundingBox(registered.V).diagonal().norm(), diagonal_mm, 1e-6 * diagonal_mm) << "registered in mm";
      EXPECT_EQ(ScanRow(s, cur, scan_id)["registration"]["state"], "registered");
    } else {
      EXPECT_EQ(job["state"], "failed");
      EXPECT_NE(job["message"].get<std::string>().find("expected for a hand in millimetres"), std::string::npos) << job;
    }
  }
  std::multiset<std::string> audited;  // each import's audit row ends with its units
  for (const auto& a : json::parse(s.Get(admin, "/api/audit")->body))
    if (a["action"] == "scan.import") {
      const std::string d = a["details"];
      audited.insert(d.substr(d.rfind(", units ") + 2));
    }
  EXPECT_EQ(audited, (std::multiset<std::string>{"units m", "units cm", "units mm", "units mm"}));
}

TEST(WebServer, AnImportThatIsNoHandFailsItsRegistrationAndStaysOutOfTheTrainingSet) {
  Station s("web_import_no_hand", {}, TestStages(10ms, 2));
  const Login cur = s.LogIn("cur");
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("IR-2", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const auto r = Upload(s, cur, subject.id, "tiny.obj", kTinyTetrahedron);
  ASSERT_EQ(r->status, 201) << r->body;  // a well-formed mesh: stored; the registration says what is wrong
  const json imported = json::parse(r->body);
  const int64_t scan_id = imported["scan"]["id"], job_id = imported["job"]["id"];
  const json failed = s.WaitJob(cur, job_id);
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_NE(failed["message"].get<std::string>().find("outside the 80..700 mm"), std::string::npos) << failed;

  const json row = ScanRow(s, cur, scan_id);
  EXPECT_EQ(row["registration"]["state"], "failed");
  EXPECT_NE(row["registration"]["error"].get<std::string>().find("expected for a hand in millimetres"), std::string::npos) << row;
  EXPECT_EQ(row["has_mesh"], false);
  EXPECT_EQ(cat.FindScanSession(row["session_id"])->register_state, "failed");
  ExpectJsonError(s.Post(cur, Concat("/api/scans/", scan_id, "/training"), {{"in", true}}), 400,
                  "imported, not registered to the template yet");
  EXPECT_TRUE(cat.TrainingSet().empty());
  // Nothing else changed: the upload, one scan, one session.
  EXPECT_EQ(ReadTextFile(s.dir.path / "data" / row["path"].get<std::string>() / "scan.obj"), kTinyTetrahedron);
  EXPECT_EQ(row["checksum"], catalogue::ChecksumPath(s.dir.path / "data" / row["path"].get<std::string>()));
  EXPECT_EQ(cat.ListScans().size(), 1u);
  EXPECT_EQ(cat.ListScanSessions().size(), 1u);
  // A resume tries again (the same answer), and the scan is still there, unregistered.
  ASSERT_EQ(s.Post(cur, Concat("/api/jobs/", job_id, "/resume"), json::object())->status, 200);
  EXPECT_EQ(s.WaitJob(cur, job_id)["state"], "failed");
  EXPECT_EQ(ScanRow(s, cur, scan_id)["registration"]["state"], "failed");
  EXPECT_EQ(cat.FindJob(job_id)->attempts, 2);
}

// What a kill leaves: a registration job running (resumed from the start of the stage), or one
// whose scan was registered just before the kill (resumed, it ends without registering again).
TEST(WebServer, AnInterruptedImportRegistrationIsResumed) {
  Stages none = TestStages(10ms, 1);
  none.register_import = nullptr;  // the jobs are set up by hand below, as a kill leaves them
  Station s("web_import_resume", {}, none);
  const Login cur = s.LogIn("cur");
  auto& cat = s.server->catalogue();
  const catalogue::Account curator = *cat.Authenticate("cur", "cur-password");
  const catalogue::Subject subject = cat.GetOrCreateSubject("IR-3", catalogue::Consent::kGiven, curator);
  std::vector<json> scans;
  for (const std::string name : {"a.ply", "b.ply"}) {
    const auto r = Upload(s, cur, subject.id, name, MeshBytes(HeatSphere(2), ".ply"));
    ASSERT_EQ(r->status, 201) << r->body;
    scans.push_back(json::parse(r->body)["scan"]);
  }
  std::vector<int64_t> jobs;
  for (const json& scan : scans) {
    const int64_t session = scan["session_id"];
    jobs.push_back(cat.CreateJob("register", {{"session_id", session}, {"scan_id", scan["id"]}, {"pseudonym", "IR-3"},
                                              {"mesh", scan["path"].get<std::string>() + "/scan.ply"}},
                                 curator, session).id);
    cat.UpdateJob(jobs.back(), "running", 0.5, "register ...");
    cat.SetStageState(session, "register", "running");
  }
  EnsureDirectory(s.dir.path / "data" / Concat("captures/session_", scans[0]["session_id"].get<int64_t>()));  // half written
  const std::string second_mesh = Concat("captures/session_", scans[1]["session_id"].get<int64_t>(), "/registered.ply");
  EnsureDirectory((s.dir.path / "data" / second_mesh).parent_path());  // the files first, then the row; then the kill
  WriteTextAtomically(s.dir.path / "data" / second_mesh, MeshBytes(HeatSphere(2), ".ply"));
  cat.SetScanRegistered(scans[1]["id"], second_mesh, curator);

  auto calls = std::make_shared<std::atomic<int>>(0);
  Stages counted = TestStages(10ms, 1);
  counted.register_import = [calls, inner = counted.register_import](const StageContext& ctx, const std::string& mesh,
                                                                     const std::string& out) {
    ++*calls;
    return inner(ctx, mesh, out);
  };
  s.Restart(counted);
  EXPECT_EQ(s.server->recovery().interrupted_jobs, 2);
  auto& c2 = s.server->catalogue();
  const Login again = s.LogIn("cur");
  EXPECT_EQ(ScanRow(s, again, scans[0]["id"])["registration"]["state"], "interrupted");
  EXPECT_EQ(c2.FindScanSession(scans[0]["session_id"])->register_state, "interrupted");
  for (int64_t job : jobs) {
    const auto resumed = s.Post(again, Concat("/api/jobs/", job, "/resume"), json::object());
    ASSERT_EQ(resumed->status, 200) << resumed->body;
    EXPECT_EQ(s.WaitJob(again, job)["state"], "done");
  }
  EXPECT_EQ(*calls, 1) << "the scan registered before the kill was registered again";
  for (const json& scan : scans) EXPECT_EQ(c2.FindScanSession(scan["session_id"])->register_state, "done");
  EXPECT_EQ(c2.FindScan(scans[0]["id"])->mesh_path, Concat("captures/session_", scans[0]["session_id"].get<int64_t>(), "/registered.ply"));
  EXPECT_EQ(c2.FindScan(scans[1]["id"])->mesh_path, second_mesh);
  for (const json& scan : scans) EXPECT_EQ(ScanRow(s, again, scan["id"])["registration"]["state"], "registered");
  EXPECT_EQ(c2.ListScans().size(), 2u);
  EXPECT_EQ(c2.IntegrityCheck(), "ok");
}

// The chain's export holds the viewer's deviation.ply: the server decimates it for the viewer's
// first request when the job ends (capture job and import registration alike), so that request is
// served from the cache. A deviation.ply that cannot be read fails no job: the view says why.
TEST(WebServer, TheViewersMeshIsPreparedWhenTheChainHasWrittenItsExport) {
  Stages stages = TestStages(10ms, 1);
  const auto write_export = [](const StageContext& ctx, const CaptureOutput& out) {
    const fs::path file = ctx.data_dir / out.path / "export" / kViewerMesh;
    EnsureDirectory(file.parent_path());
    if (ctx.params.value("pseudonym", "") == "PV-BROKEN")
      WriteTextAtomically(file, "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n");
    else
      WriteMesh(file, HeatSphere(5));  // 20 480 faces
    return out;
  };
  stages.capture = [write_export, inner = stages.capture](const StageContext& ctx, const std::string& out) {
    return write_export(ctx, inner(ctx, out));
  };
  stages.register_import = [write_export, inner = stages.register_import](const StageContext& ctx, const std::string& mesh,
                                                                         const std::string& out) {
    return write_export(ctx, inner(ctx, mesh, out));
  };
  Station s("web_viewer_prebuilt", {}, stages);
  const Login tech = s.LogIn("tech1"), cur = s.LogIn("cur");
  const fs::path data = s.dir.path / "data";
  const auto cache_entries = [&](int64_t session) {
    std::vector<std::string> names;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(data / "cache" / Concat("session_", session), ec))
      names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  };
  const auto first_view = [&](const Login& l, int64_t session) {
    return s.Get(l, Concat("/api/sessions/", session, "/files/", kViewerMesh, "?faces=", kViewerFaces));
  };

  const auto started = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "PV-1"}})->body);
  ASSERT_EQ(s.WaitJob(tech, started["job"]["id"])["state"], "done");
  const int64_t session = started["session"]["id"];
  const std::vector<std::string> made = cache_entries(session);
  ASSERT_EQ(made.size(), 2u) << "the decimated mesh and its face counts, before any view";
  EXPECT_EQ(made[1].rfind(Concat(kViewerMesh, ".f", kViewerFaces, "."), 0), 0u) << made[1];
  const auto view = first_view(tech, session);
  ASSERT_EQ(view->status, 200) << view->body;
  EXPECT_EQ(view->get_header_value("X-Mesh-Cache"), "hit");
  EXPECT_EQ(view->get_header_value("X-Mesh-Original-Faces"), "20480");
  EXPECT_LE(std::stoi(view->get_header_value("X-Mesh-Faces")), kViewerFaces);
  EXPECT_EQ(cache_entries(session), made) << "the view made nothing new";

  // An import's registration writes the session's export too.
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("PV-2", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const json imported = json::parse(Upload(s, cur, subject.id, "hand.ply", MeshBytes(HeatSphere(3), ".ply"))->body);
  ASSERT_EQ(s.WaitJob(cur, imported["job"]["id"])["state"], "done");
  const int64_t import_session = imported["scan"]["session_id"];
  EXPECT_EQ(cache_entries(import_session).size(), 2u);
  EXPECT_EQ(first_view(cur, import_session)->get_header_value("X-Mesh-Cache"), "hit");

  // Broken: the job is done all the same, nothing is cached, and the view says the file is no mesh.
  const auto broken = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "PV-BROKEN"}})->body);
  const json job = s.WaitJob(tech, broken["job"]["id"]);
  EXPECT_EQ(job["state"], "done") << job;
  const int64_t broken_session = broken["session"]["id"];
  EXPECT_TRUE(cache_entries(broken_session).empty());
  ExpectJsonError(first_view(tech, broken_session), 500, "cannot be read as a mesh");
}

// A scan chain stopped by the registration gate, the way station/scan_session.cpp leaves its
// folder, for the server's side of the gate: the chain writes a session whose registration's
// self-check says review (register/report.json; the registered template with a part label per
// vertex, the scan) and fails in the correct stage with the gate's message; until `release`
// is set it holds with the correct stage running. The acceptance is recorded in session.json
// as ScanSession::AcceptRegistration records it, and a resumed chain goes past the gate only
// when it finds it there. Pseudonym GATE-OK: a registration that passed, the chain runs through.
struct GateChain {
  std::shared_ptr<std::atomic<bool>> release = std::make_shared<std::atomic<bool>>(true);
  std::shared_ptr<std::vector<std::string>> accepted_by = std::make_shared<std::vector<std::string>>();
  static constexpr const char* kStop =
      "stage correct failed: the registration's self-check says review; scan surface far from the registration";

  CaptureOutput Run(const StageContext& ctx, const std::string& out_rel) const {
    const fs::path folder = ctx.data_dir / out_rel;
    const bool passed = ctx.params.value("pseudonym", "") == "GATE-OK";
    const auto stage = [&](const std::string& correct) {
      json state = fs::is_regular_file(folder / "session.json") ? ReadJson(folder / "session.json") : json::object();
      state["stages"]["register"]["state"] = "done";
      state["stages"]["correct"]["state"] = correct;
      WriteJson(folder / "session.json", state);
    };
    if (!fs::is_regular_file(folder / "register" / "report.json")) {
      EnsureDirectory(folder / "register");
      EnsureDirectory(folder / "reconstruct");
      TriangleMesh registered = test::Icosphere(40, 3);  // 1 280 faces
      for (int i = 0; i < registered.NumVertices(); ++i) registered.labels.push_back(i % kNumPartLabels);
      WriteMesh(folder / "register" / "registered.ply", registered);
      WriteMesh(folder / "reconstruct" / "scan.ply", test::Icosphere(41, 4));
      json check = {{"reasons", passed ? json::array() : json::array({"scan surface far from the registration"})},
                    {"notes", json::array()}};
      WriteJson(folder / "register" / "report.json",
                {{"verdict", passed ? "ok" : "review"}, {"check", check}, {"chirality", "right"}});
    }
    const json state = fs::is_regular_file(folder / "session.json") ? ReadJson(folder / "session.json") : json::object();
    if (!passed && !state.contains("registration_accepted")) {
      stage("running");
      for (int i = 0; i < 1000 && !*release; ++i) std::this_thread::sleep_for(5ms);
      stage("failed");
      throw InputError(kStop);
    }
    stage("done");
    return CaptureOutput{out_rel, out_rel + "/register/registered.ply", {{"stage", "scan"}}};
  }
  Stages Make() const {
    Stages stages = TestStages(1ms, 1);
    const GateChain chain = *this;
    stages.capture = [chain, inner = stages.capture](const StageContext& ctx, const std::string& out) {
      if (ctx.params.value("pseudonym", "") == "GATE-NONE") return inner(ctx, out);  // no registration at all
      return chain.Run(ctx, out);
    };
    stages.register_import = [chain](const StageContext& ctx, const std::string&, const std::string& out) {
      return chain.Run(ctx, out);
    };
    stages.accept_registration = [chain](const fs::path& folder, const std::string& by) {
      json state = ReadJson(folder / "session.json");
      state["registration_accepted"] = {{"verdict", ReadJson(folder / "register" / "report.json")["verdict"]}, {"by", by},
                                        {"utc", "2024-01-01T00:00:00Z"}};
      WriteJson(folder / "session.json", state);
      chain.accepted_by->push_back(by);
    };
    return stages;
  }
};

TEST(WebServer, AChainStoppedAtTheRegistrationGateIsAcceptedAndGoesOn) {
  GateChain chain;
  *chain.release = false;
  Station s("web_registration_gate", {}, chain.Make());
  const Login tech = s.LogIn("tech1"), other = s.LogIn("tech2"), cur = s.LogIn("cur"), admin = s.LogIn("admin");
  const json started = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "GATE-1"}})->body);
  const int64_t session = started["session"]["id"], job = started["job"]["id"];
  const std::string base = Concat("/api/sessions/", session, "/registration");
  const std::string accept = base + "/accept";

  // While the chain is still in its correct stage: nothing to accept yet.
  json view = json::object();
  for (int i = 0; i < 400 && view.value("correct", "") != "running"; ++i) {
    view = json::parse(s.Get(tech, base)->body);
    std::this_thread::sleep_for(5ms);
  }
  ASSERT_EQ(view["correct"], "running") << view;
  EXPECT_EQ(view["can_accept"], false);
  ExpectJsonError(s.Post(tech, accept, json::object()), 409, "is not stopped at the registration gate (its correct stage is running)");
  *chain.release = true;
  const json failed = s.WaitJob(tech, job);
  ASSERT_EQ(failed["state"], "failed");
  EXPECT_NE(failed["message"].get<std::string>().find("self-check says review"), std::string::npos) << failed;

  // Stopped at the gate: the list and the view say so, with the reasons and the view's meshes.
  const json listed = json::parse(s.Get(tech, "/api/sessions")->body).at(0);
  EXPECT_EQ(listed["registration"], (json{{"verdict", "review"}, {"accepted", false}, {"stopped", true}})) << listed;
  view = json::parse(s.Get(tech, base)->body);
  EXPECT_EQ(view["available"], true);
  EXPECT_EQ(view["verdict"], "review");
  EXPECT_EQ(view["reasons"], json::array({"scan surface far from the registration"}));
  EXPECT_EQ(view["stopped"], true);
  EXPECT_EQ(view["can_accept"], true);
  EXPECT_EQ(view["job"]["id"], job);
  EXPECT_EQ(view["parts"].size(), 6u);
  EXPECT_EQ(view["parts"][1], (json{{"name", "thumb"}, {"rgb", {kPartColours[1][0], kPartColours[1][1], kPartColours[1][2]}}}));
  EXPECT_EQ(json::parse(s.Get(cur, base)->body)["can_accept"], false) << "a curator does not accept a technician's scan";
  ExpectJsonError(s.Get(other, base), 404, "no such session");

  const auto coloured = s.Get(tech, view["meshes"]["template"].get<std::string>());
  ASSERT_EQ(coloured->status, 200) << coloured->body;
  const TriangleMesh parts = ParseMesh(coloured->body, MeshFormat::kPlyBinary, "template.ply");
  ASSERT_TRUE(parts.HasColors());
  ASSERT_EQ(parts.NumVertices(), test::Icosphere(40, 3).NumVertices());
  bool by_part = true;
  for (int i = 0; i < parts.NumVertices(); ++i)
    for (int k = 0; k < 3; ++k) by_part &= parts.colors(i, k) == kPartColours[i % kNumPartLabels][k];
  EXPECT_TRUE(by_part) << "each vertex in its part's colour";
  const auto scan = s.Get(tech, view["meshes"]["scan"].get<std::string>() + "?faces=1000");
  ASSERT_EQ(scan->status, 200) << scan->body;
  EXPECT_EQ(scan->get_header_value("X-Mesh-Original-Faces"), "5120");
  EXPECT_LE(std::stoi(scan->get_header_value("X-Mesh-Faces")), 1000);
  ExpectJsonError(s.Get(tech, view["meshes"]["template"].get<std::string>() + "?faces=many"), 400, "faces");

  // Refused: without the CSRF token, another technician, a curator, a session without a
  // registration, one whose registration passed.
  ExpectJsonError(s.Post(tech, accept, json::object(), false), 403, "X-CSRF-Token");
  ExpectJsonError(s.Post(other, accept, json::object()), 404, "no such session");
  ExpectJsonError(s.Post(cur, accept, json::object()), 403, "role curator may not accept the registration of a captured scan");
  const json none = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "GATE-NONE"}})->body);
  ASSERT_EQ(s.WaitJob(tech, none["job"]["id"])["state"], "done");
  ExpectJsonError(s.Post(tech, Concat("/api/sessions/", none["session"]["id"], "/registration/accept"), json::object()), 409,
                  "has no registration yet");
  EXPECT_EQ(json::parse(s.Get(tech, Concat("/api/sessions/", none["session"]["id"], "/registration"))->body)["available"], false);
  const json ok = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", "GATE-OK"}})->body);
  ASSERT_EQ(s.WaitJob(tech, ok["job"]["id"])["state"], "done");
  ExpectJsonError(s.Post(tech, Concat("/api/sessions/", ok["session"]["id"], "/registration/accept"), json::object()), 409,
                  "the registration's self-check says ok: nothing to accept");
  EXPECT_TRUE(chain.accepted_by->empty()) << "a refusal recorded nothing";
  EXPECT_EQ(s.WaitJob(tech, job)["state"], "failed") << "a refusal resumed nothing";

  // Accepted in the technician's name: the job goes on past the gate to the scan's row.
  const auto accepted = s.Post(tech, accept, json::object());
  ASSERT_EQ(accepted->status, 200) << accepted->body;
  EXPECT_EQ(json::parse(accepted->body)["registration"]["accepted"]["by"], "tech1");
  EXPECT_EQ(*chain.accepted_by, std::vector<std::string>{"tech1"});
  const json done = s.WaitJob(tech, job);
  ASSERT_EQ(done["state"], "done") << done;
  EXPECT_EQ(done["attempts"], 2);
  EXPECT_EQ(s.server->catalogue().FindScanSession(session)->register_state, "done");
  view = json::parse(s.Get(tech, base)->body);
  EXPECT_EQ(view["stopped"], false);
  EXPECT_EQ(view["can_accept"], false);
  ExpectJsonError(s.Post(tech, accept, json::object()), 409, "accepted already (by tech1)");
  bool audited = false;
  for (const auto& a : json::parse(s.Get(admin, "/api/audit")->body))
    audited |= a["action"] == "scan.registration_accept" && a["actor"] == "tech1" &&
               a["details"].get<std::string>().find("verdict review accepted") != std::string::npos;
  EXPECT_TRUE(audited);
}

// An imported scan stopped at the gate is the curator's to accept (a technician cannot even see
// it); a station that runs no scan chain has nothing to accept.
TEST(WebServer, AnImportStoppedAtTheRegistrationGateIsTheCuratorsToAccept) {
  GateChain chain;
  Station s("web_registration_gate_import", {}, chain.Make());
  const Login cur = s.LogIn("cur"), tech = s.LogIn("tech1");
  auto& cat = s.server->catalogue();
  const catalogue::Subject subject = cat.GetOrCreateSubject("GATE-2", catalogue::Consent::kGiven, cat.ListAccounts()[0]);
  const json imported = json::parse(Upload(s, cur, subject.id, "hand.ply", MeshBytes(HeatSphere(3), ".ply"))->body);
  const int64_t session = imported["scan"]["session_id"], scan_id = imported["scan"]["id"];
  ASSERT_EQ(s.WaitJob(cur, imported["job"]["id"])["state"], "failed");
  EXPECT_EQ(ScanRow(s, cur, scan_id)["registration"]["check"],
            (json{{"verdict", "review"}, {"accepted", false}, {"stopped", true}}));
  const std::string accept = Concat("/api/sessions/", session, "/registration/accept");
  ExpectJsonError(s.Post(tech, accept, json::object()), 404, "no such session");
  ASSERT_EQ(s.Post(cur, accept, json::object())->status, 200);
  ASSERT_EQ(s.WaitJob(cur, imported["job"]["id"])["state"], "done");
  EXPECT_EQ(ScanRow(s, cur, scan_id)["registration"]["state"], "registered");
  EXPECT_EQ(*chain.accepted_by, std::vector<std::string>{"cur"});

  // The same data folder on a station started without the scan chain's acceptance (no model).
  Stages plain = chain.Make();
  plain.accept_registration = nullptr;
  s.Restart(plain);
  ExpectJsonError(s.Post(s.LogIn("cur"), accept, json::object()), 409, "runs no scan chain");
}

TEST(WebServer, CuratorsCompareTwoModelVersions) {
  Station s("web_compare");
  const Login tech = s.LogIn("tech1"), cur = s.LogIn("cur");
  for (const std::string p : {"MC-1", "MC-2", "MC-3"}) {
    const auto r = json::parse(s.Post(tech, "/api/sessions", {{"pseudonym", p}, {"consent", "given"}})->body);
    const json job = s.WaitJob(tech, r["job"]["id"]);
    ASSERT_EQ(s.Post(cur, Concat("/api/scans/", job["result"]["scan_id"].get<int>(), "/training"), {{"in", true}})->status, 200);
    if (p == "MC-1") continue;
    ASSERT_EQ(s.WaitJob(cur, json::parse(s.Post(cur, "/api/models/rebuild", json::object())->body)["id"])["state"], "done");
  }
  const auto c = s.Get(cur, "/api/models/compare?a=1&b=2");
  ASSERT_EQ(c->status, 200) << c->body;
  const json j = json::parse(c->body);
  EXPECT_EQ(j["a"]["version"], 1);
  EXPECT_EQ(j["b"]["version"], 2);
  EXPECT_EQ(j["a"]["num_shapes"], 2);
  EXPECT_EQ(j["b"]["num_shapes"], 3);
  EXPECT_EQ(j["a"]["status"], "superseded");
  EXPECT_EQ(j["b"]["compactness"].size(), 3u);
  EXPECT_EQ(j["b"]["generalization_mean_mm"].size(), 3u);
  EXPECT_EQ(j["b"]["specificity_mean_mm"].size(), 3u);
  ExpectJsonError(s.Get(tech, "/api/models/compare?a=1&b=2"), 403, "may not");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=1"), 400, "'b': missing");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=one&b=2"), 400, "'a': expected a model version number");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=-1&b=2"), 400, "'a': expected");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=1&b=99999999999999999999"), 400, "'b': expected");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=2&b=2"), 400, "two different");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=1&b=9"), 404, "no model v9");
  const json models = json::parse(s.Get(cur, "/api/models")->body);
  for (const auto& m : models)
    if (m["version"] == 1) fs::remove(s.dir.path / "data" / m["path"].get<std::string>() / "evaluation.json");
  ExpectJsonError(s.Get(cur, "/api/models/compare?a=1&b=2"), 404, "model v1 has no evaluation.json");
  EXPECT_EQ(json::parse(s.Get(cur, "/api/models")->body).size(), 2u);  // nothing changed
}

TEST(WebServer, VendorFilesAndTheImportMapHash) {
  TempDir vendor("web_vendor_files");
  WriteTextAtomically(vendor.path / "node_modules" / "three" / "package.json", R"({"name":"three"})");
  WriteTextAtomically(vendor.path / "node_modules" / "three" / "build" / "three.module.js", "export const REVISION = '0';\n");
  WriteTextAtomically(vendor.path / "node_modules" / "other" / "index.js", "secret\n");
  WriteTextAtomically(vendor.path / "secret.txt", "secret\n");
  ServerOptions o;
  o.vendor_dir = vendor.path / "node_modules";
  Station s("web_vendor", o);
  auto c = s.Client();
  const auto js = c.Get("/vendor/three/build/three.module.js");
  ASSERT_EQ(js->status, 200) << js->body;
  EXPECT_EQ(js->get_header_value("Content-Type"), "text/javascript; charset=utf-8");
  EXPECT_NE(js->body.find("REVISION"), std::string::npos);
  for (const std::string path : {"/vendor/three/../other/index.js", "/vendor/three/%2e%2e/%2e%2e/secret.txt",
                                 "/vendor/other/index.js", "/vendor/three/missing.js", "/vendor/../secret.txt"}) {
    const auto r = c.Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_TRUE(r->status == 400 || r->status == 404) << path << " -> " << r->status;
    EXPECT_EQ(r->body.find("secret"), std::string::npos) << path;
  }
  // The one inline script (the import map) is allowed by its hash, no other.
  const std::string csp = c.Get("/")->get_header_value("Content-Security-Policy");
  EXPECT_NE(csp.find("script-src 'self' 'sha256-"), std::string::npos) << csp;
  EXPECT_EQ(csp.find("unsafe-inline"), std::string::npos) << csp;

  Station bare("web_no_vendor");
  ExpectJsonError(bare.Client().Get("/vendor/three/build/three.module.js"), 404, "three.js is not installed");
}

// A self-signed certificate for 127.0.0.1 (P-256 key, valid for an hour) as PEM files.
void WriteSelfSignedCertificate(const fs::path& certificate, const fs::path& private_key) {
  EVP_PKEY* key = EVP_EC_gen("P-256");
  ASSERT_NE(key, nullptr);
  X509* x = X509_new();
  ASN1_INTEGER_set(X509_get_serialNumber(x), 1);
  X509_gmtime_adj(X509_getm_notBefore(x), -60);
  X509_gmtime_adj(X509_getm_notAfter(x), 3600);
  X509_set_pubkey(x, key);
  X509_NAME* name = X509_get_subject_name(x);
  X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char*>("127.0.0.1"), -1, -1, 0);
  X509_set_issuer_name(x, name);
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, x, x, nullptr, nullptr, 0);
  X509_EXTENSION* san = X509V3_EXT_conf_nid(nullptr, &ctx, NID_subject_alt_name, "IP:127.0.0.1");
  X509_add_ext(x, san, -1);
  X509_EXTENSION_free(san);
  ASSERT_GT(X509_sign(x, key, EVP_sha256()), 0);
  FILE* f = std::fopen(certificate.c_str(), "w");
  PEM_write_X509(f, x);
  std::fclose(f);
  f = std::fopen(private_key.c_str(), "w");
  PEM_write_PrivateKey(f, key, nullptr, nullptr, 0, nullptr, nullptr);
  std::fclose(f);
  X509_free(x);
  EVP_PKEY_free(key);
}

TEST(WebServer, TlsServesHttpsOnlyWithSecureCookies) {
  TempDir keys("web_tls_keys");
  const fs::path cert = keys.path / "station.crt", key = keys.path / "station.key";
  WriteSelfSignedCertificate(cert, key);
  ServerOptions o;
  o.tls_certificate = cert;
  o.tls_private_key = key;
  Station s("web_tls", o);
  ASSERT_TRUE(s.server->Tls());
  httplib::SSLClient c("127.0.0.1", s.port);
  c.set_ca_cert_path(cert.c_str());
  c.enable_server_certificate_verification(true);
  c.set_read_timeout(20, 0);
  const auto r = c.Post("/api/login", json{{"username", "tech1"}, {"password", "tech1-password"}}.dump(), "application/json");
  ASSERT_TRUE(r) << "no HTTPS response: " << httplib::to_string(r.error());
  EXPECT_EQ(r->status, 200) << r->body;
  const std::string set_cookie = r->get_header_value("Set-Cookie");
  EXPECT_NE(set_cookie.find("; Secure"), std::string::npos) << set_cookie;
  EXPECT_NE(set_cookie.find("HttpOnly"), std::string::npos) << set_cookie;
  EXPECT_EQ(r->get_header_value("Strict-Transport-Security"), "max-age=31536000");
  const auto me = c.Get("/api/me", {{"Cookie", set_cookie.substr(0, set_cookie.find(';'))}});
  ASSERT_TRUE(me);
  EXPECT_EQ(json::parse(me->body)["username"], "tech1");
  // Plain HTTP on the HTTPS port gets no answer; nor does a client that does not trust the certificate.
  EXPECT_FALSE(s.Client().Get("/api/me"));
  WriteSelfSignedCertificate(keys.path / "other.crt", keys.path / "other.key");
  httplib::SSLClient untrusting("127.0.0.1", s.port);
  untrusting.enable_server_certificate_verification(true);
  untrusting.set_ca_cert_path((keys.path / "other.crt").c_str());
  const auto refused = untrusting.Get("/api/me");
  EXPECT_FALSE(refused);
  EXPECT_EQ(refused.error(), httplib::Error::SSLServerVerification);
  // Without TLS: no Secure cookie (the browser would not send it over HTTP), no HSTS.
  Station plain("web_tls_plain");
  EXPECT_FALSE(plain.server->Tls());
  const auto pr = plain.Client().Post("/api/login", json{{"username", "tech1"}, {"password", "tech1-password"}}.dump(),
                                      "application/json");
  ASSERT_TRUE(pr);
  EXPECT_EQ(pr->get_header_value("Set-Cookie").find("Secure"), std::string::npos);
  EXPECT_FALSE(pr->has_header("Strict-Transport-Security"));
}

TEST(WebServer, BadTlsFilesAreRefusedBeforeAnythingIsWritten) {
  TempDir keys("web_tls_bad");
  const fs::path cert = keys.path / "a.crt", key = keys.path / "a.key", other_cert = keys.path / "b.crt",
                 other_key = keys.path / "b.key", garbage = keys.path / "garbage.pem";
  WriteSelfSignedCertificate(cert, key);
  WriteSelfSignedCertificate(other_cert, other_key);
  WriteTextAtomically(garbage, "not a certificate\n");
  auto expect_refused = [&](const fs::path& c, const fs::path& k, const std::string& message) {
    TempDir dir("web_tls_bad_data");
    ServerOptions o;
    o.data_dir = dir.path / "data";
    o.ui_dir = HS_WEB_STATIC_DIR;
    o.tls_certificate = c;
    o.tls_private_key = k;
    try {
      Server server(o, TestStages());
      ADD_FAILURE() << "accepted " << c << " / " << k;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(o.data_dir / "catalogue.sqlite")) << "the catalogue was opened";
  };
  expect_refused(cert, "", "both a certificate and its private key");
  expect_refused(keys.path / "missing.crt", key, "missing.crt' cannot be read");
  expect_refused(garbage, key, "garbage.pem' is not a PEM certificate");
  expect_refused(cert, other_key, "b.key' is not the PEM key of certificate");
  expect_refused(cert, garbage, "garbage.pem' is not the PEM key");
}

}  // namespace
}  // namespace hs::web
