// `handstation serve` killed (SIGKILL: no cleanup, no stop handler) while it runs the real
// model rebuild (station/model_rebuild.h: posture correction, Algorithm 1, PCA, evaluation,
// the model's files) at seven points, and while its capture stage shoots and writes a capture
// set at three, and as an imported scan mesh's registration starts; after every kill the
// station is restarted and must find a sound catalogue (no model version or scan recorded
// unless all its files are complete, no half file under a final name, the training set
// unchanged), the job interrupted, and resume it; the resumed rebuild
// must end in the figures of an uninterrupted one. The station is driven over HTTP as the
// browser would. The kills land on file events (inotify: a file begun under its temporary
// name, a rename done, a scan's mesh opened), so they hit the same step on a slow machine.
//
// Fast enough for CI: a coarse template (9 295 vertices instead of 33 000) and simulator
// meshes in template topology as the "registered" scans, written straight into the data folder
// with their catalogue rows (what the scan chain would have left).
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/inotify.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <thread>

#include "capture/capture_set.h"
#include "catalogue/catalogue.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/bbw.h"
#include "model/model_file.h"
#include "model/ssm.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"
#include "tests/catalogue/test_dir.h"
// After Eigen (the headers above): httplib.h includes <resolv.h>, whose `_res` macro breaks Eigen.
#include <httplib.h>

namespace hs::station {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

double SecondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// A one-camera simulated rig (sim-50's cam19, looking down on the hand): `serve --model`
// needs a rig, and every start renders the preview's simulated hand once per camera.
constexpr const char* kOneCameraRig =
    "id: sim-1-kill-test\n"
    "calibration_id: sim-1-nominal\n"
    "description: one camera of sim-50, for the serve kill tests\n"
    "defaults:\n"
    "  backend: sim\n"
    "  width: 1640\n"
    "  height: 1232\n"
    "  pixel_format: Mono8\n"
    "  exposure_us: 8000\n"
    "  gain_db: 0\n"
    "  trigger: software\n"
    "  intrinsics: {model: OPENCV, fx: 1980.0, fy: 1980.0, cx: 819.5, cy: 615.5, dist: [-0.05, 0.02, 0.0, 0.0, 0.0]}\n"
    "  look_at_mm: [0, 0, 0]\n"
    "cameras:\n"
    "  - {id: cam19, address: cam19, serial: SIM-cam19, center_mm: [-13.3, 100.4, 286.7], up: [0.0, 1.0, 0.0]}\n";

// ------------------------------------------------------------------ the station process

// `handstation serve` as a child process, its stdout and stderr in `log`.
class ServeProcess {
 public:
  ServeProcess(const std::vector<std::string>& args, fs::path log) : log_(std::move(log)) {
    std::string command = Concat("exec ", HS_HANDSTATION_EXE, " serve --port 0");
    for (const std::string& a : args) command += " '" + a + "'";
    command += Concat(" > '", log_.string(), "' 2>&1");
    pid_ = fork();
    if (pid_ == 0) {
      execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    // The port it listens on, from its start line (it loads the model and opens the catalogue first).
    const std::regex line(R"(http://127\.0\.0\.1:(\d+)/)");
    const auto deadline = Clock::now() + 60s;
    while (Clock::now() < deadline) {
      std::smatch m;
      const std::string text = Log();
      if (std::regex_search(text, m, line)) {
        port_ = std::stoi(m[1]);
        return;
      }
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error("handstation serve exited at start: " + text);
      }
      std::this_thread::sleep_for(20ms);
    }
    throw std::runtime_error("handstation serve did not start within 60 s: " + Log());
  }
  ~ServeProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
  }
  ServeProcess(const ServeProcess&) = delete;
  ServeProcess& operator=(const ServeProcess&) = delete;

  // SIGKILL; true when it was still running (so the signal, not an exit, ended it).
  bool Kill() {
    if (pid_ <= 0) return false;
    kill(pid_, SIGKILL);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
  }
  int port() const { return port_; }
  std::string Log() const {
    std::ifstream in(log_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

 private:
  fs::path log_;
  pid_t pid_ = -1;
  int port_ = 0;
};

// A logged-in user of the station's API (the login session lives in the catalogue, so it
// outlives a restart; `Reconnect` points it at the restarted station).
class ApiUser {
 public:
  ApiUser(int port, const std::string& username, const std::string& password) : port_(port) {
    const auto r = Client().Post("/api/login", json{{"username", username}, {"password", password}}.dump(),
                                 "application/json");
    if (!r || r->status != 200) throw std::runtime_error(Concat("login of ", username, ": ", r ? r->body : "no answer"));
    const std::string set_cookie = r->get_header_value("Set-Cookie");
    cookie_ = set_cookie.substr(0, set_cookie.find(';'));
    csrf_ = json::parse(r->body)["csrf_token"];
  }
  void Reconnect(int port) { port_ = port; }
  // The JSON body; throws naming the route and the answer for anything but `expected`.
  json Get(const std::string& path, int expected = 200) const {
    return Check("GET " + path, Client().Get(path.c_str(), {{"Cookie", cookie_}}), expected);
  }
  json Post(const std::string& path, const json& body, int expected = 200) const {
    return Check("POST " + path,
                 Client().Post(path.c_str(), {{"Cookie", cookie_}, {"X-CSRF-Token", csrf_}}, body.dump(), "application/json"),
                 expected);
  }
  json Job(int64_t id) const { return Get(Concat("/api/jobs/", id)); }
  // A curator's scan-mesh import: one multipart part named "mesh", and its units when given.
  json Upload(const std::string& path, const std::string& file_name, const std::string& bytes, int expected,
              const std::string& units = "") const {
    httplib::MultipartFormDataItems items{{"mesh", bytes, file_name, "application/octet-stream"}};
    if (!units.empty()) items.push_back({"units", units, "", ""});
    return Check("POST " + path, Client().Post(path.c_str(), {{"Cookie", cookie_}, {"X-CSRF-Token", csrf_}}, items), expected);
  }
  // A file route's status and bytes.
  std::pair<int, std::string> GetFile(const std::string& path) const {
    const auto r = Client().Get(path.c_str(), {{"Cookie", cookie_}});
    if (!r) throw std::runtime_error("GET " + path + ": no answer (" + httplib::to_string(r.error()) + ")");
    return {r->status, r->body};
  }

 private:
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(30, 0);
    return c;
  }
  static json Check(const std::string& what, const httplib::Result& r, int expected) {
    if (!r) throw std::runtime_error(what + ": no answer (" + httplib::to_string(r.error()) + ")");
    if (r->status != expected) throw std::runtime_error(Concat(what, ": HTTP ", r->status, " (expected ", expected, "): ", r->body));
    return json::parse(r->body);
  }
  int port_;
  std::string cookie_, csrf_;
};

bool Finished(const json& job) { return job["state"] == "done" || job["state"] == "failed"; }

// Polls the job (every 3 ms) until `when` holds, then SIGKILLs the station. The job as last
// seen before the kill; ADD_FAILURE naming `what` when the job finished first.
json KillWhen(ServeProcess& serve, const ApiUser& user, int64_t job_id, const std::function<bool(const json&)>& when,
              const std::string& what) {
  const auto deadline = Clock::now() + 300s;
  json job;
  while (Clock::now() < deadline) {
    job = user.Job(job_id);
    if (when(job)) {
      EXPECT_TRUE(serve.Kill()) << what << ": the station had exited before the kill";
      return job;
    }
    if (Finished(job)) {
      ADD_FAILURE() << what << ": the job ended before the kill point: " << job.dump();
      return job;
    }
    std::this_thread::sleep_for(3ms);
  }
  ADD_FAILURE() << what << ": not reached in 300 s; the job: " << job.dump();
  serve.Kill();
  return job;
}

// File events (inotify) that a kill can wait for: entries created or renamed into a folder,
// the same and files read to their end in every child folder created in it later whose name
// starts with `child_prefix` (a job's temporary model folder, a capture set's .partial folder,
// which keeps its watch when renamed to its final name), and single files opened or written.
// A kill on such an event lands where the station is at that moment (a file just begun under
// its temporary name, a rename just done, a scan's mesh being read), independent of the
// machine's speed. Made before the job is queued, so that it sees the child folder created.
class FileEvents {
 public:
  enum class Where { kFolder, kChild, kFile };
  FileEvents(const fs::path& folder, std::string child_prefix) : folder_(folder), child_prefix_(std::move(child_prefix)) {
    EnsureDirectory(folder);
    fd_ = inotify_init1(IN_CLOEXEC | IN_NONBLOCK);
    if (fd_ < 0) throw std::runtime_error("inotify_init1 failed");
    folder_wd_ = inotify_add_watch(fd_, folder.c_str(), IN_CREATE | IN_MOVED_TO | IN_ONLYDIR);
    if (folder_wd_ < 0) throw std::runtime_error("inotify_add_watch " + folder.string() + " failed");
  }
  ~FileEvents() { close(fd_); }
  FileEvents(const FileEvents&) = delete;
  FileEvents& operator=(const FileEvents&) = delete;
  // A single file; its events match the `prefix` `label`.
  void WatchFile(const fs::path& file, uint32_t mask, const std::string& label) {
    const int wd = inotify_add_watch(fd_, file.c_str(), mask);
    if (wd < 0) throw std::runtime_error("inotify_add_watch " + file.string() + " failed");
    file_labels_[wd] = label;
  }
  // Waits up to `timeout` for the `nth` event of `mask` (IN_CREATE: a file or folder begins,
  // IN_MOVED_TO: a rename ends, IN_CLOSE_NOWRITE: a file read to its end in a child folder,
  // IN_OPEN / IN_MODIFY: a watched file is opened / written) on an entry whose name (a watched
  // file: its label) starts with `prefix`. What it saw, or "" on timeout.
  std::string WaitFor(Where where, uint32_t mask, const std::string& prefix, int nth, std::chrono::seconds timeout) {
    const auto deadline = Clock::now() + timeout;
    alignas(inotify_event) char buffer[16384];
    while (Clock::now() < deadline) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 20) <= 0) continue;
      const ssize_t n = read(fd_, buffer, sizeof buffer);
      for (ssize_t at = 0; at < n;) {
        const auto* e = reinterpret_cast<const inotify_event*>(buffer + at);
        at += static_cast<ssize_t>(sizeof(inotify_event) + e->len);
        const auto file = file_labels_.find(e->wd);
        const std::string name = file != file_labels_.end() ? file->second : e->len ? e->name : "";
        if (e->wd == folder_wd_ && (e->mask & IN_CREATE) && (e->mask & IN_ISDIR) && !child_prefix_.empty() &&
            name.rfind(child_prefix_, 0) == 0) {
          const int wd =
              inotify_add_watch(fd_, (folder_ / name).c_str(), IN_CREATE | IN_MOVED_TO | IN_CLOSE_NOWRITE | IN_ONLYDIR);
          if (wd >= 0) child_wds_.insert(wd);
        }
        const bool here = where == Where::kFolder  ? e->wd == folder_wd_
                          : where == Where::kChild ? child_wds_.count(e->wd) > 0
                                                   : file != file_labels_.end();
        if (here && (e->mask & mask) && name.rfind(prefix, 0) == 0 && --nth <= 0) return name;
      }
    }
    return "";
  }

 private:
  fs::path folder_;
  std::string child_prefix_;
  int fd_ = -1, folder_wd_ = -1;
  std::set<int> child_wds_;
  std::map<int, std::string> file_labels_;
};

// A kill point: waits for a file event (FileEvents::WaitFor), then `delay`, then SIGKILLs the station.
struct EventKill {
  EventKill(FileEvents::Where w, uint32_t m, std::string p, int n = 1, double d = 0)
      : where(w), mask(m), prefix(std::move(p)), nth(n), delay_s(d) {}
  FileEvents::Where where;
  uint32_t mask;
  std::string prefix;  // of the entry's name
  int nth;             // the nth such event
  double delay_s;      // seconds from the event to the kill
};

// Waits for each event in turn (each after the one before), then SIGKILLs the station.
void KillOnEvents(FileEvents& events, ServeProcess& serve, const std::vector<EventKill>& steps) {
  std::string seen;
  for (const EventKill& k : steps) {
    const std::string name = events.WaitFor(k.where, k.mask, k.prefix, k.nth, 300s);
    EXPECT_NE(name, "") << "no event (mask " << k.mask << ") on " << k.prefix << "* (number " << k.nth << ") in 300 s";
    if (k.delay_s > 0) std::this_thread::sleep_for(std::chrono::duration<double>(k.delay_s));
    seen += (seen.empty() ? "" : ", then ") + name + (k.delay_s > 0 ? Concat(" + ", k.delay_s, " s") : "");
  }
  EXPECT_TRUE(serve.Kill()) << "the station had exited before the kill";
  std::printf("  killed on %s\n", seen.c_str());
}
void KillOnEvent(FileEvents& events, ServeProcess& serve, const EventKill& k) { KillOnEvents(events, serve, {k}); }

// What a folder holds, for the record of where a kill landed.
std::string Listing(const fs::path& folder) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(folder, ec)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : " ") + n;
  return ec ? "(none)" : out.empty() ? "(empty)" : out;
}

// ------------------------------------------------------------------ what a restart must find

// The scans of the training set as the catalogue holds them, and their files' checksums now.
std::vector<std::string> TrainingSetState(catalogue::Catalogue& c) {
  std::vector<std::string> rows;
  for (const catalogue::Scan& s : c.TrainingSet())
    rows.push_back(Concat(s.id, " ", s.opaque_id, " ", s.path, " ", s.mesh_path, " ", s.checksum, " files ",
                          catalogue::ChecksumPath(c.data_dir() / s.path)));
  return rows;
}

bool EndsWith(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

// Every file a model version must hold, each complete: "" when so, else what is wrong.
std::string IncompleteModelFolder(const fs::path& folder, const std::string& template_id, int num_components) {
  try {
    for (const auto& e : fs::directory_iterator(folder))
      if (e.path().filename().string().find(".tmp-") != std::string::npos)
        return Concat(e.path().string(), ": a temporary file in a final model folder");
    const model::ModelFile m = model::ReadModelFile(folder / "model.hsm", template_id);  // checks sizes and checksums
    if (m.model.NumComponents() != num_components)
      return Concat(folder.string(), "/model.hsm: ", m.model.NumComponents(), " components, expected ", num_components);
    for (const char* section : {"template_json", "template_ply", "skinning_weights"})
      if (!m.FindSection(section)) return Concat(folder.string(), "/model.hsm: no ", section, " section");
    const json evaluation = ReadJson(folder / "evaluation.json");
    if (evaluation["methods"].at(0)["compactness"].size() != static_cast<size_t>(num_components))
      return Concat(folder.string(), "/evaluation.json: ", evaluation["methods"][0]["compactness"].size(),
                    " compactness values, expected ", num_components);
    const std::string csv = ReadTextFile(folder / "curves.csv");
    if (std::count(csv.begin(), csv.end(), '\n') != num_components + 1 || !EndsWith(csv, "\n"))
      return Concat(folder.string(), "/curves.csv: not a header and ", num_components, " complete rows");
    for (const char* plot : {"compactness.png", "generalization.png", "specificity.png"}) {
      const std::string png = ReadTextFile(folder / plot);
      if (png.rfind("\x89PNG\r\n\x1a\n", 0) != 0 || !EndsWith(png, std::string("IEND\xae\x42\x60\x82")))
        return Concat(folder.string(), "/", plot, ": not a complete PNG (", png.size(), " bytes)");
    }
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

struct ModelExpectation {
  std::string template_id;
  int num_components = 0;
  std::vector<std::string> training_set;  // TrainingSetState at the start
  std::vector<int64_t> scan_ids;
};

// What a restart must find, with the station down. Returns the model versions in the catalogue.
std::vector<catalogue::Model> CheckConsistent(const fs::path& data, const ModelExpectation& x, const std::string& when) {
  SCOPED_TRACE(when);
  catalogue::Catalogue c(data);
  EXPECT_EQ(c.IntegrityCheck(), "ok");
  EXPECT_EQ(TrainingSetState(c), x.training_set) << "the training set or its files changed";
  const std::vector<catalogue::Model> models = c.ListModels();
  std::set<std::string> known;
  int current = 0;
  for (const catalogue::Model& m : models) {
    known.insert(fs::path(m.path).filename().string());
    current += m.status == "current";
    EXPECT_EQ(m.scan_ids, x.scan_ids) << "lineage of v" << m.version;
    EXPECT_EQ(IncompleteModelFolder(data / m.path, x.template_id, x.num_components), "")
        << "v" << m.version << " (" << m.status << ")";
  }
  if (!models.empty()) {
    EXPECT_EQ(current, 1) << "exactly one current model version";
    EXPECT_EQ(models.front().status, "current") << "the newest version is the current one";
  }
  // Under models/: the catalogue's versions, a killed job's temporary folder, and at most an
  // orphan version folder of a kill between its rename and its row, which must be complete.
  if (fs::is_directory(data / "models")) {
    for (const auto& e : fs::directory_iterator(data / "models")) {
      const std::string name = e.path().filename().string();
      if (name.rfind("tmp_job", 0) == 0 || known.count(name)) continue;
      EXPECT_TRUE(std::regex_match(name, std::regex("v[0-9]+"))) << "unexpected entry models/" << name;
      EXPECT_EQ(IncompleteModelFolder(e.path(), x.template_id, x.num_components), "") << "orphan models/" << name;
      std::printf("  %s: orphan folder models/%s (complete; replaced by the next build)\n", when.c_str(), name.c_str());
    }
  }
  return models;
}

void ExpectSameFigures(const json& a, const json& b, const std::string& what) {
  EXPECT_EQ(a["num_scans"], b["num_scans"]) << what;
  EXPECT_EQ(a["num_components"], b["num_components"]) << what;
  EXPECT_EQ(a["components_for_90_percent"], b["components_for_90_percent"]) << what;
  for (const char* curve : {"compactness", "generalization_mm", "specificity_mm"}) {
    ASSERT_EQ(a[curve].size(), b[curve].size()) << what << ": " << curve;
    for (size_t q = 0; q < a[curve].size(); ++q) {
      const double u = a[curve][q], v = b[curve][q];
      EXPECT_NEAR(u, v, 1e-9 * std::max(1.0, std::abs(u))) << what << ": " << curve << "[" << q << "]";
    }
  }
}

// ------------------------------------------------------------------ the station's data

constexpr int kNumScans = 24;
constexpr const char* kCuratorPassword = "curator-password";
constexpr const char* kTechnicianPassword = "technician-password";

model::ModelSection FileBytes(const std::string& name, const fs::path& path, const json& header) {
  const std::string bytes = ReadTextFile(path);
  return {name, header, std::vector<std::uint8_t>(bytes.begin(), bytes.end())};
}

// A station's base model (the coarse template and its skinning weights travel in it, as
// `model build --template --weights` writes them) and a data folder whose catalogue holds
// kNumScans consented scans in the training set, each a simulated hand in template
// topology at captures/session_<id>/register/registered.ply (the fourth a left hand, with the
// registration's chirality report beside it).
struct RebuildStation {
  fs::path model, data, rig;
  model::HandTemplate hand_template;
};

RebuildStation MakeRebuildStation(const fs::path& dir) {
  RebuildStation s;
  sim::TemplateOptions to;
  to.target_edge_length = 2.5;  // the product's template: 1.37 mm, 33 000 vertices
  to.grid_spacing = 1.5;
  s.hand_template = sim::BuildTemplate(to);
  const model::HandTemplate& t = s.hand_template;
  const model::SkinningWeights weights = model::ComputeSkinningWeights(t);
  model::WriteHandTemplate(dir / "template", t);
  model::WriteSkinningWeights(dir / "weights.bbw", weights);

  std::vector<sim::Subject> subjects;
  for (int i = 0; i < kNumScans; ++i) {
    sim::SubjectOptions o;
    o.write_scan = false;
    o.left_hand_fraction = i == 3 ? 1.0 : 0.0;
    subjects.push_back(sim::SubjectGenerator(t, o).Generate(500 + i, i));
  }
  model::ModelFile base;
  Eigen::MatrixXd X(3 * t.mesh.NumVertices(), 3);
  for (int i = 0; i < 3; ++i) X.col(i) = FlattenVertices(subjects[i].posed.V);
  base.model = model::FitShapeModel(X, model::SsmOptions{});
  base.faces = t.mesh.F;
  base.template_id = t.id;
  base.provenance = model::MakeProvenance({}, {{"purpose", "the base model of the serve kill test"}});
  base.sections = {FileBytes("template_json", dir / "template" / "template.json", {{"format", "handstation-template"}}),
                   FileBytes("template_ply", dir / "template" / "template.ply", {{"format", "ply"}}),
                   FileBytes("skinning_weights", dir / "weights.bbw",
                             {{"format", "handstation-skinning-weights"}, {"template_id", t.id}})};
  s.model = dir / "base.hsm";
  model::WriteModelFile(s.model, base);
  s.rig = dir / "rig-1.yaml";
  WriteTextAtomically(s.rig, kOneCameraRig);

  s.data = dir / "data";
  catalogue::CatalogueOptions co;
  co.password_cost = catalogue::CatalogueOptions::PasswordCost::kTestOnly;
  catalogue::Catalogue c(s.data, co);
  const catalogue::Account curator = c.CreateAccount("curator", kCuratorPassword, catalogue::Role::kCurator);
  const catalogue::Account tech = c.CreateAccount("tech", kTechnicianPassword, catalogue::Role::kTechnician);
  for (int i = 0; i < kNumScans; ++i) {
    const catalogue::Subject subject = c.GetOrCreateSubject(Concat("KILL-", i), catalogue::Consent::kGiven, tech);
    const catalogue::ScanSession session = c.StartScanSession(subject.id, tech);
    const std::string rel = Concat("captures/session_", session.id);
    const fs::path registered = s.data / rel / "register" / "registered.ply";
    EnsureDirectory(registered.parent_path());
    TriangleMesh m = subjects[i].posed;  // what registration gives: template topology, the scan's posture and frame
    if (subjects[i].left) {
      m.F.col(1).swap(m.F.col(2));
      WriteJson(registered.parent_path() / "report.json", {{"chirality", "left"}});
    }
    WriteMesh(registered, m);
    for (const char* stage : {"capture", "reconstruct", "register"}) c.SetStageState(session.id, stage, "done");
    const catalogue::Scan scan =
        c.AddScan(session.id, rel, catalogue::ChecksumPath(s.data / rel), rel + "/register/registered.ply");
    c.SetInTrainingSet(scan.id, true, curator);
  }
  return s;
}

// ------------------------------------------------------------------ the rebuild

// The model version whose row records `job_id` as its job, or 0.
int RecordedVersion(catalogue::Catalogue& c, int64_t job_id) {
  for (const catalogue::Model& m : c.ListModels())
    if (m.parameters.is_object() && m.parameters.value("job_id", int64_t{0}) == job_id) return m.version;
  return 0;
}

// A rebuild killed after its version's row and before its own end (interrupted on the restart):
// resumed, it must end at once with that version, building nothing again.
void ExpectResumeFindsItsVersion(const ApiUser& curator, int64_t job_id, int version) {
  const size_t versions = curator.Get("/api/models").size();
  curator.Post(Concat("/api/jobs/", job_id, "/resume"), json::object());
  json job;
  const auto deadline = Clock::now() + 60s;
  while (!Finished(job = curator.Job(job_id)) && Clock::now() < deadline) std::this_thread::sleep_for(5ms);
  EXPECT_EQ(job["state"], "done") << job.dump();
  EXPECT_EQ(job["result"].value("version", 0), version) << "the resumed job's result: " << job.dump();
  EXPECT_EQ(curator.Get("/api/models").size(), versions) << "the resume built version " << version << " again";
}


TEST(ServeKill, RealModelRebuildKilledAtEachStepResumesToTheUninterruptedFigures) {
  const auto t_test = Clock::now();
  TempDir dir("serve_kill_rebuild");
  const RebuildStation station = MakeRebuildStation(dir.path);
  std::printf("setup (template of %d vertices, its weights, %d scans): %.1f s\n", station.hand_template.mesh.NumVertices(),
              kNumScans, SecondsSince(t_test));
  const std::vector<std::string> args = {"--data", station.data.string(), "--rig", station.rig.string(), "--model",
                                         station.model.string(), "--workers", "1"};
  int starts = 0;
  auto start = [&] { return std::make_unique<ServeProcess>(args, dir.path / Concat("serve_", ++starts, ".log")); };
  const fs::path models_dir = station.data / "models";

  ModelExpectation expect;
  expect.template_id = station.hand_template.id;
  expect.num_components = kNumScans - 1;
  std::vector<fs::path> meshes;  // in the order the rebuild reads them
  {
    catalogue::Catalogue c(station.data);
    expect.training_set = TrainingSetState(c);
    for (const catalogue::Scan& s : c.TrainingSet()) {
      expect.scan_ids.push_back(s.id);
      meshes.push_back(station.data / s.mesh_path);
    }
  }
  ASSERT_EQ(meshes.size(), static_cast<size_t>(kNumScans));

  // 1. The uninterrupted rebuild: the reference figures, and how long its steps take.
  auto serve = start();
  ApiUser curator(serve->port(), "curator", kCuratorPassword);
  json job;
  double evaluation_seconds = 0;
  {
    using W = FileEvents::Where;
    FileEvents events(models_dir, "tmp_job");
    const int64_t id = curator.Post("/api/models/rebuild", json::object(), 202)["id"];
    const auto t0 = Clock::now();
    ASSERT_NE(events.WaitFor(W::kFolder, IN_CREATE, "tmp_job", 1, 300s), "");
    const double t_started = SecondsSince(t0);
    ASSERT_NE(events.WaitFor(W::kChild, IN_MOVED_TO, "model.hsm", 1, 300s), "");
    const double t_model = SecondsSince(t0);
    ASSERT_NE(events.WaitFor(W::kChild, IN_CREATE, "evaluation.json.tmp-", 1, 300s), "");
    const double t_evaluated = SecondsSince(t0);
    ASSERT_NE(events.WaitFor(W::kFolder, IN_MOVED_TO, "v", 1, 300s), "");
    const double t_renamed = SecondsSince(t0);
    while (!Finished(job = curator.Job(id))) std::this_thread::sleep_for(5ms);
    ASSERT_EQ(job["state"], "done") << job.dump();
    std::printf("uninterrupted rebuild: %.2f s to its folder, %.2f s correction + Algorithm 1 + PCA + model.hsm, "
                "%.2f s evaluation, %.2f s writing the evaluation, done %.2f s after the request\n",
                t_started, t_model - t_started, t_evaluated - t_model, t_renamed - t_evaluated, SecondsSince(t0));
    evaluation_seconds = t_evaluated - t_model;
  }
  std::vector<catalogue::Model> models = CheckConsistent(station.data, expect, "after the uninterrupted rebuild");
  ASSERT_EQ(models.size(), 1u);
  ASSERT_EQ(models[0].version, 1);
  const json reference_figures = models[0].parameters;
  const model::ModelFile reference_model = model::ReadModelFile(station.data / models[0].path / "model.hsm");

  // 2. A second rebuild of the same training set, killed again and again, each time resumed
  //    after a restart. Each kill must find the job where it was meant to land (its last
  //    message). The last two may be outrun (the job finishes before the kill lands): the
  //    next point is then tried on a new job.
  using W = FileEvents::Where;
  struct RebuildKill {
    std::string name;
    EventKill event;
    std::vector<std::string> messages;  // the job's last message before the kill starts with one of these
  };
  const std::vector<RebuildKill> points = {
      {"early (its folder just made)", {W::kFolder, IN_CREATE, "tmp_job"}, {"started", "posture corrected"}},
      {Concat("mid-correction (scan ", kNumScans / 2 + 1, "/", kNumScans, " being read)"),
       {W::kFile, IN_OPEN, "scan"},
       {"posture corrected"}},
      {"writing model.hsm", {W::kChild, IN_CREATE, "model.hsm.tmp-"}, {"building the PCA model", "evaluating"}},
      {"during the evaluation (a quarter of the way)", {W::kChild, IN_MOVED_TO, "model.hsm", 1, 0.25 * evaluation_seconds},
       {"evaluating"}},
      {"writing evaluation.json", {W::kChild, IN_CREATE, "evaluation.json.tmp-"}, {"evaluating"}},
      {"writing the last plot", {W::kChild, IN_CREATE, "specificity.png.tmp-"}, {"evaluating", "model v"}},
      {"at the rename of the finished folder", {W::kFolder, IN_MOVED_TO, "v"}, {"evaluating", "model v"}},
  };
  int64_t job_id = 0;  // 0: the next kill point starts a new job
  int resumes = 0, finished_versions = 1, outran = 0, recorded_before_end = 0;
  std::vector<std::string> outcomes;
  for (size_t p = 0; p < points.size(); ++p) {
    const RebuildKill& point = points[p];
    SCOPED_TRACE("kill " + point.name);
    FileEvents events(models_dir, "tmp_job");
    events.WatchFile(meshes[kNumScans / 2], IN_OPEN, Concat("scan ", kNumScans / 2 + 1, "'s mesh opened"));
    if (job_id == 0) {
      job_id = curator.Post("/api/models/rebuild", json::object(), 202)["id"];
      resumes = 0;
    } else {  // the interrupted job, resumed on the restarted station
      EXPECT_EQ(curator.Post(Concat("/api/jobs/", job_id, "/resume"), json::object())["attempts"], ++resumes + 1);
    }
    KillOnEvent(events, *serve, point.event);
    {
      catalogue::Catalogue c(station.data);
      const catalogue::Job row = *c.FindJob(job_id);
      const std::string folder = Listing(models_dir / Concat("tmp_job", job_id));
      std::printf("  kill %zu, %s: job %lld %s at '%s'; its folder: %s\n", p + 1, point.name.c_str(),
                  static_cast<long long>(job_id), row.state.c_str(), row.message.c_str(), folder.c_str());
      EXPECT_TRUE(std::any_of(point.messages.begin(), point.messages.end(),
                              [&](const std::string& m) { return row.message.rfind(m, 0) == 0; }))
          << "the kill landed elsewhere: the job's message is '" << row.message << "'";
      const bool recorded = RecordedVersion(c, job_id) > 0;
      outcomes.push_back(Concat(point.name, ": ", row.state == "done" ? "outrun (done)"
                                                  : recorded          ? "after its version's row, before its end"
                                                                      : row.message));
      if (row.state == "done") {
        ++outran;
        EXPECT_TRUE(recorded) << "a finished rebuild without its version";
      } else {
        EXPECT_EQ(row.state, "running") << "what the kill left";
      }
      if (recorded) {
        ++finished_versions;  // the kill came after the version's row: a finished version
        recorded_before_end += row.state != "done";
      }
    }
    models = CheckConsistent(station.data, expect, "after the kill " + point.name);
    EXPECT_EQ(models.size(), static_cast<size_t>(finished_versions)) << "a version recorded before its job ended";
    serve = start();
    curator.Reconnect(serve->port());
    const json after = curator.Job(job_id);
    if (after["state"] != "done") {
      EXPECT_EQ(after["state"], "interrupted") << after.dump();
      EXPECT_NE(serve->Log().find("1 job(s) were interrupted"), std::string::npos) << serve->Log();
    }
    if (models.size() > 1 && models.front().parameters.value("job_id", int64_t{0}) == job_id) {
      if (after["state"] != "done") ExpectResumeFindsItsVersion(curator, job_id, models.front().version);
      job_id = 0;  // the next kill point on a new job
    }
    // Through the API: the current version's model file as on disk, the killed one's not at all
    // (not even from an orphan folder of the rename).
    const json listed = curator.Get("/api/models");
    EXPECT_EQ(listed.at(0)["status"], "current");
    const int current = listed.at(0)["version"];
    EXPECT_EQ(current, finished_versions);
    const auto [status, bytes] = curator.GetFile(Concat("/api/models/", current, "/files/model.hsm"));
    EXPECT_EQ(status, 200);
    EXPECT_TRUE(bytes == ReadTextFile(models_dir / Concat("v", current) / "model.hsm")) << "v" << current << "/model.hsm served";
    EXPECT_EQ(curator.GetFile(Concat("/api/models/", current + 1, "/files/model.hsm")).first, 404)
        << "v" << current + 1 << " is served before its job ended";
  }

  // 3. The last resume runs to the end: the figures of the uninterrupted rebuild.
  if (job_id == 0)
    job_id = curator.Post("/api/models/rebuild", json::object(), 202)["id"];
  else
    EXPECT_EQ(curator.Post(Concat("/api/jobs/", job_id, "/resume"), json::object())["attempts"], ++resumes + 1);
  const auto t_last = Clock::now();
  while (!Finished(job = curator.Job(job_id))) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(job["state"], "done") << job.dump();
  std::printf("last resume to the end: %.2f s\n", SecondsSince(t_last));
  serve.reset();  // SIGTERM: a clean stop
  models = CheckConsistent(station.data, expect, "at the end");
  ASSERT_EQ(models.size(), static_cast<size_t>(finished_versions + 1));
  for (const catalogue::Model& m : models) {
    EXPECT_EQ(m.status, m.version == models.front().version ? "current" : "superseded") << "v" << m.version;
    if (m.version == 1) continue;
    ExpectSameFigures(m.parameters, reference_figures, Concat("v", m.version, " against the uninterrupted v1"));
    const model::ModelFile f = model::ReadModelFile(station.data / m.path / "model.hsm");
    EXPECT_LT((f.model.mean - reference_model.model.mean).cwiseAbs().maxCoeff(), 1e-9) << "v" << m.version << " mean";
    EXPECT_LT((f.model.variances() - reference_model.model.variances()).cwiseAbs().maxCoeff(),
              1e-9 * reference_model.model.variances().maxCoeff())
        << "v" << m.version << " variances";
    EXPECT_EQ(f.provenance["scan_ids"], reference_model.provenance["scan_ids"]) << "v" << m.version;
  }
  for (const auto& e : fs::directory_iterator(models_dir))
    EXPECT_NE(e.path().filename().string().rfind("tmp_job", 0), 0u) << "left behind: " << e.path();

  // 4. The one window the kills above rarely hit (the station usually outruns the kill): after
  //    the version's row, before the job's end. Made as such a kill leaves it (the job running,
  //    its version current), then the station restarted: the resume must find that version.
  {
    catalogue::Catalogue c(station.data);
    ASSERT_EQ(RecordedVersion(c, job_id), models.front().version);
    c.UpdateJob(job_id, "running", 0.8, "evaluating: compactness, generalization, specificity");
  }
  serve = start();
  curator.Reconnect(serve->port());
  EXPECT_EQ(curator.Job(job_id)["state"], "interrupted");
  ExpectResumeFindsItsVersion(curator, job_id, models.front().version);
  serve.reset();
  EXPECT_EQ(CheckConsistent(station.data, expect, "after the resume of a recorded version").size(), models.size());
  std::printf("kills:");
  for (const std::string& o : outcomes) std::printf("\n  %s", o.c_str());
  std::printf("\n%d of %zu kills outrun, %d between the version's row and the job's end; %zu model versions; "
              "%d station starts; test %.1f s\n",
              outran, points.size(), recorded_before_end, models.size(), starts, SecondsSince(t_test));
}

// ------------------------------------------------------------------ the capture stage

// What a restart must find on a capture-only station, with the station down: a scan row
// only for finished captures, each pointing at a complete capture set with its checksum;
// the killed session's folder either absent or a complete set (its .partial folder may be
// left); nothing else under captures/.
void CheckCapturesConsistent(const fs::path& data, int64_t killed_session, const std::string& when) {
  SCOPED_TRACE(when);
  catalogue::Catalogue c(data);
  EXPECT_EQ(c.IntegrityCheck(), "ok");
  std::set<std::string> known;
  for (const catalogue::Scan& s : c.ListScans()) {
    known.insert(fs::path(s.path).filename().string());
    EXPECT_NE(s.session_id, killed_session) << "a scan row for the killed capture";
    EXPECT_EQ(catalogue::ChecksumPath(data / s.path), s.checksum) << s.path;
    EXPECT_NO_THROW(capture::ReadCaptureSet(data / s.path)) << s.path;
  }
  const std::string killed = Concat("session_", killed_session);
  for (const auto& e : fs::directory_iterator(data / "captures")) {
    const std::string name = e.path().filename().string();
    if (known.count(name) || name == killed + ".partial") continue;
    EXPECT_EQ(name, killed) << "unexpected entry captures/" << name;
    try {
      const capture::CaptureSet set = capture::ReadCaptureSet(e.path());  // sizes and checksums of every image
      std::printf("  %s: captures/%s is a complete set of %zu cameras without its row (replaced on resume)\n",
                  when.c_str(), name.c_str(), set.cameras.size());
    } catch (const std::exception& x) {
      ADD_FAILURE() << "captures/" << name << " is under its final name but not a complete set: " << x.what();
    }
  }
  const std::optional<catalogue::ScanSession> session = c.FindScanSession(killed_session);
  ASSERT_TRUE(session);
  EXPECT_EQ(session->capture_state, "running") << "what the kill left";
}

// The capture stage of a station without a model (one synchronised shot of the simulated
// 50-camera rig written as a capture set, then the quality gate's image checks), killed
// during the shot, half-way through writing the images and just after the set's rename.
TEST(ServeKill, CaptureKilledWhileShootingAndWritingResumesToACompleteSet) {
  const auto t_test = Clock::now();
  TempDir dir("serve_kill_capture");
  const fs::path data = dir.path / "data";
  {
    catalogue::CatalogueOptions co;
    co.password_cost = catalogue::CatalogueOptions::PasswordCost::kTestOnly;
    catalogue::Catalogue c(data, co);
    c.CreateAccount("tech", kTechnicianPassword, catalogue::Role::kTechnician);
  }
  const std::vector<std::string> args = {"--data", data.string(), "--rig", Concat(HS_SOURCE_DIR, "/config/rigs/sim-50.yaml"),
                                         "--workers", "1"};
  int starts = 0;
  auto start = [&] { return std::make_unique<ServeProcess>(args, dir.path / Concat("serve_", ++starts, ".log")); };
  auto serve = start();
  ApiUser tech(serve->port(), "tech", kTechnicianPassword);

  // 1. An uninterrupted capture, for the record of how long its steps take.
  json job = tech.Post("/api/sessions", {{"pseudonym", "CAPTURE-1"}, {"consent", "given"}}, 201)["job"];
  const auto t0 = Clock::now();
  double t_capturing = 0, t_writing = 0, t_quality = 0;
  while (!Finished(job = tech.Job(job["id"]))) {
    const std::string message = job.value("message", "");
    if (!t_capturing && message == "capturing") t_capturing = SecondsSince(t0);
    if (!t_writing && message.rfind("writing", 0) == 0) t_writing = SecondsSince(t0);
    if (!t_quality && message.rfind("quality", 0) == 0) t_quality = SecondsSince(t0);
    std::this_thread::sleep_for(3ms);
  }
  ASSERT_EQ(job["state"], "done") << job.dump();
  std::printf("uninterrupted capture: %.2f s (the shot from %.2f s, writing from %.2f s, the quality gate from %.2f s)\n",
              SecondsSince(t0), t_capturing, t_writing, t_quality);

  // 2. A second session's capture, killed three times, resumed after each restart.
  const json started = tech.Post("/api/sessions", {{"pseudonym", "CAPTURE-2"}, {"consent", "given"}}, 201);
  const int64_t job_id = started["job"]["id"], session_id = started["session"]["id"];
  const std::string set_name = Concat("session_", session_id);
  using W = FileEvents::Where;
  struct CaptureKill {
    std::string name;
    std::vector<EventKill> events;      // none: as soon as the job says "capturing" (the shot touches no file)
    std::vector<std::string> messages;  // the job's last message before the kill starts with one of these
  };
  const std::vector<CaptureKill> points = {
      {"during the shot", {}, {"capturing"}},
      {"half-way through writing the images (the 25th of 50 begun)", {{W::kChild, IN_CREATE, "cam", 25}}, {"writing"}},
      {"just after the set's rename", {{W::kFolder, IN_MOVED_TO, set_name}}, {"writing", "quality gate"}},
  };
  for (size_t p = 0; p < points.size(); ++p) {
    const CaptureKill& point = points[p];
    SCOPED_TRACE("kill " + point.name);
    FileEvents events(data / "captures", set_name + ".partial");
    if (p > 0) {
      EXPECT_EQ(tech.Post(Concat("/api/jobs/", job_id, "/resume"), json::object())["attempts"], int(p) + 1);
    }
    if (point.events.empty()) {
      KillWhen(*serve, tech, job_id, [](const json& j) { return j.value("message", "") == "capturing"; }, point.name);
    } else {
      KillOnEvents(events, *serve, point.events);
    }
    {
      catalogue::Catalogue c(data);
      const catalogue::Job row = *c.FindJob(job_id);
      std::printf("  kill %zu, %s: job %s at '%s'; captures/: %s; the partial set holds %zu files\n", p + 1,
                  point.name.c_str(), row.state.c_str(), row.message.c_str(), Listing(data / "captures").c_str(),
                  fs::is_directory(data / "captures" / (set_name + ".partial"))
                      ? static_cast<size_t>(std::distance(fs::directory_iterator(data / "captures" / (set_name + ".partial")),
                                                          fs::directory_iterator()))
                      : size_t{0});
      EXPECT_EQ(row.state, "running") << "the capture finished before the kill";
      EXPECT_TRUE(std::any_of(point.messages.begin(), point.messages.end(),
                              [&](const std::string& m) { return row.message.rfind(m, 0) == 0; }))
          << "the kill landed elsewhere: the job's message is '" << row.message << "'";
    }
    CheckCapturesConsistent(data, session_id, "after the kill " + point.name);
    serve = start();
    tech.Reconnect(serve->port());
    EXPECT_EQ(tech.Job(job_id)["state"], "interrupted");
    EXPECT_EQ(tech.Get(Concat("/api/sessions/", session_id))["stages"]["capture"], "interrupted");
    EXPECT_NE(serve->Log().find("1 job(s) were interrupted"), std::string::npos) << serve->Log();
  }

  // 3. Resumed to the end: one scan row, a complete set, nothing partial left.
  EXPECT_EQ(tech.Post(Concat("/api/jobs/", job_id, "/resume"), json::object())["attempts"], int(points.size()) + 1);
  while (!Finished(job = tech.Job(job_id))) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(job["state"], "done") << job.dump();
  EXPECT_EQ(tech.Get(Concat("/api/sessions/", session_id))["stages"]["capture"], "done");
  serve.reset();
  catalogue::Catalogue c(data);
  EXPECT_EQ(c.IntegrityCheck(), "ok");
  const std::vector<catalogue::Scan> scans = c.ListScans();
  ASSERT_EQ(scans.size(), 2u);
  const catalogue::Scan& scan = scans.back();
  EXPECT_EQ(scan.session_id, session_id);
  EXPECT_EQ(scan.path, "captures/" + set_name);
  EXPECT_EQ(catalogue::ChecksumPath(data / scan.path), scan.checksum);
  EXPECT_EQ(capture::ReadCaptureSet(data / scan.path).cameras.size(), 50u);
  EXPECT_TRUE(fs::is_regular_file(data / scan.path / "quality.json"));
  EXPECT_FALSE(fs::exists(data / "captures" / (set_name + ".partial")));

  // 4. The window the kills above cannot aim at: after the scan's row, before the job's end.
  //    Made as such a kill leaves it (the job and the capture stage running, the row written),
  //    then the station restarted: the resume must keep the scan as it is (no new shot under
  //    its row, no second row) and end the job.
  const std::string set_checksum = catalogue::ChecksumPath(data / scan.path);
  c.UpdateJob(job_id, "running", 0.9, "quality gate");
  c.SetStageState(session_id, "capture", "running");
  serve = start();
  tech.Reconnect(serve->port());
  EXPECT_EQ(tech.Job(job_id)["state"], "interrupted");
  tech.Post(Concat("/api/jobs/", job_id, "/resume"), json::object());
  while (!Finished(job = tech.Job(job_id))) std::this_thread::sleep_for(20ms);
  EXPECT_EQ(job["state"], "done") << job.dump();
  EXPECT_EQ(job["result"].value("opaque_id", ""), scan.opaque_id) << job.dump();
  EXPECT_EQ(tech.Get(Concat("/api/sessions/", session_id))["stages"]["capture"], "done");
  serve.reset();
  const std::vector<catalogue::Scan> after = c.ListScans();
  ASSERT_EQ(after.size(), 2u) << "a second row for the session";
  EXPECT_EQ(after.back().checksum, scan.checksum);
  EXPECT_EQ(catalogue::ChecksumPath(data / scan.path), set_checksum) << "the set under the row was taken again";
  std::printf("test %.1f s\n", SecondsSince(t_test));
}

// A curator's imported scan mesh through the real chain (`serve --model`, ScanSessionConfig::
// scan_mesh): a simulated hand's scan-like mesh, its registration job SIGKILLed as the register
// stage starts, the station restarted and the job resumed: the session goes on from the
// registration (what came before it is not done again), the scan gets its template-topology mesh
// (checked against the simulator's truth) and joins the training set.
TEST(ServeKill, AnImportedScanMeshIsRegisteredByTheRealChainAfterAKill) {
  const auto t_test = Clock::now();
  TempDir dir("serve_kill_import");
  const RebuildStation station = MakeRebuildStation(dir.path);
  const sim::Subject hand = sim::SubjectGenerator(station.hand_template, sim::SubjectOptions{}).Generate(1001, 0);
  TriangleMesh in_metres = hand.scan;  // as another scanner may write it: the upload says so
  in_metres.V /= 1000;
  WriteMesh(dir.path / "scan.ply", in_metres);
  const std::string bytes = ReadTextFile(dir.path / "scan.ply");
  const std::vector<std::string> args = {"--data", station.data.string(), "--rig", station.rig.string(), "--model",
                                         station.model.string(), "--workers", "1"};
  int starts = 0;
  auto start = [&] { return std::make_unique<ServeProcess>(args, dir.path / Concat("serve_", ++starts, ".log")); };
  auto serve = start();
  ApiUser curator(serve->port(), "curator", kCuratorPassword);
  const int64_t subject = curator.Get("/api/subjects").at(0)["id"];
  const json imported = curator.Upload(Concat("/api/subjects/", subject, "/scans"), "scan.ply", bytes, 201, "m");
  const int64_t job_id = imported["job"]["id"], scan_id = imported["scan"]["id"], session_id = imported["scan"]["session_id"];
  const auto t0 = Clock::now();
  KillWhen(*serve, curator, job_id, [](const json& j) { return j.value("message", "") == "register ..."; },
           "as the registration starts");
  const double t_to_register = SecondsSince(t0);
  const fs::path session = station.data / Concat("captures/session_", session_id);
  {
    catalogue::Catalogue c(station.data);
    EXPECT_TRUE(c.FindScan(scan_id)->mesh_path.empty());
    const json state = ReadJson(session / "session.json");
    EXPECT_EQ(state["stages"]["capture"]["state"], "done");
    EXPECT_EQ(state["stages"]["quality"]["state"], "skipped");
    EXPECT_EQ(state["stages"]["reconstruct"]["state"], "done");
  }
  const std::string captured = ReadTextFile(session / "capture" / "report.json");
  const auto converted = fs::last_write_time(session / "reconstruct" / "scan.ply");

  serve = start();
  curator.Reconnect(serve->port());
  EXPECT_EQ(curator.Job(job_id)["state"], "interrupted");
  curator.Post(Concat("/api/jobs/", job_id, "/resume"), json::object());
  const auto t1 = Clock::now();
  json job;
  while (!Finished(job = curator.Job(job_id)) && SecondsSince(t1) < 600) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(job["state"], "done") << job.dump() << "\n" << serve->Log();
  const double t_resumed = SecondsSince(t1);
  EXPECT_EQ(ReadTextFile(session / "capture" / "report.json"), captured) << "the capture stage ran again";
  EXPECT_EQ(fs::last_write_time(session / "reconstruct" / "scan.ply"), converted) << "the conversion ran again";
  json row;
  for (const json& s : curator.Get("/api/scans"))
    if (s["id"] == scan_id) row = s;
  EXPECT_EQ(row["registration"]["state"], "registered") << row.dump();
  EXPECT_EQ(row["has_mesh"], true);
  const TriangleMesh registered = ReadMesh(session / "register" / "registered.ply");
  ASSERT_EQ(registered.NumVertices(), hand.posed.NumVertices());
  const double error_mm = (registered.V - hand.posed.V).rowwise().norm().mean();
  EXPECT_LT(error_mm, 2.5);  // 1.70 mm measured: the coarse template with the 3-subject model as its prior
  EXPECT_TRUE(fs::is_regular_file(session / "export" / "fitted_restored.stl"));
  EXPECT_NEAR(ReadMesh(session / "reconstruct" / "scan.ply").V.maxCoeff(), hand.scan.V.maxCoeff(), 1e-6) << "not in mm";
  // The viewer's first mesh was made as the job ended (its cache entry and face counts).
  int cached = 0;
  for (const auto& e : fs::directory_iterator(station.data / "cache" / Concat("session_", session_id)))
    cached += e.path().filename().string().rfind("deviation.ply.f16000.", 0) == 0;
  EXPECT_EQ(cached, 2);
  curator.Post(Concat("/api/scans/", scan_id, "/training"), {{"in", true}});
  {
    catalogue::Catalogue c(station.data);
    EXPECT_EQ(c.FindScan(scan_id)->mesh_path, Concat("captures/session_", session_id, "/register/registered.ply"));
    EXPECT_TRUE(c.FindScan(scan_id)->in_training_set);
    EXPECT_EQ(c.FindScanSession(session_id)->register_state, "done");
    EXPECT_EQ(c.IntegrityCheck(), "ok");
  }
  std::printf("import of a %d-vertex scan mesh: %.1f s to the register stage, killed; resumed to the end in %.1f s; "
              "registration %.3f mm mean per vertex from the truth (%d-vertex template); test %.1f s\n",
              hand.scan.NumVertices(), t_to_register, t_resumed, error_mm, registered.NumVertices(), SecondsSince(t_test));
}

}  // namespace
}  // namespace hs::station
