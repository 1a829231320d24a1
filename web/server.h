#pragma once
// The station's web server (`handstation serve`): a JSON API under /api/ and the
// UI (static files from one folder). See docs/STATION_WEB.md for routes and the
// security model.
//
//   Server server(options, TestStages());
//   int port = server.Start();   // listens on a background thread
//   ...
//   server.Stop();
//
// Every handler is wrapped: errors become an HTTP status and {"error": "...",
// "status": N}; nothing escapes a request handler.
#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "catalogue/catalogue.h"
#include "core/file_lock.h"
#include "web/job_queue.h"
#include "web/login_throttle.h"
#include "web/mesh_files.h"

namespace httplib {
class Server;
}

namespace hs::web {

struct ServerOptions {
  std::filesystem::path data_dir;          // required: catalogue and every file the API can reach
  std::filesystem::path ui_dir;            // required: static files of the UI (index.html, ...)
  std::filesystem::path vendor_dir;        // optional: npm packages served under /vendor/ (three.js); empty or missing: 404 saying so
  std::string bind = "127.0.0.1";          // loopback by default; on a clinic network use TLS (below)
  int port = 0;                            // 0: an ephemeral port (tests)
  // Both or neither: PEM files of the server's certificate (chain) and its private key.
  // Given, the server speaks HTTPS only (TLS 1.2 or later), its cookies are Secure and it
  // sends Strict-Transport-Security; unreadable or mismatched files are an InputError.
  std::filesystem::path tls_certificate, tls_private_key;
  std::chrono::seconds session_ttl{8 * 3600};  // > 0: login session lifetime (one shift)
  size_t max_body_bytes = 64 * 1024;       // > 0: larger request bodies get 413
  size_t max_upload_bytes = 64 << 20;      // >= max_body_bytes: a curator's scan-mesh upload (POST /api/subjects/<id>/scans)
  int http_threads = 16;                   // >= 2: concurrent connections served
  std::chrono::milliseconds preview_interval{200};  // > 0: the rig preview is grabbed at most this often
  JobQueueOptions jobs;
  catalogue::CatalogueOptions catalogue;
  LoginThrottleOptions login_throttle;     // failed logins before a wait (per account, per address and account, per address)
  // One server per data folder: LockDataFolder before the catalogue is opened; while another
  // process holds it the constructor waits up to this long, then throws an InputError naming it.
  std::chrono::milliseconds data_lock_wait{0};
  std::shared_ptr<PidLockFile> data_lock;  // when the caller has taken it already (LockDataFolder)
  void Check() const;
};

// What a stage function gets: its job, its parameters, where to report progress.
struct StageContext {
  int64_t job_id = 0;
  nlohmann::json params;
  std::filesystem::path data_dir;
  std::function<void(double fraction, const std::string& message)> progress;
  // Capture jobs: the stage calls it (any number of times) once it no longer needs
  // the rig's cameras, so the live preview resumes before the rest of the chain ends.
  std::function<void()> cameras_done;
};

// A capture (later: the whole scan chain) for one scan session. Writes into
// data_dir/out_rel (a folder the stage creates; a leftover of an interrupted
// attempt may be there and must be replaced) and returns the paths relative to
// the data folder.
struct CaptureOutput {
  std::string path;       // folder of the scan files
  std::string mesh_path;  // template-topology mesh, empty until registration exists
  nlohmann::json report;
};
using CaptureStage = std::function<CaptureOutput(const StageContext&, const std::string& out_rel)>;

// The rest of the chain for a curator's imported scan mesh: registration to the template (and
// what follows it) of the mesh at data_dir/mesh_rel, written into data_dir/out_rel (the import's
// scan session folder; a leftover of an interrupted attempt may be there: resume or replace it).
// The mesh's coordinates times ctx.params["scale_to_mm"] (the upload's units; absent: 1) are mm.
// Returns the folder and the template-topology mesh relative to the data folder; throws (an
// InputError naming the cause) when the mesh cannot be registered (not a hand, wrong scale).
using ImportRegisterStage =
    std::function<CaptureOutput(const StageContext&, const std::string& mesh_rel, const std::string& out_rel)>;

// A model rebuild from the training set into out_dir (a fresh folder); returns
// the model's parameters/report (stored with the model version).
using RebuildStage = std::function<nlohmann::json(const StageContext&, const std::vector<catalogue::Scan>& scans,
                                                  const std::filesystem::path& out_dir)>;

// The technician's live preview of the rig: one mosaic JPEG of every camera.
// The server calls `grab` at most every ServerOptions::preview_interval (requests
// in between get the cached picture), never two at once, and never while a
// capture job runs: a capture first calls `release` (to free the cameras) and
// the preview stays paused until it ends.
struct PreviewImage {
  std::string jpeg;
  std::string jpeg_small;  // the same at half size, for a slow network (empty: the full one is served)
  nlohmann::json info;  // columns, rows, tile_width, tile_height, cameras [{id, ok, reason}], grab_ms
};
struct PreviewSource {
  std::function<PreviewImage()> grab;  // empty: this station has no rig to preview
  std::function<void()> release;       // may be empty
};

struct Stages {
  CaptureStage capture;
  RebuildStage rebuild;
  ImportRegisterStage register_import;  // may be empty: imported scans are then kept unregistered
  PreviewSource preview;
  // Records that `by` (a user name) has looked at a scan session's registration and accepts it
  // although its self-check did not say ok (station/scan_session.h, AcceptRegistration), so
  // that the resumed chain goes past the registration gate. session_folder: data_dir /
  // captures/session_<id>. May be empty: this station runs no scan chain (nothing to accept).
  std::function<void(const std::filesystem::path& session_folder, const std::string& by)> accept_registration;
  // A small JPEG of one capture-set image (at most max_px wide and high); empty:
  // the image file is served as it is.
  std::function<std::string(const std::filesystem::path& image, int max_px)> thumbnail;
};

// Stand-ins that need no rig and no model code: the capture writes a small
// capture.json and a one-triangle mesh.obj in `steps` steps of `step` each; the
// rebuild writes model.json listing the opaque scan ids; the import registration
// copies the mesh as registered.<ext> after refusing, like the real one, a mesh whose
// bounding-box diagonal is outside 80 to 700 mm (not a hand in millimetres). For
// tests and for running the UI without the chain.
Stages TestStages(std::chrono::milliseconds step = std::chrono::milliseconds(100), int steps = 5);

// <data>/serve.lock (flock; the holder's pid in it), for one server per data folder: InputError
// naming the data folder and the holder's pid when another process holds it after `wait`.
std::shared_ptr<PidLockFile> LockDataFolder(const std::filesystem::path& data_dir, std::chrono::milliseconds wait);

class Server {
 public:
  // Takes the data folder's lock (ServerOptions::data_lock_wait), then opens the catalogue and
  // marks work left running by a previous process as interrupted. InputError for a bad data or
  // UI folder, or a data folder another server holds.
  Server(ServerOptions options, Stages stages);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  int Start();  // binds and listens on a background thread; returns the port; InputError if it cannot bind
  bool Tls() const { return !options_.tls_certificate.empty(); }
  void Stop();  // stops listening, lets running jobs finish, then releases the data folder (serve.lock)
  void WaitForJobs();

  catalogue::Catalogue& catalogue() { return *catalogue_; }
  const catalogue::RecoveryReport& recovery() const { return recovery_; }

 private:
  struct Request;
  void Routes();
  void SubmitJob(int64_t job_id);  // throws 503 when the queue is full
  // Writes an uploaded mesh (already parsed) and its import.json into imports/import_<random>/
  // (built in a .partial folder, then renamed) and records it; removes what it wrote on failure.
  // units: the unit of its coordinates (mm, cm or m: checked already), kept in import.json.
  catalogue::Scan StoreImport(int64_t subject_id, const std::string& bytes, const MeshSummary& mesh,
                              const std::string& units, const catalogue::Account& curator);
  void RunJob(int64_t job_id);
  // The session as JSON with "report" (export/report.html exists), "deviation"
  // (export/deviation.ply exists), "quality" (the quality gate's verdict or null) and
  // "registration" (the registration self-check's verdict and gate, or null).
  nlohmann::json WithFiles(const catalogue::ScanSession& s) const;

  // A session's exported mesh decimated to at most `faces` triangles, cached in
  // <data>/cache/session_<id>/ (web/mesh_files.h); 500 when the export is not a readable mesh.
  DecimatedFile DecimatedExport(int64_t session_id, const std::string& name, const std::filesystem::path& original,
                                int faces);
  // With ?faces=N: *file becomes its decimated copy (DecimatedExport) and the response says so in
  // X-Mesh-* headers; returns the audit's note (" (N of M faces[, cached])"), empty otherwise.
  std::string DecimateOnRequest(Request& r, int64_t session_id, const std::string& name, std::filesystem::path* file);
  // The viewer's first mesh of a session whose chain has just written its export (kViewerMesh
  // at kViewerFaces, web/mesh_files.h) made now; a failure is logged, never thrown (the viewer's
  // request then decimates it, or says why it cannot).
  void PrebuildViewerMesh(const StageContext& ctx, int64_t session_id);

  struct PreviewCache {
    std::string jpeg, jpeg_small;
    nlohmann::json info;
    int64_t frame = 0;
    std::chrono::steady_clock::time_point at;
  };
  // The latest preview picture, grabbing a new one when the cached one is older
  // than the interval; `paused` is set when a capture job holds the cameras.
  std::shared_ptr<const PreviewCache> Preview(bool& paused);
  void ReleasePreviewForCapture();

  ServerOptions options_;
  Stages stages_;
  std::mutex preview_grab_mutex_;   // one grab at a time; a starting capture takes it to release the cameras
  std::mutex preview_state_mutex_;  // guards preview_
  std::shared_ptr<const PreviewCache> preview_;
  std::atomic<int> captures_running_{0};
  std::string csp_;                 // Content-Security-Policy, with the hash of index.html's import map
  std::filesystem::path vendor_root_;  // canonical vendor_dir; empty when not installed
  std::shared_ptr<PidLockFile> data_lock_;  // held until everything below is gone
  std::unique_ptr<catalogue::Catalogue> catalogue_;
  catalogue::RecoveryReport recovery_;
  std::unique_ptr<LoginThrottle> login_throttle_;
  std::unique_ptr<httplib::Server> http_;
  std::unique_ptr<JobQueue> queue_;
  std::thread listener_;
  std::mutex model_mutex_;  // one model version is finished at a time
  std::mutex decimate_mutex_;  // one mesh decimation at a time
  std::filesystem::path ui_root_;
};

}  // namespace hs::web
