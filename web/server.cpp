#include "web/server.h"

#include <httplib.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <sodium.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <optional>
#include <iostream>
#include <regex>
#include <set>

#include "core/durable.h"
#include "core/error.h"
#include "core/file_util.h"
#include "web/leftovers.h"
#include "web/mesh_files.h"

namespace hs::web {
namespace fs = std::filesystem;
using catalogue::Account;
using catalogue::Role;
using nlohmann::json;

namespace {

constexpr const char* kCookie = "hs_session";

// An error with an HTTP status, thrown inside handlers.
struct ApiError : std::runtime_error {
  int status;
  ApiError(int s, const std::string& m) : std::runtime_error(m), status(s) {}
};

void SendJson(httplib::Response& res, int status, const json& body) {
  res.status = status;
  // Client text echoed in a message may be invalid UTF-8: replaced, never a throw.
  res.set_content(body.dump(-1, ' ', false, json::error_handler_t::replace), "application/json");
}

void SendError(httplib::Response& res, int status, const std::string& message) {
  SendJson(res, status, {{"error", message}, {"status", status}});
}

std::string CookieValue(const httplib::Request& req, const std::string& name) {
  const std::string header = req.get_header_value("Cookie");
  size_t pos = 0;
  while (pos < header.size()) {
    size_t end = header.find(';', pos);
    if (end == std::string::npos) end = header.size();
    std::string item = header.substr(pos, end - pos);
    const size_t first = item.find_first_not_of(' ');
    item = first == std::string::npos ? "" : item.substr(first);
    if (item.rfind(name + "=", 0) == 0) return item.substr(name.size() + 1);
    pos = end + 1;
  }
  return "";
}

bool SameSecret(const std::string& a, const std::string& b) {
  return a.size() == b.size() && !a.empty() && sodium_memcmp(a.data(), b.data(), a.size()) == 0;
}

int64_t PathId(const httplib::Request& req, int index = 1) {
  try {
    const std::string s = req.matches[index];
    if (s.empty() || s.size() > 18) throw std::invalid_argument("");
    return std::stoll(s);
  } catch (const std::exception&) {
    throw ApiError(400, "bad id in the path");
  }
}

std::string RequireString(const json& body, const std::string& field, size_t max_len = 200) {
  if (!body.contains(field)) throw ApiError(400, Concat("field '", field, "': missing"));
  if (!body[field].is_string()) throw ApiError(400, Concat("field '", field, "': expected a string"));
  const std::string s = body[field].get<std::string>();
  if (s.size() > max_len) throw ApiError(400, Concat("field '", field, "': longer than ", max_len, " characters"));
  return s;
}

std::string OptionalString(const json& body, const std::string& field, const std::string& fallback, size_t max_len = 500) {
  if (!body.contains(field)) return fallback;
  return RequireString(body, field, max_len);
}

json ToJson(const catalogue::Subject& s) {
  return {{"id", s.id}, {"pseudonym", s.pseudonym}, {"consent", catalogue::ConsentName(s.consent)},
          {"created_utc", s.created_utc}, {"num_scans", s.num_scans}};
}
json ToJson(const catalogue::ScanSession& s) {
  return {{"id", s.id}, {"subject_id", s.subject_id}, {"pseudonym", s.pseudonym}, {"technician", s.technician},
          {"stages", {{"capture", s.capture_state}, {"reconstruct", s.reconstruct_state}, {"register", s.register_state}}},
          {"created_utc", s.created_utc}, {"updated_utc", s.updated_utc}};
}
json ToJson(const catalogue::Scan& s) {
  return {{"id", s.id}, {"opaque_id", s.opaque_id}, {"session_id", s.session_id}, {"subject_id", s.subject_id},
          {"pseudonym", s.pseudonym}, {"path", s.path}, {"checksum", s.checksum}, {"has_mesh", !s.mesh_path.empty()},
          {"in_training_set", s.in_training_set}, {"retired", s.retired}, {"retired_reason", s.retired_reason},
          {"created_utc", s.created_utc}, {"source", s.source}};
}
json ToJson(const catalogue::Model& m) {
  return {{"id", m.id}, {"version", m.version}, {"status", m.status}, {"status_reason", m.status_reason},
          {"path", m.path}, {"created_utc", m.created_utc}, {"parameters", m.parameters}, {"scan_ids", m.scan_ids}};
}
json ToJson(const catalogue::Job& j) {
  return {{"id", j.id}, {"kind", j.kind}, {"owner", j.owner}, {"session_id", j.session_id}, {"state", j.state},
          {"progress", j.progress}, {"message", j.message}, {"result", j.result}, {"attempts", j.attempts},
          {"created_utc", j.created_utc}, {"updated_utc", j.updated_utc}};
}

constexpr const char* kExportedDocumentCsp =
    "default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; form-action 'none'; base-uri 'none'; frame-ancestors 'none'";

std::string MimeType(const fs::path& p) {
  const std::string ext = p.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".js") return "text/javascript; charset=utf-8";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".png") return "image/png";
  if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".pdf") return "application/pdf";
  if (ext == ".json") return "application/json";
  if (ext == ".stl") return "model/stl";
  if (ext == ".obj") return "model/obj";
  return "application/octet-stream";
}

// Where a scan session's files live, relative to the data folder.
std::string SessionFolder(int64_t session_id) { return Concat("captures/session_", session_id); }
// Where the viewer's decimated copies of a session's exports are cached (web/mesh_files.h).
fs::path ViewerCacheFolder(const fs::path& data_dir, int64_t session_id) {
  return data_dir / "cache" / Concat("session_", session_id);
}

// The catalogue's stage state that a job kind's work moves ("" for none).
std::string JobStage(const std::string& kind) {
  if (kind == "capture") return "capture";
  if (kind == "register") return "register";
  return "";
}

// Where an imported scan is on its way to the template: "registered", the state of its
// registration job (queued, running, failed, interrupted) with its progress and message,
// or "unavailable" when the station registers no imports.
json ImportRegistration(const catalogue::Scan& scan, const std::optional<catalogue::Job>& job) {
  if (!scan.mesh_path.empty()) return {{"state", "registered"}, {"job_id", job ? job->id : 0}};
  if (!job) return {{"state", "unavailable"}, {"message", "this station does not register imported scans (no model)"}};
  json r = {{"state", job->state}, {"job_id", job->id}, {"progress", job->progress}, {"message", job->message}};
  if (job->state == "done") r = {{"state", "failed"}, {"job_id", job->id}, {"message", "ended without a registered mesh"}};
  if (r["state"] == "failed") r["error"] = r["message"];
  return r;
}

// A file of `root` (canonical) named by a relative URL path; 400 for anything that
// could leave the folder (.., ., backslashes, NUL, absolute, a symlink out), 404 when absent.
fs::path FileInside(const fs::path& root, std::string rel, const char* what) {
  const fs::path p(rel);
  if (rel.empty() || rel.find('\0') != std::string::npos || rel.find('\\') != std::string::npos || p.is_absolute() ||
      rel[0] == '/' || std::any_of(p.begin(), p.end(), [](const fs::path& c) { return c == ".." || c == "."; }))
    throw ApiError(400, Concat("path outside the ", what));
  std::error_code ec;
  const fs::path full = fs::canonical(root / p, ec);
  if (ec || !fs::is_regular_file(full)) throw ApiError(404, "no such file");
  if (full.string().rfind(root.string() + "/", 0) != 0) throw ApiError(400, Concat("path outside the ", what));
  return full;
}

// The one route that takes a large body (multipart/form-data, ServerOptions::max_upload_bytes).
const std::regex kUploadRoute(R"(/api/subjects/(\d+)/scans)");

// "64 MiB", "256 KiB" or "1000 bytes", with the exact count when rounded: for limits in messages.
std::string SizeText(size_t bytes) {
  if (bytes % (1 << 20) == 0) return Concat(bytes >> 20, " MiB (", bytes, " bytes)");
  if (bytes % 1024 == 0) return Concat(bytes >> 10, " KiB (", bytes, " bytes)");
  return Concat(bytes, " bytes");
}

// The extension of an uploaded file's name (".ply"), or "" when its last part has none. The
// name itself is never used as a path, nor stored (it may hold a patient's name).
std::string UploadExtension(const std::string& file_name) {
  const size_t dot = file_name.rfind('.');
  if (dot == std::string::npos || file_name.find_first_of("/\\", dot) != std::string::npos) return "";
  return file_name.substr(dot, 8);
}

// An upload's `units` field: the factor that takes its coordinates to millimetres.
double ImportScaleToMm(const std::string& units) {
  if (units == "mm") return 1.0;
  if (units == "cm") return 10.0;
  if (units == "m") return 1000.0;
  static const std::regex kPrintable("[A-Za-z0-9 ._-]{0,16}");  // echoed only when harmless
  throw ApiError(400, Concat("units: ", std::regex_match(units, kPrintable) ? "'" + units + "'" : std::string("the value given"),
                             " is not one of mm, cm, m (the unit of the mesh's coordinates)"));
}

constexpr int kMinDecimatedFaces = 100, kMaxDecimatedFaces = 2'000'000;

// The ?faces= of a mesh file: 400 naming what is wrong.
int FacesParameter(const std::string& value, const std::string& name) {
  const std::string ext = fs::path(name).extension().string();
  if (ext != ".ply" && ext != ".obj" && ext != ".stl")
    throw ApiError(400, Concat("faces: only mesh files (.ply, .obj, .stl) can be decimated, not '", name, "'"));
  if (value.empty() || value.size() > 7 || value.find_first_not_of("0123456789") != std::string::npos)
    throw ApiError(400, Concat("faces: expected a whole number of triangles from ", kMinDecimatedFaces, " to ",
                               kMaxDecimatedFaces, " (got '", value.substr(0, 20), "')"));
  const int faces = std::stoi(value);
  if (faces < kMinDecimatedFaces || faces > kMaxDecimatedFaces)
    throw ApiError(400, Concat("faces: ", faces, " is outside ", kMinDecimatedFaces, " to ", kMaxDecimatedFaces));
  return faces;
}

// Where a session's quality verdict is: the scan chain's quality stage (done, or
// failed with a retake verdict) with its images in capture/set/, or the
// capture-only stage's quality.json beside the images.
struct QualityFiles {
  fs::path report, set_dir;
  std::string source;
};
std::optional<QualityFiles> FindQuality(const fs::path& session) {
  const QualityFiles candidates[] = {
      {session / "quality" / "report.json", session / "capture" / "set", "scan chain quality stage"},
      {session / "quality.failed" / "report.json", session / "capture" / "set", "scan chain quality stage (stopped the chain)"},
      {session / "quality.json", session, "image checks after the capture"}};
  for (const auto& c : candidates)
    if (fs::is_regular_file(c.report)) return c;
  return std::nullopt;
}

// The registration of a scan-chain session and its gate (docs/SCAN_SESSION.md): the
// self-check's verdict, reasons and notes (register/report.json), the acceptance and the
// correct stage's state (session.json); nullopt while there is no registration. "stopped":
// the chain stopped at the gate (a verdict other than ok, not accepted, the correct stage failed).
// InputError (or a json exception) when a file is unreadable.
std::optional<json> FindRegistration(const fs::path& session) {
  const fs::path report_file = session / "register" / "report.json";
  if (!fs::is_regular_file(report_file)) return std::nullopt;
  const json report = ReadJson(report_file);
  const json state = fs::is_regular_file(session / "session.json") ? ReadJson(session / "session.json") : json::object();
  const std::string verdict = report.value("verdict", "ok");  // registered before the self-check: none, passed
  const json check = report.value("check", json::object());
  const json accepted = state.value("registration_accepted", json());
  const std::string correct = state.value("stages", json::object()).value("correct", json::object()).value("state", "pending");
  return json{{"verdict", verdict},
              {"reasons", check.value("reasons", json::array())},
              {"notes", check.value("notes", json::array())},
              {"chirality", report.value("chirality", "")},
              {"accepted", accepted},
              {"correct", correct},
              {"stopped", verdict != "ok" && accepted.is_null() && correct == "failed"},
              {"check", check}};
}

// The session's list entry of FindRegistration: {verdict, accepted, stopped} or null.
json RegistrationSummary(const fs::path& session) {
  try {
    const std::optional<json> r = FindRegistration(session);
    if (!r) return nullptr;
    return {{"verdict", (*r)["verdict"]}, {"accepted", !(*r)["accepted"].is_null()}, {"stopped", (*r)["stopped"]}};
  } catch (const std::exception&) {
    return {{"verdict", "unreadable"}, {"accepted", false}, {"stopped", false}};
  }
}

// Who accepts a registration the self-check did not pass: whoever runs the session's chain (its
// technician for a captured scan, a curator for an imported one) or an admin. "" when `a` may,
// else why not.
std::string AcceptRefusal(const Account& a, const catalogue::Job& chain) {
  if (a.role == Role::kAdmin) return "";
  if (chain.kind == "capture" && a.role != Role::kTechnician)
    return Concat("role ", catalogue::RoleName(a.role), " may not accept the registration of a captured scan (its technician does)");
  if (chain.kind == "register" && a.role != Role::kCurator)
    return Concat("role ", catalogue::RoleName(a.role), " may not accept the registration of an imported scan (a curator does)");
  return "";
}

// The capture-set folder of a session (for its images), if it has one.
std::optional<fs::path> SessionSetDir(const fs::path& session) {
  for (const fs::path& d : {session / "capture" / "set", session})
    if (fs::is_regular_file(d / "metadata.json")) return d;
  return std::nullopt;
}

// The import map of index.html as a CSP source ('sha256-...'), so that the one
// inline script the UI needs is allowed and no other is; empty when there is none.
std::string ImportMapHash(const fs::path& index_html) {
  const std::string html = ReadTextFile(index_html);
  const std::string open = "<script type=\"importmap\">";
  const size_t a = html.find(open);
  if (a == std::string::npos) return "";
  const size_t b = html.find("</script>", a);
  if (b == std::string::npos) return "";
  const std::string body = html.substr(a + open.size(), b - a - open.size());
  unsigned char hash[crypto_hash_sha256_BYTES];
  crypto_hash_sha256(hash, reinterpret_cast<const unsigned char*>(body.data()), body.size());
  char b64[sodium_base64_ENCODED_LEN(crypto_hash_sha256_BYTES, sodium_base64_VARIANT_ORIGINAL)];
  sodium_bin2base64(b64, sizeof b64, hash, sizeof hash, sodium_base64_VARIANT_ORIGINAL);
  return Concat("'sha256-", b64, "'");
}

bool IsRole(const Account& a, std::initializer_list<Role> roles) {
  if (a.role == Role::kAdmin) return true;
  for (Role r : roles)
    if (a.role == r) return true;
  return false;
}

// An HTTPS server on the PEM certificate (chain) and private key; InputError naming the
// file when OpenSSL refuses one (unreadable, not PEM, key not the certificate's).
std::unique_ptr<httplib::Server> TlsServer(const fs::path& certificate, const fs::path& private_key) {
  for (const fs::path& f : {certificate, private_key})
    if (!std::ifstream(f)) throw InputError(Concat("TLS file '", f.string(), "' cannot be read"));
  std::string failure;
  auto OpenSslError = [] {
    char text[256] = "";
    ERR_error_string_n(ERR_get_error(), text, sizeof text);
    ERR_clear_error();
    return std::string(text);
  };
  auto server = std::make_unique<httplib::SSLServer>([&](SSL_CTX& ctx) {
    SSL_CTX_set_min_proto_version(&ctx, TLS1_2_VERSION);
    if (SSL_CTX_use_certificate_chain_file(&ctx, certificate.c_str()) != 1) {
      failure = Concat("TLS certificate '", certificate.string(), "' is not a PEM certificate: ", OpenSslError());
      return false;
    }
    if (SSL_CTX_use_PrivateKey_file(&ctx, private_key.c_str(), SSL_FILETYPE_PEM) != 1 ||
        SSL_CTX_check_private_key(&ctx) != 1) {
      failure = Concat("TLS private key '", private_key.string(), "' is not the PEM key of certificate '",
                       certificate.string(), "': ", OpenSslError());
      return false;
    }
    return true;
  });
  if (!server->is_valid()) throw InputError(failure.empty() ? "TLS context could not be created" : failure);
  return server;
}

}  // namespace

void ServerOptions::Check() const {
  HS_CHECK(!data_dir.empty(), "data_dir is empty");
  HS_CHECK(!ui_dir.empty(), "ui_dir is empty");
  HS_CHECK(port >= 0 && port <= 65535, "port=", port);
  HS_CHECK(session_ttl.count() > 0, "session_ttl=", session_ttl.count());
  HS_CHECK(max_body_bytes > 0, "max_body_bytes=", max_body_bytes);
  HS_CHECK(max_upload_bytes >= max_body_bytes, "max_upload_bytes=", max_upload_bytes, " < max_body_bytes=", max_body_bytes);
  HS_CHECK(http_threads >= 2, "http_threads=", http_threads);
  HS_CHECK(preview_interval.count() > 0, "preview_interval=", preview_interval.count());
  HS_CHECK(data_lock_wait.count() >= 0, "data_lock_wait=", data_lock_wait.count());
  if (tls_certificate.empty() != tls_private_key.empty())
    throw InputError("TLS needs both a certificate and its private key (--tls-cert and --tls-key)");
  jobs.Check();
  catalogue.Check();
  login_throttle.Check();
}

std::shared_ptr<PidLockFile> LockDataFolder(const fs::path& data_dir, std::chrono::milliseconds wait) {
  return std::make_shared<PidLockFile>(data_dir / "serve.lock", Concat("data folder ", data_dir.string()), wait);
}

Stages TestStages(std::chrono::milliseconds step, int steps) {
  Stages s;
  s.capture = [step, steps](const StageContext& ctx, const std::string& out_rel) {
    const fs::path out = ctx.data_dir / out_rel;
    fs::remove_all(out);
    EnsureDirectory(out);
    for (int i = 0; i < steps; ++i) {
      std::this_thread::sleep_for(step);
      ctx.progress(double(i + 1) / steps, Concat("test capture step ", i + 1, "/", steps));
    }
    WriteJson(out / "capture.json", {{"format", "handstation.test_capture/1"}, {"steps", steps}});
    WriteTextAtomically(out / "mesh.obj", "v 0 0 0\nv 10 0 0\nv 0 10 0\nf 1 2 3\n");
    EnsureDirectory(out / "export");
    WriteTextAtomically(out / "export" / "report.html", "<!doctype html><title>test report</title><h1>test report</h1>\n");
    return CaptureOutput{out_rel, out_rel + "/mesh.obj", {{"stage", "test"}, {"steps", steps}}};
  };
  s.rebuild = [step, steps](const StageContext& ctx, const std::vector<catalogue::Scan>& scans, const fs::path& out) {
    json ids = json::array();
    for (const auto& scan : scans) ids.push_back(scan.opaque_id);
    for (int i = 0; i < steps; ++i) {
      std::this_thread::sleep_for(step);
      ctx.progress(double(i + 1) / steps, Concat("test rebuild step ", i + 1, "/", steps));
    }
    WriteJson(out / "model.json", {{"format", "handstation.test_model/1"}, {"scans", ids}});
    // Stand-in curves in the shape of model/'s evaluation.json, so model versions can be compared.
    const int n = static_cast<int>(scans.size());
    json compactness = json::array(), gen = json::array(), spec = json::array(), sd = json::array();
    for (int q = 1; q <= std::max(3, n - 1); ++q) {
      compactness.push_back(1.0 - std::pow(0.5, q));
      gen.push_back(3.0 / q + 1.0 / n);
      spec.push_back(2.0 + 0.1 * q);
      sd.push_back(0.1);
    }
    WriteJson(out / "evaluation.json",
              {{"num_shapes", n}, {"units", "mm"}, {"stand_in", true},
               {"methods", {{{"name", "test"}, {"compactness", compactness}, {"generalization_mean_mm", gen},
                             {"generalization_sd_mm", sd}, {"specificity_mean_mm", spec}, {"specificity_sd_mm", sd}}}}});
    return json{{"method", "test"}, {"num_scans", scans.size()}, {"files", {"model.json", "evaluation.json"}}};
  };
  s.register_import = [step, steps](const StageContext& ctx, const std::string& mesh_rel, const std::string& out_rel) {
    const fs::path out = ctx.data_dir / out_rel, mesh = ctx.data_dir / mesh_rel;
    fs::remove_all(out);
    EnsureDirectory(out);
    for (int i = 0; i < steps; ++i) {
      std::this_thread::sleep_for(step);
      ctx.progress(double(i + 1) / (steps + 1), Concat("test registration step ", i + 1, "/", steps));
    }
    // The upload's units as the real stage takes them: the coordinates times scale_to_mm are mm.
    const double scale = ctx.params.value("scale_to_mm", 1.0);
    const double d = MeshFileDiagonal(mesh) * scale;
    if (!(d >= 80 && d <= 700))
      throw InputError(Concat("scan size ", d, " (bounding-box diagonal", scale == 1.0 ? "" : Concat(", scaled by ", scale),
                              ") is outside the 80..700 mm expected for a hand in millimetres (test registration)"));
    const std::string name = "registered" + mesh.extension().string();
    CopyMeshScaled(mesh, out / name, scale);
    return CaptureOutput{out_rel, out_rel + "/" + name, {{"stage", "test"}, {"diagonal_mm", d}, {"scale_to_mm", scale}}};
  };
  return s;
}

// The request being handled, after authentication.
struct Server::Request {
  const httplib::Request& http;
  httplib::Response& res;
  catalogue::LoginSession session;
  json body;
  const Account& who() const { return session.account; }
};

Server::Server(ServerOptions options, Stages stages) : options_(std::move(options)), stages_(std::move(stages)) {
  options_.Check();
  HS_CHECK(stages_.capture && stages_.rebuild, "every stage needs a function");
  // First: bad TLS files are refused before the catalogue is touched.
  http_ = options_.tls_certificate.empty() ? std::make_unique<httplib::Server>()
                                           : TlsServer(options_.tls_certificate, options_.tls_private_key);
  if (!fs::is_regular_file(options_.ui_dir / "index.html"))
    throw InputError(Concat("UI folder ", options_.ui_dir.string(), ": no index.html"));
  ui_root_ = fs::canonical(options_.ui_dir);
  const std::string hash = ImportMapHash(ui_root_ / "index.html");
  csp_ = Concat("default-src 'self'; script-src 'self'", hash.empty() ? "" : " " + hash, "; frame-ancestors 'none'");
  std::error_code ec;
  if (!options_.vendor_dir.empty() && fs::is_directory(options_.vendor_dir, ec))
    vendor_root_ = fs::canonical(options_.vendor_dir);
  // Before anything in the data folder is read or changed: a second server on it (or a restart
  // while the old process still finishes its jobs) must not mark the first one's jobs
  // interrupted nor remove their partial folders.
  data_lock_ = options_.data_lock ? options_.data_lock : LockDataFolder(options_.data_dir, options_.data_lock_wait);
  HS_CHECK(data_lock_->file() == options_.data_dir / "serve.lock", "data_lock is ", data_lock_->file());
  catalogue_ = std::make_unique<catalogue::Catalogue>(options_.data_dir, options_.catalogue);
  recovery_ = catalogue_->MarkInterruptedWork();
  RemoveLeftovers(*catalogue_, std::cerr);  // after the marking: it tells what a resume can still use
  login_throttle_ = std::make_unique<LoginThrottle>(*catalogue_, options_.login_throttle);
  queue_ = std::make_unique<JobQueue>(options_.jobs);
  Routes();
}

Server::~Server() { Stop(); }

int Server::Start() {
  const int port = options_.port == 0 ? http_->bind_to_any_port(options_.bind)
                                      : (http_->bind_to_port(options_.bind, options_.port) ? options_.port : -1);
  if (port <= 0) throw InputError(Concat("cannot listen on ", options_.bind, ":", options_.port));
  auto finished = std::make_shared<std::atomic<bool>>(false);
  listener_ = std::thread([this, finished] {
    http_->listen_after_bind();
    *finished = true;
  });
  // httplib's stop() does nothing until the listener thread has marked itself running,
  // so a Stop() right after Start() would leave the thread listening and join forever.
  while (!http_->is_running() && !*finished) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return port;
}

void Server::Stop() {
  if (http_) http_->stop();
  if (listener_.joinable()) listener_.join();
  queue_.reset();  // joins the workers after their current job
  if (data_lock_) data_lock_->Release();  // another server may take the data folder now
}

void Server::WaitForJobs() { queue_->WaitIdle(); }

json Server::WithFiles(const catalogue::ScanSession& s) const {
  json j = ToJson(s);
  const fs::path folder = options_.data_dir / SessionFolder(s.id);
  j["report"] = fs::is_regular_file(folder / "export" / "report.html");
  j["deviation"] = fs::is_regular_file(folder / "export" / "deviation.ply");
  j["measurements"] = fs::is_regular_file(folder / "export" / "measurements.json");
  j["registration"] = RegistrationSummary(folder);
  j["quality"] = nullptr;
  if (const auto q = FindQuality(folder)) {
    try {
      j["quality"] = ReadJson(q->report).value("verdict", "unknown");
    } catch (const std::exception&) {
      j["quality"] = "unreadable";
    }
  }
  return j;
}

void Server::SubmitJob(int64_t job_id) {
  const bool queued = queue_->TrySubmitWith([this, job_id] { return [this, job_id] { RunJob(job_id); }; });
  if (!queued) {
    catalogue_->UpdateJob(job_id, "interrupted", 0, "job queue full when submitted; resume it later");
    const auto job = catalogue_->FindJob(job_id);
    if (job && job->session_id > 0 && !JobStage(job->kind).empty())
      catalogue_->SetStageState(job->session_id, JobStage(job->kind), "interrupted");
    throw ApiError(503, Concat("job queue full (", options_.jobs.capacity, " waiting); try again shortly"));
  }
}

void Server::RunJob(int64_t job_id) {
  const std::optional<catalogue::Job> job = catalogue_->FindJob(job_id);
  if (!job) return;
  StageContext ctx;
  ctx.job_id = job_id;
  ctx.params = job->params;
  ctx.data_dir = options_.data_dir;
  ctx.progress = [this, job_id](double f, const std::string& m) { catalogue_->UpdateJob(job_id, "running", f, m); };
  catalogue_->UpdateJob(job_id, "running", 0, "started");
  try {
    if (job->kind == "capture") {
      ++captures_running_;
      auto released = std::make_shared<std::atomic<bool>>(false);
      ctx.cameras_done = [this, released] {
        if (!released->exchange(true)) --captures_running_;
      };
      struct Done {
        std::function<void()> f;
        ~Done() { f(); }
      } done{ctx.cameras_done};
      // Killed after the scan's row, before this job's end: the capture is done (running it again
      // would replace the files under that row and add a second row for the session).
      for (const catalogue::Scan& s : catalogue_->ListScans()) {
        if (s.session_id != job->session_id) continue;
        catalogue_->SetStageState(s.session_id, "capture", "done");
        if (!s.mesh_path.empty()) {  // a registered mesh: the whole chain ran
          catalogue_->SetStageState(s.session_id, "reconstruct", "done");
          catalogue_->SetStageState(s.session_id, "register", "done");
        }
        catalogue_->UpdateJob(job_id, "done", 1, "scan " + s.opaque_id, {{"scan_id", s.id}, {"opaque_id", s.opaque_id}});
        return;
      }
      ReleasePreviewForCapture();
      catalogue_->SetStageState(job->session_id, "capture", "running");
      const std::string rel = SessionFolder(job->session_id);
      const CaptureOutput out = stages_.capture(ctx, rel);
      const std::string checksum = catalogue::ChecksumPath(options_.data_dir / out.path);
      const catalogue::Scan scan = catalogue_->AddScan(job->session_id, out.path, checksum, out.mesh_path);
      catalogue_->SetStageState(job->session_id, "capture", "done");
      if (!out.mesh_path.empty() && out.report.value("stage", "") == "scan") {  // the whole chain ran (serve --model)
        catalogue_->SetStageState(job->session_id, "reconstruct", "done");
        catalogue_->SetStageState(job->session_id, "register", "done");
      }
      PrebuildViewerMesh(ctx, job->session_id);
      catalogue_->UpdateJob(job_id, "done", 1, "scan " + scan.opaque_id,
                            {{"scan_id", scan.id}, {"opaque_id", scan.opaque_id}, {"report", out.report}});
    } else if (job->kind == "rebuild") {
      // Killed after its version's row, before this job's end: that version is the job's result.
      for (const catalogue::Model& m : catalogue_->ListModels()) {
        if (!m.parameters.is_object() || m.parameters.value("job_id", int64_t{0}) != job_id) continue;
        catalogue_->UpdateJob(job_id, "done", 1, Concat("model v", m.version), {{"version", m.version}});
        return;
      }
      const std::vector<catalogue::Scan> scans = catalogue_->TrainingSet();
      if (scans.empty()) throw InputError("the training set is empty: add consented scans first");
      const fs::path tmp = options_.data_dir / "models" / Concat("tmp_job", job_id);
      fs::remove_all(tmp);
      EnsureDirectory(tmp);
      json params = stages_.rebuild(ctx, scans, tmp);
      params["job_id"] = job_id;  // so that a resume after a kill between the two rows below finds it
      std::vector<int64_t> ids;
      for (const auto& s : scans) ids.push_back(s.id);
      std::lock_guard lock(model_mutex_);
      const int version = catalogue_->NextModelVersion();
      const std::string rel = Concat("models/v", version);
      fs::remove_all(options_.data_dir / rel);  // an orphan of a kill between rename and commit
      RenameDurably(tmp, options_.data_dir / rel);  // the files on disk before the row that points at them
      catalogue_->AddModel(version, rel, params, ids);
      catalogue_->UpdateJob(job_id, "done", 1, Concat("model v", version), {{"version", version}});
    } else if (job->kind == "register") {
      const auto scan = catalogue_->FindScan(job->params.value("scan_id", int64_t{0}));
      if (!scan) throw InputError(Concat("scan ", job->params.value("scan_id", int64_t{0}), ": not found"));
      auto registered = [&](const catalogue::Scan& s, const json& report) {
        catalogue_->UpdateJob(job_id, "done", 1, "registered " + s.opaque_id,
                              {{"scan_id", s.id}, {"opaque_id", s.opaque_id}, {"mesh_path", s.mesh_path}, {"report", report}});
      };
      // Killed after the scan's registration, before this job's end: the registration is done.
      if (!scan->mesh_path.empty()) {
        catalogue_->SetStageState(scan->session_id, "register", "done");
        registered(*scan, nullptr);
        return;
      }
      if (!stages_.register_import) throw InputError("this station does not register imported scans (started without a model)");
      catalogue_->SetStageState(scan->session_id, "register", "running");
      const CaptureOutput out =
          stages_.register_import(ctx, job->params.at("mesh").get<std::string>(), SessionFolder(scan->session_id));
      const Account owner{job->owner_id, job->owner};
      const catalogue::Scan done = catalogue_->SetScanRegistered(scan->id, out.mesh_path, owner);
      PrebuildViewerMesh(ctx, scan->session_id);
      registered(done, out.report);
    } else {
      throw InputError(Concat("unknown job kind '", job->kind, "'"));
    }
  } catch (const std::exception& e) {
    if (!JobStage(job->kind).empty() && job->session_id > 0) {
      try {
        catalogue_->SetStageState(job->session_id, JobStage(job->kind), "failed");
      } catch (...) {
      }
    }
    catalogue_->UpdateJob(job_id, "failed", 0, e.what());
  }
}

// The cache lies outside the session folder: that folder is the scan's files, whose
// checksum the catalogue keeps, so nothing is added to it after the scan's row.
std::string Server::DecimateOnRequest(Request& r, int64_t session_id, const std::string& name, fs::path* file) {
  if (!r.http.has_param("faces")) return "";
  const DecimatedFile d = DecimatedExport(session_id, name, *file, FacesParameter(r.http.get_param_value("faces"), name));
  r.res.set_header("X-Mesh-Faces", std::to_string(d.faces));
  r.res.set_header("X-Mesh-Original-Faces", std::to_string(d.original_faces));
  r.res.set_header("X-Mesh-Cache", d.from_cache ? "hit" : "miss");
  *file = d.path;
  return Concat(" (", d.faces, " of ", d.original_faces, " faces", d.from_cache ? ", cached" : "", ")");
}

DecimatedFile Server::DecimatedExport(int64_t session_id, const std::string& name, const fs::path& original, int faces) {
  std::lock_guard lock(decimate_mutex_);  // one decimation at a time: the station has two cores
  try {
    return DecimateCached(original, name, ViewerCacheFolder(options_.data_dir, session_id), faces);
  } catch (const InputError& e) {
    std::cerr << "handstation serve: session " << session_id << ": " << e.what() << "\n";
    throw ApiError(500, Concat(name, " cannot be read as a mesh (logged on the station)"));
  }
}

void Server::PrebuildViewerMesh(const StageContext& ctx, int64_t session_id) {
  const fs::path file = options_.data_dir / SessionFolder(session_id) / "export" / kViewerMesh;
  if (!fs::is_regular_file(file)) return;  // no 3D result (a capture without the chain)
  try {
    ctx.progress(1, "preparing the 3D view");
    const auto t0 = std::chrono::steady_clock::now();
    std::lock_guard lock(decimate_mutex_);  // a view asked meanwhile waits, then finds it cached
    const DecimatedFile d = DecimateCached(file, kViewerMesh, ViewerCacheFolder(options_.data_dir, session_id), kViewerFaces);
    std::cerr << "handstation serve: session " << session_id << ": " << kViewerMesh << " for the viewer, " << d.faces
              << " of " << d.original_faces << " faces, in "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() << " s\n";
  } catch (const std::exception& e) {
    std::cerr << "handstation serve: session " << session_id << ": the viewer's mesh is not prepared ahead (" << e.what()
              << "); the job goes on\n";
  }
}

catalogue::Scan Server::StoreImport(int64_t subject_id, const std::string& bytes, const MeshSummary& mesh,
                                    const std::string& units, const Account& curator) {
  // A name of the server's choosing; the client's file name is neither a path nor stored.
  const std::string rel = Concat("imports/import_", catalogue::RandomHex(8));
  const fs::path folder = options_.data_dir / rel;
  const fs::path partial = folder.string() + ".partial";
  try {
    fs::remove_all(partial);
    EnsureDirectory(partial);
    const std::string name = "scan." + mesh.format;
    WriteFileAtomically(partial / name, [&](std::ostream& out) { out.write(bytes.data(), static_cast<std::streamsize>(bytes.size())); });
    WriteJson(partial / "import.json", {{"format", "handstation.import/1"}, {"mesh", name}, {"mesh_format", mesh.format},
                                        {"bytes", bytes.size()}, {"vertices", mesh.vertices}, {"faces", mesh.faces},
                                        {"colors", mesh.colors}, {"units", units}, {"scale_to_mm", ImportScaleToMm(units)},
                                        {"imported_by", curator.username},
                                        {"imported_utc", catalogue::UtcNow()}});
    RenameDurably(partial, folder);
    // The files first, their row second: a kill in between leaves an orphan folder, never a row without files.
    return catalogue_->ImportScan(subject_id, rel, catalogue::ChecksumPath(folder), curator,
                                  Concat(mesh.format, ", ", mesh.vertices, " vertices, ", mesh.faces, " faces, ", bytes.size(),
                                         " bytes, units ", units));
  } catch (...) {
    std::error_code ec;
    fs::remove_all(partial, ec);
    fs::remove_all(folder, ec);
    throw;
  }
}

void Server::ReleasePreviewForCapture() {
  if (!stages_.preview.release) return;
  std::lock_guard grab(preview_grab_mutex_);  // waits for at most one preview grab
  stages_.preview.release();
}

std::shared_ptr<const Server::PreviewCache> Server::Preview(bool& paused) {
  if (!stages_.preview.grab) throw ApiError(404, "this station has no rig preview (started without --rig)");
  auto cached = [this] {
    std::lock_guard lock(preview_state_mutex_);
    return preview_;
  };
  auto fresh = [this](const std::shared_ptr<const PreviewCache>& p) {
    return p && std::chrono::steady_clock::now() - p->at < options_.preview_interval;
  };
  paused = captures_running_ > 0;
  std::shared_ptr<const PreviewCache> last = cached();
  if (paused || fresh(last)) {
    if (!last) throw ApiError(409, "a capture is running: the preview resumes when it has finished");
    return last;
  }
  std::unique_lock grab(preview_grab_mutex_, std::try_to_lock);
  if (!grab.owns_lock()) {
    if (last) return last;  // another request is grabbing: no one waits for a newer picture
    grab.lock();
  }
  last = cached();
  if (fresh(last)) return last;
  if (captures_running_ > 0) {  // a capture started while this request waited
    paused = true;
    if (!last) throw ApiError(409, "a capture is running: the preview resumes when it has finished");
    return last;
  }
  PreviewImage img;
  try {
    img = stages_.preview.grab();
  } catch (const std::exception& e) {
    throw ApiError(503, Concat("preview failed: ", e.what()));
  }
  auto next = std::make_shared<PreviewCache>();
  next->jpeg = std::move(img.jpeg);
  next->jpeg_small = std::move(img.jpeg_small);
  next->info = std::move(img.info);
  next->frame = last ? last->frame + 1 : 1;
  next->at = std::chrono::steady_clock::now();
  std::lock_guard lock(preview_state_mutex_);
  preview_ = next;
  return next;
}

void Server::Routes() {
  httplib::Server& http = *http_;
  http.new_task_queue = [n = options_.http_threads] { return new httplib::ThreadPool(n); };
  // httplib reads a body up to this into memory before any handler; the pre-routing handler
  // below refuses larger bodies than max_body_bytes (or an unauthorised upload) before that.
  http.set_payload_max_length(options_.max_upload_bytes);
  http.set_keep_alive_timeout(2);
  http.set_read_timeout(10);
  http.set_write_timeout(10);
  // A status set by httplib itself (404 no route, 413 too large, 400 bad request
  // line) has no body: give it the same JSON shape as ours.
  http.set_error_handler(httplib::Server::HandlerWithResponse([this](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
    const std::string what =
        res.status == 404   ? "no such route"
        : res.status == 413 ? (std::regex_match(req.path, kUploadRoute)
                                   ? Concat("upload too large: the limit is ", SizeText(options_.max_upload_bytes))
                                   : Concat("request body too large: the limit is ", SizeText(options_.max_body_bytes)))
                            : "request rejected";
    SendError(res, res.status, what);
    return httplib::Server::HandlerResponse::Handled;
  }));
  http.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    SendError(res, 500, "internal error");
  });
  http.set_post_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    res.set_header("X-Content-Type-Options", "nosniff");
    res.set_header("X-Frame-Options", "DENY");
    res.set_header("Referrer-Policy", "no-referrer");
    if (!res.has_header("Content-Security-Policy")) res.set_header("Content-Security-Policy", csp_);
    if (req.path.rfind("/api/", 0) == 0) res.set_header("Cache-Control", "no-store");
    if (Tls()) res.set_header("Strict-Transport-Security", "max-age=31536000");
  });

  // kSessionReader: technicians (their own sessions) and curators (all); admins pass every check.
  enum Access { kPublic, kAnyone, kTechnician, kSessionReader, kCurator, kAdmin };
  // The login session of a request that `access` lets in (401/403 otherwise; CSRF checked
  // when it changes state).
  auto authenticate = [this](const httplib::Request& req, Access access, bool changes_state) {
    const std::string token = CookieValue(req, kCookie);
    if (token.empty()) throw ApiError(401, "not logged in");
    const catalogue::SessionLookup l = catalogue_->LookupLoginSession(token);
    if (l.status == catalogue::LookupStatus::kExpired) throw ApiError(401, "session expired: log in again");
    if (l.status != catalogue::LookupStatus::kOk) throw ApiError(401, "not logged in");
    catalogue::LoginSession session = l.session;
    session.token = token;
    if (changes_state && !SameSecret(req.get_header_value("X-CSRF-Token"), l.session.csrf_token))
      throw ApiError(403, "missing or wrong X-CSRF-Token header");
    const Account& a = session.account;
    const bool allowed = access == kAnyone || (access == kTechnician && IsRole(a, {Role::kTechnician})) ||
                         (access == kSessionReader && IsRole(a, {Role::kTechnician, Role::kCurator})) ||
                         (access == kCurator && IsRole(a, {Role::kCurator})) ||
                         (access == kAdmin && a.role == Role::kAdmin);
    if (!allowed) throw ApiError(403, Concat("role ", catalogue::RoleName(a.role), " may not do this"));
    return session;
  };
  // What a state-changing request must send: a JSON object (which a cross-site form cannot
  // send), or, on the upload route only, multipart/form-data (CSRF then rests on the token header).
  enum Body { kJsonBody, kMultipartBody };
  auto check_content_type = [](const httplib::Request& req, Body body) {
    const std::string type = req.get_header_value("Content-Type");
    if (body == kMultipartBody && type.rfind("multipart/form-data", 0) != 0)
      throw ApiError(415, "Content-Type must be multipart/form-data (the file as a part named 'mesh')");
    if (body == kJsonBody && type.rfind("application/json", 0) != 0) throw ApiError(415, "Content-Type must be application/json");
  };
  // Before httplib reads a body: anything but the upload route gets 413 above max_body_bytes, and
  // the upload route only reads its (large) body for a curator with the CSRF token.
  http.set_pre_routing_handler([this, authenticate, check_content_type](const httplib::Request& req, httplib::Response& res) {
    try {
      const std::string length = req.get_header_value("Content-Length");
      const bool upload = req.method == "POST" && std::regex_match(req.path, kUploadRoute);
      if (upload) {
        authenticate(req, kCurator, true);
        check_content_type(req, kMultipartBody);
      } else if (!length.empty()) {
        if (length.find_first_not_of("0123456789") != std::string::npos) throw ApiError(400, "bad Content-Length header");
        if (length.size() > 18 || std::stoull(length) > options_.max_body_bytes)
          throw ApiError(413, Concat("request body too large: the limit is ", SizeText(options_.max_body_bytes)));
      }
      return httplib::Server::HandlerResponse::Unhandled;
    } catch (const ApiError& e) {
      SendError(res, e.status, e.what());
    } catch (const std::exception& e) {
      std::cerr << "handstation serve: internal error before routing " << req.method << " " << req.path << ": " << e.what() << "\n";
      SendError(res, 500, "internal error (logged on the station)");
    }
    return httplib::Server::HandlerResponse::Handled;
  });
  // Wraps a handler: authentication, role, CSRF, the body, and every error to a status.
  auto wrap = [this, authenticate, check_content_type](Access access, bool changes_state, std::function<json(Request&)> fn,
                                                        Body body_kind = kJsonBody) {
    return [this, authenticate, check_content_type, access, changes_state, fn, body_kind](const httplib::Request& req,
                                                                                          httplib::Response& res) {
      try {
        Request r{req, res, {}, json::object()};
        if (access != kPublic) r.session = authenticate(req, access, changes_state);
        if (changes_state && body_kind == kMultipartBody) {
          check_content_type(req, kMultipartBody);
        } else if (changes_state) {
          check_content_type(req, kJsonBody);
          if (req.body.size() > options_.max_body_bytes)  // a chunked body has no Content-Length to refuse it by earlier
            throw ApiError(413, Concat("request body too large: the limit is ", SizeText(options_.max_body_bytes)));
          if (!req.body.empty()) {
            try {
              r.body = json::parse(req.body);
            } catch (const json::parse_error& e) {
              throw ApiError(400, Concat("malformed JSON body: ", e.what()));
            }
            if (!r.body.is_object()) throw ApiError(400, "JSON body must be an object");
          }
        }
        const json out = fn(r);
        if (res.body.empty()) SendJson(res, res.status == -1 || res.status == 0 ? 200 : res.status, out);
      } catch (const ApiError& e) {
        SendError(res, e.status, e.what());
      } catch (const InputError& e) {
        SendError(res, 400, e.what());
      } catch (const json::exception& e) {
        SendError(res, 400, Concat("bad JSON field: ", e.what()));
      } catch (const std::exception& e) {
        std::cerr << "handstation serve: internal error on " << req.method << " " << req.path << ": " << e.what() << "\n";
        SendError(res, 500, "internal error (logged on the station)");
      } catch (...) {
        SendError(res, 500, "internal error");
      }
    };
  };

  // The scan session of the path's first id, when the caller may read it (technicians
  // their own, curators and admins all); 404 otherwise.
  auto readable_session = [this](Request& r) {
    const auto s = catalogue_->FindScanSession(PathId(r.http));
    if (!s || (r.who().role == Role::kTechnician && s->technician != r.who().username))
      throw ApiError(404, "no such session");
    return s;
  };
  // 429 with Retry-After while failed logins for `user` from this address must wait; else the
  // attempt is counted as a failure until LoginThrottle::Succeeded takes it back.
  auto refuse_throttled_login = [this](Request& r, const std::string& user) {
    if (const auto wait = login_throttle_->Attempt(user, r.http.remote_addr)) {
      r.res.set_header("Retry-After", std::to_string(wait->count()));
      throw ApiError(429, Concat("too many failed logins: try again in ", wait->count(), " s"));
    }
  };

  // ---- accounts and login
  // Over TLS the cookie is Secure: the browser never sends it in clear.
  const std::string cookie_attributes = Concat("; Path=/; HttpOnly; SameSite=Strict", Tls() ? "; Secure" : "");
  http.Post("/api/login", wrap(kPublic, true, [this, refuse_throttled_login, cookie_attributes](Request& r) {
    const std::string user = RequireString(r.body, "username", 64);
    const std::string pass = RequireString(r.body, "password", 1024);
    refuse_throttled_login(r, user);
    const std::optional<Account> a = catalogue_->Authenticate(user, pass);
    if (!a) throw ApiError(401, "wrong username or password");  // counted already
    login_throttle_->Succeeded(user, r.http.remote_addr);
    if (a->disabled) throw ApiError(403, "this account is disabled: ask a station administrator");
    const catalogue::LoginSession s = catalogue_->CreateLoginSession(*a, options_.session_ttl);
    r.res.set_header("Set-Cookie", Concat(kCookie, "=", s.token, cookie_attributes, "; Max-Age=",
                                          options_.session_ttl.count()));
    return json{{"username", a->username}, {"role", catalogue::RoleName(a->role)}, {"csrf_token", s.csrf_token},
                {"expires_unix", s.expires_unix}};
  }));
  http.Post("/api/logout", wrap(kAnyone, true, [this, cookie_attributes](Request& r) {
    catalogue_->DeleteLoginSession(r.session.token);
    r.res.set_header("Set-Cookie", Concat(kCookie, "=", cookie_attributes, "; Max-Age=0"));
    return json{{"ok", true}};
  }));
  http.Get("/api/me", wrap(kAnyone, false, [](Request& r) {
    return json{{"username", r.who().username}, {"role", catalogue::RoleName(r.who().role)},
                {"csrf_token", r.session.csrf_token}, {"expires_unix", r.session.expires_unix}};
  }));
  http.Post("/api/me/password", wrap(kAnyone, true, [this, refuse_throttled_login](Request& r) {
    const std::string current = RequireString(r.body, "current_password", 1024);
    const std::string next = RequireString(r.body, "new_password", 1024);
    const std::string& user = r.who().username;
    refuse_throttled_login(r, user);
    if (!catalogue_->Authenticate(user, current)) throw ApiError(403, "the current password is wrong");  // counted already
    login_throttle_->Succeeded(user, r.http.remote_addr);
    if (next == current) throw ApiError(400, "new_password: the same as the current one");
    try {
      catalogue_->ChangePassword(r.who(), next, r.session.token);
    } catch (const InputError& e) {
      throw ApiError(400, Concat("new_password: ", e.what()));
    }
    return json{{"ok", true}};
  }));
  http.Get("/api/accounts", wrap(kAdmin, false, [this](Request&) {
    json out = json::array();
    for (const auto& a : catalogue_->ListAccounts())
      out.push_back({{"id", a.id}, {"username", a.username}, {"role", catalogue::RoleName(a.role)}, {"disabled", a.disabled}});
    return out;
  }));
  http.Post(R"(/api/accounts/(\d+)/disabled)", wrap(kAdmin, true, [this](Request& r) {
    const int64_t id = PathId(r.http);
    if (!r.body.contains("disabled") || !r.body["disabled"].is_boolean()) throw ApiError(400, "disabled: expected true or false");
    const bool disabled = r.body["disabled"].get<bool>();
    if (disabled && id == r.who().id) throw ApiError(409, "an administrator cannot disable their own account");
    const auto a = catalogue_->SetAccountDisabled(id, disabled, r.who());
    if (!a) throw ApiError(404, "no such account");
    return json{{"id", a->id}, {"username", a->username}, {"role", catalogue::RoleName(a->role)}, {"disabled", a->disabled}};
  }));
  http.Post("/api/accounts", wrap(kAdmin, true, [this](Request& r) {
    const Account a = catalogue_->CreateAccount(RequireString(r.body, "username", 64),
                                                RequireString(r.body, "password", 1024),
                                                catalogue::ParseRole(RequireString(r.body, "role", 20)));
    catalogue_->Audit(r.who(), "account.create_by", 0, a.username);
    return json{{"id", a.id}, {"username", a.username}, {"role", catalogue::RoleName(a.role)}};
  }));

  // ---- technician: scan sessions
  http.Post("/api/sessions", wrap(kTechnician, true, [this](Request& r) {
    const std::string pseudonym = RequireString(r.body, "pseudonym", 64);
    const catalogue::Consent consent = catalogue::ParseConsent(OptionalString(r.body, "consent", "pending", 20));
    const catalogue::Subject subject = catalogue_->GetOrCreateSubject(pseudonym, consent, r.who());
    if (subject.consent == catalogue::Consent::kWithdrawn)
      throw ApiError(409, Concat("subject ", pseudonym, " has withdrawn consent: no new scans"));
    const catalogue::ScanSession session = catalogue_->StartScanSession(subject.id, r.who());
    const catalogue::Job job = catalogue_->CreateJob("capture", {{"session_id", session.id}, {"pseudonym", session.pseudonym}},
                                                     r.who(), session.id);
    catalogue_->SetStageState(session.id, "capture", "queued");
    SubmitJob(job.id);
    r.res.status = 201;
    return json{{"session", ToJson(*catalogue_->FindScanSession(session.id))}, {"job", ToJson(*catalogue_->FindJob(job.id))}};
  }));
  http.Get("/api/sessions", wrap(kSessionReader, false, [this](Request& r) {
    const bool all = r.who().role != Role::kTechnician;
    json out = json::array();
    for (const auto& s : catalogue_->ListScanSessions(all ? 0 : r.who().id)) out.push_back(WithFiles(s));
    catalogue_->Audit(r.who(), "view.sessions", 0, Concat(out.size(), " sessions"));
    return out;
  }));
  http.Get(R"(/api/sessions/(\d+))", wrap(kSessionReader, false, [this, readable_session](Request& r) {
    const auto s = readable_session(r);
    catalogue_->Audit(r.who(), "view.session", s->subject_id, Concat("session ", s->id));
    return WithFiles(*s);
  }));

  // What the session's export holds (the clinic's and the splint designer's files).
  http.Get(R"(/api/sessions/(\d+)/files)", wrap(kSessionReader, false, [this, readable_session](Request& r) {
    const auto s = readable_session(r);
    const fs::path folder = options_.data_dir / SessionFolder(s->id) / "export";
    static const std::regex kServedName("[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}");
    json files = json::array();
    std::error_code ec;
    if (fs::is_directory(folder, ec)) {
      std::vector<fs::directory_entry> entries{fs::directory_iterator(folder), fs::directory_iterator()};
      std::sort(entries.begin(), entries.end());
      for (const auto& e : entries) {
        const std::string name = e.path().filename().string();
        if (!e.is_regular_file() || !std::regex_match(name, kServedName) || name.find("..") != std::string::npos) continue;
        files.push_back({{"name", name}, {"bytes", static_cast<std::uint64_t>(e.file_size())}});
      }
    }
    catalogue_->Audit(r.who(), "view.session_files", s->subject_id, Concat("session ", s->id, ": ", files.size(), " files"));
    return json{{"session_id", s->id}, {"files", files}};
  }));
  // A session's exports (report, pictures, meshes): one file name, no folders.
  // ?faces=N on a mesh file: the same mesh decimated to about N triangles (cached, see DecimatedExport).
  http.Get(R"(/api/sessions/(\d+)/files/([A-Za-z0-9_][A-Za-z0-9_.-]{0,127}))", wrap(kSessionReader, false, [this, readable_session](Request& r) {
    const auto s = readable_session(r);
    const std::string name = r.http.matches[2];
    fs::path file = options_.data_dir / SessionFolder(s->id) / "export" / name;
    if (name.find("..") != std::string::npos || !fs::is_regular_file(file)) throw ApiError(404, "no such file");
    const std::string decimated = DecimateOnRequest(r, s->id, name, &file);
    catalogue_->Audit(r.who(), "view.session_file", s->subject_id, Concat("session ", s->id, ": ", name, decimated));
    r.res.status = 200;
    // An exported document (the report) runs no script at all and loads nothing but its own
    // pictures; its inline style sheet is allowed, as it is part of the document.
    r.res.set_header("Content-Security-Policy", kExportedDocumentCsp);
    r.res.set_content(ReadTextFile(file), MimeType(file));
    return nullptr;
  }));

  // The quality gate's verdict of a session, with the cameras that failed it.
  http.Get(R"(/api/sessions/(\d+)/quality)", wrap(kSessionReader, false, [this, readable_session](Request& r) {
    const auto s = readable_session(r);
    const fs::path folder = options_.data_dir / SessionFolder(s->id);
    const std::optional<QualityFiles> q = FindQuality(folder);
    if (!q) return json{{"available", false}, {"message", "no quality verdict yet"}};
    json report;
    try {
      report = ReadJson(q->report);
    } catch (const std::exception& e) {
      std::cerr << "handstation serve: session " << s->id << ": " << e.what() << "\n";
      throw ApiError(500, "the session's quality report cannot be read (logged on the station)");
    }
    json failed = json::array();
    const bool images = SessionSetDir(folder).has_value();
    for (const json& c : report.value("cameras", json::array())) {
      if (c.value("problems", json::array()).empty()) continue;
      json f = c;
      f["image"] = images ? json(Concat("/api/sessions/", s->id, "/images/", c.value("id", ""), ".jpg")) : json();
      failed.push_back(f);
    }
    for (const json& id : report.value("missing", json::array()))
      failed.push_back({{"id", id}, {"problems", {"no image (camera missing)"}}, {"image", nullptr}});
    catalogue_->Audit(r.who(), "view.session_quality", s->subject_id, Concat("session ", s->id));
    return json{{"available", true}, {"source", q->source}, {"verdict", report.value("verdict", "unknown")},
                {"reasons", report.value("reasons", json::array())}, {"sync_skew_ms", report.value("sync_skew_ms", 0.0)},
                {"cameras_checked", report.value("cameras", json::array()).size()}, {"failed", failed}};
  }));
  // One camera's image of a session's capture set (a thumbnail), found through the
  // set's metadata.json and confined to the session folder.
  http.Get(R"(/api/sessions/(\d+)/images/([A-Za-z0-9_-]{1,64})\.jpg)", wrap(kSessionReader, false, [this, readable_session](Request& r) {
    const auto s = readable_session(r);
    const std::string camera = r.http.matches[2];
    const fs::path folder = options_.data_dir / SessionFolder(s->id);
    const std::optional<fs::path> set = SessionSetDir(folder);
    if (!set) throw ApiError(404, Concat("session ", s->id, " has no captured images"));
    std::string file;
    for (const json& c : ReadJson(*set / "metadata.json").value("cameras", json::array()))
      if (c.value("id", "") == camera) file = c.value("file", "");
    if (file.empty()) throw ApiError(404, Concat("no image of camera ", camera, " in session ", s->id));
    if (file.find('/') != std::string::npos) throw ApiError(400, "path outside the session folder");
    std::error_code ec;
    const fs::path root = fs::canonical(folder, ec);
    if (ec) throw ApiError(404, "no such session folder");
    const fs::path rel = fs::relative(*set / file, folder, ec);
    const fs::path image = FileInside(root, rel.generic_string(), "session folder");
    catalogue_->Audit(r.who(), "view.session_image", s->subject_id, Concat("session ", s->id, ": ", camera));
    r.res.status = 200;
    if (stages_.thumbnail)
      r.res.set_content(stages_.thumbnail(image, 320), "image/jpeg");
    else
      r.res.set_content(ReadTextFile(image), MimeType(image));
    return nullptr;
  }));

  // ---- the registration gate: the self-check's verdict, the view, the acceptance
  // The job that runs a session's chain: a capture (the whole chain with a model), or an
  // imported scan's registration.
  auto chain_job = [this](int64_t session_id) {
    const std::optional<catalogue::Job> capture = catalogue_->LatestJobOfSession(session_id, "capture");
    return capture ? capture : catalogue_->LatestJobOfSession(session_id, "register");
  };
  auto registration_of = [this](const catalogue::ScanSession& s) {
    try {
      return FindRegistration(options_.data_dir / SessionFolder(s.id));
    } catch (const std::exception& e) {
      std::cerr << "handstation serve: session " << s.id << ": " << e.what() << "\n";
      throw ApiError(500, "the session's registration report cannot be read (logged on the station)");
    }
  };
  http.Get(R"(/api/sessions/(\d+)/registration)", wrap(kSessionReader, false, [this, readable_session, chain_job,
                                                                               registration_of](Request& r) {
    const auto s = readable_session(r);
    const std::optional<json> registration = registration_of(*s);
    if (!registration) return json{{"available", false}, {"message", "no registration yet"}};
    json out = *registration;
    const std::optional<catalogue::Job> job = chain_job(s->id);
    out["available"] = true;
    out["job"] = job ? json{{"id", job->id}, {"kind", job->kind}, {"state", job->state}} : json();
    out["can_accept"] = out["stopped"].get<bool>() && job && job->state == "failed" && AcceptRefusal(r.who(), *job).empty() &&
                        static_cast<bool>(stages_.accept_registration);
    const std::string base = Concat("/api/sessions/", s->id, "/registration/");
    out["meshes"] = {{"template", base + "template.ply"}, {"scan", base + "scan.ply"}};
    json parts = json::array();
    for (int label = 0; label < kNumPartLabels; ++label) {
      const Rgb& c = kPartColours[label];
      if (label == 0 || label % 3 == 1)  // the palm and each digit's proximal segment
        parts.push_back({{"name", kPartGroups[PartGroupOfLabel(label)]}, {"rgb", {c[0], c[1], c[2]}}});
    }
    out["parts"] = parts;
    catalogue_->Audit(r.who(), "view.session_registration", s->subject_id, Concat("session ", s->id));
    return out;
  }));
  // The view's meshes: the registered template coloured by part, and the scan it was registered
  // to; ?faces=N: decimated and cached as the exports are.
  http.Get(R"(/api/sessions/(\d+)/registration/(template|scan)\.ply)", wrap(kSessionReader, false, [this, readable_session](Request& r) {
    const auto s = readable_session(r);
    const std::string which = r.http.matches[2];
    const fs::path folder = options_.data_dir / SessionFolder(s->id);
    const std::string name = Concat("registration_", which, ".ply");
    fs::path file = which == "template" ? folder / "register" / "registered.ply" : folder / "reconstruct" / "scan.ply";
    if (!fs::is_regular_file(file))
      throw ApiError(404, Concat("session ", s->id, " has no ", which == "template" ? "registration" : "scan mesh", " yet"));
    if (which == "template") {
      std::lock_guard lock(decimate_mutex_);  // the cache folder is written by one request at a time
      try {
        file = PartColouredCached(file, name, ViewerCacheFolder(options_.data_dir, s->id));
      } catch (const InputError& e) {
        std::cerr << "handstation serve: session " << s->id << ": " << e.what() << "\n";
        throw ApiError(500, "register/registered.ply cannot be read as a part-labelled mesh (logged on the station)");
      }
    }
    const std::string decimated = DecimateOnRequest(r, s->id, name, &file);
    catalogue_->Audit(r.who(), "view.session_registration", s->subject_id, Concat("session ", s->id, ": ", which, ".ply", decimated));
    r.res.status = 200;
    r.res.set_content(ReadTextFile(file), MimeType(file));
    return nullptr;
  }));
  // Accepts a registration that stopped the chain at the gate, in the user's name, and resumes the
  // chain's job from the posture correction.
  http.Post(R"(/api/sessions/(\d+)/registration/accept)", wrap(kSessionReader, true, [this, readable_session, chain_job,
                                                                                     registration_of](Request& r) {
    const auto s = readable_session(r);
    const std::optional<catalogue::Job> job = chain_job(s->id);
    if (!job) throw ApiError(409, Concat("session ", s->id, " has no scan chain job: nothing to accept"));
    if (const std::string why = AcceptRefusal(r.who(), *job); !why.empty()) throw ApiError(403, why);
    if (!stages_.accept_registration)
      throw ApiError(409, "this station runs no scan chain (started without --model): no registration to accept");
    const std::optional<json> registration = registration_of(*s);
    if (!registration) throw ApiError(409, Concat("session ", s->id, " has no registration yet: nothing to accept"));
    const std::string verdict = (*registration)["verdict"];
    if (verdict == "ok")
      throw ApiError(409, Concat("session ", s->id, ": the registration's self-check says ok: nothing to accept"));
    if (const json& a = (*registration)["accepted"]; !a.is_null())
      throw ApiError(409, Concat("session ", s->id, ": the registration was accepted already (by ", a.value("by", "?"), ")"));
    if (!(*registration)["stopped"].get<bool>())
      throw ApiError(409, Concat("session ", s->id, " is not stopped at the registration gate (its correct stage is ",
                                 (*registration)["correct"].get<std::string>(), ")"));
    if (job->state != "failed")
      throw ApiError(409, Concat("session ", s->id, ": its job ", job->id, " is ", job->state, ", not stopped at the registration gate"));
    // failed -> queued first: a resume asked meanwhile is refused instead of running the chain twice.
    catalogue_->RequeueJob(job->id, {{"rerun_from", nullptr}});
    try {
      stages_.accept_registration(options_.data_dir / SessionFolder(s->id), r.who().username);
    } catch (...) {
      catalogue_->UpdateJob(job->id, "failed", 0, job->message);
      throw;
    }
    catalogue_->Audit(r.who(), "scan.registration_accept", s->subject_id,
                      Concat("session ", s->id, ": self-check verdict ", verdict, " accepted; job ", job->id, " resumed"));
    if (!JobStage(job->kind).empty()) catalogue_->SetStageState(s->id, JobStage(job->kind), "queued");
    SubmitJob(job->id);  // a full queue: 503, the job interrupted (resumable), the acceptance stands
    return json{{"registration", *registration_of(*s)}, {"job", ToJson(*catalogue_->FindJob(job->id))}};
  }));

  // ---- technician: live preview of the rig
  http.Get("/api/preview", wrap(kTechnician, false, [this](Request&) {
    if (!stages_.preview.grab) return json{{"available", false}, {"message", "this station has no rig preview (started without --rig)"}};
    bool paused = false;
    const auto p = Preview(paused);
    json out = p->info;
    out["available"] = true;
    out["paused"] = paused;
    out["frame"] = p->frame;
    out["age_ms"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - p->at).count();
    out["interval_ms"] = options_.preview_interval.count();
    out["image"] = Concat("/api/preview/mosaic.jpg?frame=", p->frame);
    out["image_small"] = Concat("/api/preview/mosaic.jpg?size=small&frame=", p->frame);
    out["bytes"] = p->jpeg.size();
    out["bytes_small"] = p->jpeg_small.empty() ? p->jpeg.size() : p->jpeg_small.size();
    return out;
  }));
  http.Get("/api/preview/mosaic.jpg", wrap(kTechnician, false, [this](Request& r) {
    bool paused = false;
    const auto p = Preview(paused);
    r.res.status = 200;
    r.res.set_header("X-Preview-Frame", std::to_string(p->frame));
    r.res.set_header("X-Preview-Paused", paused ? "1" : "0");
    const std::string size = r.http.has_param("size") ? r.http.get_param_value("size") : "full";
    if (size != "full" && size != "small") throw ApiError(400, Concat("size must be full or small (got '", size, "')"));
    r.res.set_content(size == "small" && !p->jpeg_small.empty() ? p->jpeg_small : p->jpeg, "image/jpeg");
    return nullptr;
  }));

  // ---- jobs
  http.Get("/api/jobs", wrap(kAnyone, false, [this](Request& r) {
    const bool all = r.who().role != Role::kTechnician;
    json out = json::array();
    for (const auto& j : catalogue_->ListJobs(all ? 0 : r.who().id, 50)) out.push_back(ToJson(j));
    return json{{"jobs", out}, {"queue", {{"waiting", queue_->NumWaiting()}, {"running", queue_->NumRunning()},
                                          {"workers", options_.jobs.num_workers}, {"capacity", options_.jobs.capacity}}}};
  }));
  http.Get(R"(/api/jobs/(\d+))", wrap(kAnyone, false, [this](Request& r) {
    const auto j = catalogue_->FindJob(PathId(r.http));
    if (!j || (r.who().role == Role::kTechnician && j->owner_id != r.who().id)) throw ApiError(404, "no such job");
    return ToJson(*j);
  }));
  http.Post(R"(/api/jobs/(\d+)/resume)", wrap(kAnyone, true, [this](Request& r) {
    const int64_t id = PathId(r.http);
    const auto j = catalogue_->FindJob(id);
    if (!j || (r.who().role == Role::kTechnician && j->owner_id != r.who().id)) throw ApiError(404, "no such job");
    if (j->kind == "rebuild" && !IsRole(r.who(), {Role::kCurator})) throw ApiError(403, "only a curator resumes a rebuild");
    // A scan job may start again from an earlier stage (a retake: "capture"); the stage checks the name.
    json patch = {{"rerun_from", nullptr}};
    if (r.body.contains("rerun_from")) {
      static const std::regex kStage("[a-z_]{1,32}");
      if (j->kind != "capture") throw ApiError(400, "rerun_from: only a scan job has stages to re-run");
      if (!r.body["rerun_from"].is_string() || !std::regex_match(r.body["rerun_from"].get<std::string>(), kStage))
        throw ApiError(400, "rerun_from: expected a stage name such as \"capture\"");
      patch["rerun_from"] = r.body["rerun_from"];
    }
    catalogue_->RequeueJob(id, patch);
    if (j->session_id > 0 && !JobStage(j->kind).empty()) catalogue_->SetStageState(j->session_id, JobStage(j->kind), "queued");
    SubmitJob(id);
    catalogue_->Audit(r.who(), "job.resume", 0,
                      Concat("job ", id, " (", j->kind, ")", patch["rerun_from"].is_string()
                                                                 ? Concat(" from ", patch["rerun_from"].get<std::string>())
                                                                 : ""));
    return ToJson(*catalogue_->FindJob(id));
  }));

  // ---- curator: subjects, scans, models
  http.Get("/api/subjects", wrap(kCurator, false, [this](Request& r) {
    json out = json::array();
    for (const auto& s : catalogue_->ListSubjects()) out.push_back(ToJson(s));
    catalogue_->Audit(r.who(), "view.subjects", 0, Concat(out.size(), " subjects"));
    return out;
  }));
  http.Get(R"(/api/subjects/(\d+))", wrap(kCurator, false, [this](Request& r) {
    const auto s = catalogue_->FindSubject(PathId(r.http));
    if (!s) throw ApiError(404, "no such subject");
    json history = json::array();
    for (const auto& h : catalogue_->ConsentHistory(s->id))
      history.push_back({{"consent", catalogue::ConsentName(h.consent)}, {"actor", h.actor}, {"note", h.note}, {"at_utc", h.at_utc}});
    catalogue_->Audit(r.who(), "view.subject", s->id, "");
    json out = ToJson(*s);
    out["consent_history"] = history;
    return out;
  }));
  http.Post(R"(/api/subjects/(\d+)/consent)", wrap(kCurator, true, [this](Request& r) {
    const int64_t id = PathId(r.http);
    if (!catalogue_->FindSubject(id)) throw ApiError(404, "no such subject");
    catalogue_->SetConsent(id, catalogue::ParseConsent(RequireString(r.body, "consent", 20)),
                           OptionalString(r.body, "note", "", 1000), r.who());
    return ToJson(*catalogue_->FindSubject(id));
  }));
  // A curator imports an external scan mesh (PLY, OBJ or STL) for a subject: one multipart part
  // named "mesh", at most max_upload_bytes, parsed in full before anything is written.
  http.Post(R"(/api/subjects/(\d+)/scans)", wrap(kCurator, true, [this](Request& r) {
    const auto subject = catalogue_->FindSubject(PathId(r.http));
    if (!subject) throw ApiError(404, "no such subject");
    if (subject->consent == catalogue::Consent::kWithdrawn)
      throw ApiError(409, Concat("subject ", subject->pseudonym, " has withdrawn consent: no new scans"));
    for (const auto& part : r.http.files)
      if (part.first != "mesh" && part.first != "units")
        throw ApiError(400, Concat("unexpected part '", part.first.substr(0, 64),
                                   "': send the file as the one part named 'mesh' (and its unit as 'units')"));
    if (r.http.files.count("mesh") != 1) throw ApiError(400, "mesh: expected one file part named 'mesh'");
    if (r.http.files.count("units") > 1) throw ApiError(400, "units: given more than once");
    const std::string units = r.http.files.count("units") ? r.http.files.find("units")->second.content : "mm";
    const double scale_to_mm = ImportScaleToMm(units);  // 400 naming the field and the units allowed
    const httplib::MultipartFormData& file = r.http.files.find("mesh")->second;
    const MeshSummary mesh = CheckMeshUpload(file.content, UploadExtension(file.filename), "mesh");
    const catalogue::Scan scan = StoreImport(subject->id, file.content, mesh, units, r.who());
    // The rest of the chain (registration to the template) as a job; a full queue leaves it
    // interrupted, to be resumed, and the import stands.
    std::optional<catalogue::Job> job;
    if (stages_.register_import) {
      job = catalogue_->CreateJob("register",
                                  {{"session_id", scan.session_id}, {"scan_id", scan.id}, {"pseudonym", scan.pseudonym},
                                   {"mesh", Concat(scan.path, "/scan.", mesh.format)}, {"units", units},
                                   {"scale_to_mm", scale_to_mm}},
                                  r.who(), scan.session_id);
      catalogue_->SetStageState(scan.session_id, "register", "queued");
      try {
        SubmitJob(job->id);
      } catch (const ApiError&) {
      }
      job = catalogue_->FindJob(job->id);
    }
    r.res.status = 201;
    json scan_json = ToJson(scan);
    scan_json["registration"] = ImportRegistration(scan, job);
    return json{{"scan", scan_json}, {"job", job ? ToJson(*job) : json()},
                {"mesh", {{"format", mesh.format}, {"vertices", mesh.vertices}, {"faces", mesh.faces},
                          {"colors", mesh.colors}, {"bytes", file.content.size()}, {"units", units}}}};
  }, kMultipartBody));
  http.Get("/api/scans", wrap(kCurator, false, [this](Request& r) {
    json out = json::array();
    for (const auto& s : catalogue_->ListScans()) {
      json j = ToJson(s);
      j["registration"] = s.source == "import" ? ImportRegistration(s, catalogue_->LatestJobOfSession(s.session_id, "register"))
                                               : json();
      if (s.source == "import") j["registration"]["check"] = RegistrationSummary(options_.data_dir / SessionFolder(s.session_id));
      out.push_back(j);
    }
    catalogue_->Audit(r.who(), "view.scans", 0, Concat(out.size(), " scans"));
    return out;
  }));
  http.Post(R"(/api/scans/(\d+)/training)", wrap(kCurator, true, [this](Request& r) {
    const int64_t id = PathId(r.http);
    if (!catalogue_->FindScan(id)) throw ApiError(404, "no such scan");
    if (!r.body.contains("in") || !r.body["in"].is_boolean()) throw ApiError(400, "field 'in': expected true or false");
    catalogue_->SetInTrainingSet(id, r.body["in"].get<bool>(), r.who());
    return ToJson(*catalogue_->FindScan(id));
  }));
  http.Post(R"(/api/scans/(\d+)/retire)", wrap(kCurator, true, [this](Request& r) {
    const int64_t id = PathId(r.http);
    if (!catalogue_->FindScan(id)) throw ApiError(404, "no such scan");
    const std::vector<int> flagged = catalogue_->RetireScan(id, RequireString(r.body, "reason", 500), r.who());
    return json{{"scan", ToJson(*catalogue_->FindScan(id))}, {"models_flagged", flagged}};
  }));
  http.Get("/api/models", wrap(kCurator, false, [this](Request&) {
    json out = json::array();
    for (const auto& m : catalogue_->ListModels()) out.push_back(ToJson(m));
    return out;
  }));
  // A model version's files (model.hsm, evaluation.json, curves.csv, the three plots).
  http.Get(R"(/api/models/(\d+)/files/([A-Za-z0-9_][A-Za-z0-9_.-]{0,127}))", wrap(kCurator, false, [this](Request& r) {
    const int64_t version = PathId(r.http);
    const std::string name = r.http.matches[2];
    for (const auto& m : catalogue_->ListModels()) {
      if (m.version != version) continue;
      const fs::path file = options_.data_dir / m.path / name;
      if (name.find("..") != std::string::npos || !fs::is_regular_file(file)) throw ApiError(404, "no such file");
      catalogue_->Audit(r.who(), "view.model_file", 0, Concat("model v", version, ": ", name));
      r.res.status = 200;
      r.res.set_content(ReadTextFile(file), MimeType(file));
      return nullptr;
    }
    throw ApiError(404, "no such model");
  }));
  // Two model versions' evaluation curves (from each version's evaluation.json): ?a=1&b=2.
  http.Get("/api/models/compare", wrap(kCurator, false, [this](Request& r) {
    auto version = [&](const char* key) {
      if (!r.http.has_param(key)) throw ApiError(400, Concat("query parameter '", key, "': missing (e.g. ?a=1&b=2)"));
      const std::string v = r.http.get_param_value(key);
      if (v.empty() || v.size() > 9 || !std::all_of(v.begin(), v.end(), ::isdigit))
        throw ApiError(400, Concat("query parameter '", key, "': expected a model version number"));
      return std::stoll(v);
    };
    const int64_t a = version("a"), b = version("b");
    if (a == b) throw ApiError(400, "choose two different model versions");
    const auto models = catalogue_->ListModels();
    auto curves = [&](int64_t v) {
      const auto m = std::find_if(models.begin(), models.end(), [v](const catalogue::Model& x) { return x.version == v; });
      if (m == models.end()) throw ApiError(404, Concat("no model v", v));
      const fs::path file = options_.data_dir / m->path / "evaluation.json";
      if (!fs::is_regular_file(file)) throw ApiError(404, Concat("model v", v, " has no evaluation.json"));
      const json e = ReadJson(file);
      const json methods = e.value("methods", json::array());
      if (methods.empty()) throw ApiError(404, Concat("model v", v, ": evaluation.json lists no method"));
      const json& method = methods.at(0);
      json out = {{"version", v}, {"status", m->status}, {"num_shapes", e.value("num_shapes", 0)},
                  {"method", method.value("name", "")}, {"num_scans", m->scan_ids.size()}};
      for (const char* k : {"compactness", "generalization_mean_mm", "generalization_sd_mm", "specificity_mean_mm",
                            "specificity_sd_mm"})
        out[k] = method.value(k, json::array());
      return out;
    };
    json out = {{"a", curves(a)}, {"b", curves(b)}};
    catalogue_->Audit(r.who(), "view.model_compare", 0, Concat("v", a, " vs v", b));
    return out;
  }));
  http.Post("/api/models/rebuild", wrap(kCurator, true, [this](Request& r) {
    if (catalogue_->TrainingSet().empty()) throw ApiError(409, "the training set is empty: add consented scans first");
    const catalogue::Job job = catalogue_->CreateJob("rebuild", json::object(), r.who(), 0);
    SubmitJob(job.id);
    catalogue_->Audit(r.who(), "model.rebuild", 0, Concat("job ", job.id));
    r.res.status = 202;
    return ToJson(*catalogue_->FindJob(job.id));
  }));
  http.Post("/api/export", wrap(kCurator, true, [this](Request& r) {
    const std::string name = Concat("export_", catalogue::UtcNow().substr(0, 10), "_", catalogue::RandomHex(4));
    const catalogue::ExportResult e =
        catalogue_->ExportTrainingSet(options_.data_dir / "exports" / name, r.who());
    return json{{"folder", "exports/" + name}, {"num_exported", e.num_exported}, {"skipped", e.skipped}};
  }));
  http.Get("/api/audit", wrap(kAdmin, false, [this](Request&) {
    json out = json::array();
    for (const auto& a : catalogue_->ListAudit(200))
      out.push_back({{"id", a.id}, {"at_utc", a.at_utc}, {"actor", a.actor}, {"action", a.action},
                     {"subject_id", a.subject_id}, {"details", a.details}});
    return out;
  }));
  // The audit trail as CSV, oldest first: all of it, or what concerns one subject (a
  // patient asking who saw their data). The export is itself audited.
  http.Get("/api/audit.csv", wrap(kAdmin, false, [this](Request& r) {
    int64_t subject = 0;
    if (r.http.has_param("subject")) {
      const std::string v = r.http.get_param_value("subject");
      if (v.empty() || v.size() > 18 || v.find_first_not_of("0123456789") != std::string::npos)
        throw ApiError(400, "subject: expected a subject id");
      subject = std::stoll(v);
      if (!catalogue_->FindSubject(subject)) throw ApiError(404, "no such subject");
    }
    std::vector<catalogue::AuditEntry> entries = catalogue_->ListAudit(1000000, subject);
    std::reverse(entries.begin(), entries.end());
    const auto field = [](const std::string& v) {  // RFC 4180; a leading =, +, - or @ cannot start a spreadsheet formula
      std::string out = "\"";
      if (!v.empty() && std::string("=+-@").find(v[0]) != std::string::npos) out += '\'';
      for (char ch : v) out += ch == '"' ? std::string("\"\"") : std::string(1, ch);
      return out + "\"";
    };
    std::string csv = "id,at_utc,actor,action,subject_id,details\r\n";
    for (const auto& a : entries)
      csv += Concat(a.id, ",", field(a.at_utc), ",", field(a.actor), ",", field(a.action), ",",
                    a.subject_id ? std::to_string(a.subject_id) : "", ",", field(a.details), "\r\n");
    catalogue_->Audit(r.who(), "audit.export", subject, Concat(entries.size(), " entries"));
    r.res.status = 200;
    r.res.set_header("Content-Disposition", Concat("attachment; filename=\"audit", subject ? Concat("_subject", subject) : "",
                                                   "_", catalogue::UtcNow().substr(0, 10), ".csv\""));
    r.res.set_content(csv, "text/csv; charset=utf-8");
    return nullptr;
  }));
  http.Get("/api/health", wrap(kPublic, false, [this](Request&) {
    return json{{"ok", true}, {"schema_version", catalogue_->SchemaVersion()}, {"max_upload_bytes", options_.max_upload_bytes}};
  }));

  // ---- everything else: /api/ is JSON 404, other GETs are UI files
  http.Get(R"(/api/.*)", wrap(kPublic, false, [](Request&) -> json { throw ApiError(404, "no such route"); }));
  http.Post(R"(/api/.*)", [](const httplib::Request&, httplib::Response& res) { SendError(res, 404, "no such route"); });
  // three.js and its add-ons (npm, web/package.json), for the 3D viewer.
  http.Get(R"(/vendor/(.*))", wrap(kPublic, false, [this](Request& r) -> json {
    if (vendor_root_.empty())
      throw ApiError(404, "three.js is not installed on this station: build the web_vendor target (npm ci) or pass --vendor");
    const std::string rel = r.http.matches[1];
    if (rel.rfind("three/", 0) != 0) throw ApiError(404, "no such file");
    const fs::path full = FileInside(vendor_root_, rel, "vendor folder");
    r.res.status = 200;
    r.res.set_header("Cache-Control", "max-age=3600");
    r.res.set_content(ReadTextFile(full), MimeType(full));
    return nullptr;
  }));
  http.Get(R"(/.*)", wrap(kPublic, false, [this](Request& r) -> json {
    std::string rel = r.http.path;  // already percent-decoded by httplib
    if (rel.empty() || rel[0] != '/') throw ApiError(400, "bad path");
    rel.erase(0, 1);
    if (rel.empty()) rel = "index.html";
    const fs::path full = FileInside(ui_root_, rel, "UI folder");
    r.res.status = 200;
    r.res.set_content(ReadTextFile(full), MimeType(full));
    return nullptr;
  }));
}

}  // namespace hs::web
