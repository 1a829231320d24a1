// `handstation serve`: the web UI and API over a data folder, with the capture
// stage on the configured rig. `handstation account add`: accounts for it.
#include <signal.h>

#include <functional>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <optional>

#include "capture/backends.h"
#include "capture/capture_set.h"
#include "capture/quality_gate.h"
#include "capture/rig.h"
#include "capture/rig_preview.h"
#include "catalogue/catalogue.h"
#include "core/durable.h"
#include "core/error.h"
#include "core/file_util.h"
#include "station/commands.h"
#include "station/model_bundle.h"
#include "station/model_rebuild.h"
#include "station/scan_session.h"
#include "station/sim_capture.h"
#include "station/sim_preview.h"
#include "web/server.h"

namespace hs::station {
namespace {
namespace fs = std::filesystem;

// The capture stage: one synchronised shot of the rig, written as a capture set
// at <data>/<out_rel>. A resumed job replaces what an interrupted one left.
web::CaptureStage RigCaptureStage(const fs::path& rig_file) {
  const capture::RigConfig config = capture::LoadRigConfig(rig_file);  // fail at start, not on the first job
  return [config](const web::StageContext& ctx, const std::string& out_rel) {
    const fs::path out = ctx.data_dir / out_rel;
    fs::remove_all(out);
    fs::remove_all(out.string() + ".partial");
    ctx.progress(0.05, Concat("opening ", config.cameras.size(), " cameras of rig ", config.id));
    const capture::RigCaptureResult shot = [&] {
      capture::Rig rig(config);
      ctx.progress(0.3, "capturing");
      return rig.Capture();
    }();  // the cameras are closed here
    if (ctx.cameras_done) ctx.cameras_done();
    if (!shot.Complete()) throw InputError(Concat("rig ", config.id, ": ", shot.FailureSummary()));
    ctx.progress(0.6, Concat("writing ", shot.cameras.size(), " images"));
    const capture::CaptureSetWriteResult w = capture::WriteCaptureSet(shot, out.parent_path(), out.filename().string());
    if (!w.complete) throw InputError(Concat("capture set ", w.path.string(), ": ", w.reason));
    // The image checks of the quality gate (no hand coverage without a calibration and a
    // hand model); a retake verdict is shown to the technician, the set is kept.
    ctx.progress(0.9, "quality gate");
    const capture::QualityReport q = capture::CheckCaptureSet(capture::ReadCaptureSet(out));
    WriteJson(out / "quality.json", q.ToJson());
    // The set was renamed durably and quality.json written atomically (both fsynced): only
    // the folder's entry is left to reach the disk before the server records the scan's row.
    SyncDirectory(out.parent_path());
    return web::CaptureOutput{out_rel, "",
                              {{"stage", "capture"}, {"rig", config.id}, {"cameras", shot.cameras.size()},
                               {"sync_skew_ms", shot.sync_skew_ns * 1e-6}, {"seconds", shot.seconds},
                               {"quality", capture::ToString(q.verdict)}, {"quality_reasons", q.reasons}}};
  };
}

// The session at `folder`: resumed where an interrupted job left it, else created afresh
// (whatever a job killed before its session.json left there goes).
ScanSession OpenOrCreateSession(const fs::path& folder, const std::function<ScanSessionConfig()>& config) {
  if (fs::exists(folder / "session.json")) return ScanSession::Open(folder);
  fs::remove_all(folder);
  return ScanSession::Create(folder, config());
}

// A scan session's stages as a job's progress (the message names the stage); the cameras are
// free once the capture stage is over.
ProgressCallback JobProgress(const web::StageContext& ctx) {
  return [&ctx](const StageProgress& p) {
    if (ctx.cameras_done && (p.stage != SessionStage::kCapture || p.event != StageProgress::Event::kStart))
      ctx.cameras_done();
    const double done = (p.event == StageProgress::Event::kStart ? p.index - 1 : p.index) / double(p.count);
    ctx.progress(done, p.event == StageProgress::Event::kStart ? Concat(StageName(p.stage), " ...")
                                                                : Concat(StageName(p.stage), ": ", p.message));
  };
}

// The scan stage with a model: the whole chain as a scan session (station/scan_session.h)
// at <data>/<out_rel>; a simulated rig images a simulated subject (`sim`, with seed
// 1000 + session id). A resumed job continues the session where the interrupted attempt
// stopped, or from the stage its `rerun_from` names (a retake: "capture"). `model_file`
// is checked by the caller (Serve loads it once at start).
web::CaptureStage ScanChainStage(const fs::path& rig_file, const fs::path& model_file, bool run_colmap,
                                 SimCaptureSpec sim) {
  const bool simulated = IsSimulatedRig(capture::LoadRigConfig(rig_file));
  sim.rig = rig_file.string();
  sim.Check();
  return [=](const web::StageContext& ctx, const std::string& out_rel) {
    const fs::path folder = ctx.data_dir / out_rel;
    ScanSession session = OpenOrCreateSession(folder, [&] {
      ScanSessionConfig c;
      c.patient = ctx.params.value("pseudonym", "anonymous");
      c.model = model_file.string();
      c.rig = rig_file.string();
      c.run_colmap = run_colmap;
      if (simulated) {
        c.sim = sim;
        c.sim->seed = 1000 + static_cast<std::uint64_t>(ctx.params.value("session_id", 0));
      }
      return c;
    });
    std::optional<SessionStage> from;
    if (ctx.params.contains("rerun_from") && ctx.params["rerun_from"].is_string())
      from = ParseStage(ctx.params["rerun_from"].get<std::string>());  // InputError naming the stages
    session.Run(JobProgress(ctx), from);
    // Every stage folder was renamed durably and session.json written atomically: only the
    // session folder's own entry is left to reach the disk before the scan's row.
    SyncDirectory(folder.parent_path());
    const fs::path evaluation = session.StageFolder(SessionStage::kEvaluate) / "evaluation.json";
    return web::CaptureOutput{out_rel, out_rel + "/register/registered.ply",
                              {{"stage", "scan"},
                               {"report", out_rel + "/export/report.html"},
                               {"evaluation", fs::exists(evaluation) ? ReadJson(evaluation)["summary"] : nlohmann::json()}}};
  };
}

// A curator's imported scan mesh through the rest of the chain with a model: a scan session
// from the mesh (ScanSessionConfig::scan_mesh: register, correct, fit, restore, measure, export)
// at <data>/<out_rel>; a resumed job continues the session where the interrupted attempt stopped.
web::ImportRegisterStage ImportChainStage(const fs::path& model_file) {
  return [=](const web::StageContext& ctx, const std::string& mesh_rel, const std::string& out_rel) {
    const fs::path folder = ctx.data_dir / out_rel;
    ScanSession session = OpenOrCreateSession(folder, [&] {
      ScanSessionConfig c;
      c.patient = ctx.params.value("pseudonym", "anonymous");
      c.model = model_file.string();
      c.scan_mesh = (ctx.data_dir / mesh_rel).string();
      c.scan_mesh_scale = ctx.params.value("scale_to_mm", 1.0);  // the upload's units (jobs before them: mm)
      return c;
    });
    session.Run(JobProgress(ctx));
    SyncDirectory(folder.parent_path());  // as above, before the registered mesh's row
    return web::CaptureOutput{out_rel, out_rel + "/register/registered.ply",
                              {{"stage", "import"}, {"report", out_rel + "/export/report.html"}}};
  };
}

// The rebuild stage with a model: a PCA model of the training scans' registered meshes,
// posture-corrected with the station model's template and weights (station/model_rebuild.h).
web::RebuildStage ModelRebuildStage(std::shared_ptr<const ModelBundle> base) {
  return [base](const web::StageContext& ctx, const std::vector<catalogue::Scan>& scans, const fs::path& out) {
    std::vector<RebuildScan> inputs;
    for (const catalogue::Scan& s : scans) {
      if (s.mesh_path.empty()) throw InputError(Concat("scan ", s.opaque_id, " has no registered mesh (capture only)"));
      const fs::path mesh = ctx.data_dir / s.mesh_path;
      inputs.push_back({s.opaque_id, mesh, RegisteredLeft(mesh)});
    }
    return RebuildModel(*base, inputs, out, ctx.progress);
  };
}

// The live preview: the rig's cameras at low resolution through capture/'s backends. On a
// simulated rig with a hand template (a station with a model) the sim cameras show the
// simulated hand (`sim`'s subject, seed 1000: the chain's subjects are 1000 + session id)
// instead of the sim backend's test pattern.
web::PreviewSource RigPreviewSource(const fs::path& rig_file, const model::HandTemplate* hand_template,
                                    const SimCaptureSpec& sim) {
  struct Preview {
    capture::BackendRegistry registry;  // the simulated hand's sim backend, when there is one
    std::unique_ptr<capture::RigPreview> rig;
  };
  auto preview = std::make_shared<Preview>();
  const capture::RigConfig config = capture::LoadRigConfig(rig_file);
  const capture::RigPreviewOptions options;
  capture::BackendRegistry* registry = &capture::Backends();
  if (hand_template && IsSimulatedRig(config)) {
    SimCaptureSpec still = sim;
    still.rig = rig_file.string();
    still.seed = 1000;
    still.grid = 1.0;  // for tiles of 128 x 96 px a 1 mm isosurface is plenty, and quicker to make
    auto hand = std::make_shared<SimulatedHandPreview>(config, options, still, *hand_template);
    preview->registry.Register("sim", [hand] {
      return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, hand);
    });
    registry = &preview->registry;
  }
  preview->rig = std::make_unique<capture::RigPreview>(config, options, *registry);
  web::PreviewSource source;
  source.grab = [preview] {
    const capture::RigPreviewFrame f = preview->rig->Grab();
    nlohmann::json cameras = nlohmann::json::array();
    for (const auto& c : f.cameras) cameras.push_back({{"id", c.id}, {"ok", c.ok}, {"reason", c.reason}});
    return web::PreviewImage{std::string(f.jpeg.begin(), f.jpeg.end()),
                             std::string(f.jpeg_small.begin(), f.jpeg_small.end()),
                             {{"columns", f.columns}, {"rows", f.rows}, {"tile_width", f.tile_width},
                              {"tile_height", f.tile_height}, {"cameras", cameras},
                              {"grab_ms", 1e3 * f.grab_seconds}, {"encode_ms", 1e3 * f.encode_seconds}}};
  };
  source.release = [preview] { preview->rig->Release(); };
  return source;
}

// A capture-set image as a small grey JPEG.
std::string Thumbnail(const fs::path& image, int max_px) {
  const cv::Mat m = cv::imread(image.string(), cv::IMREAD_UNCHANGED);
  if (m.empty()) throw InputError(Concat(image.string(), ": not a readable image"));
  const capture::PixelFormat format = m.channels() == 3 ? capture::PixelFormat::kBgr8
                                      : m.depth() == CV_16U ? capture::PixelFormat::kMono16
                                                            : capture::PixelFormat::kMono8;
  const std::vector<unsigned char> jpeg = capture::EncodeThumbnailJpeg(m, format, max_px);
  return std::string(jpeg.begin(), jpeg.end());
}

struct ServeArgs {
  std::string data, ui = HS_WEB_STATIC_DIR, vendor = HS_WEB_VENDOR_DIR, bind = "127.0.0.1", rig, model, tls_cert, tls_key;
  bool no_colmap = false;
  SimCaptureSpec sim;
  int port = 8080, workers = 2, capacity = 32, session_minutes = 480, max_upload_mib = 64, wait_for_lock = 0;
  bool test_stages = false;
};

void Serve(const ServeArgs& a) {
  web::ServerOptions o;
  o.data_dir = a.data;
  o.ui_dir = a.ui;
  o.vendor_dir = a.vendor;
  if (!fs::is_regular_file(fs::path(a.vendor) / "three" / "package.json"))
    std::cerr << "warning: three.js not found in " << a.vendor
              << ": the 3D viewer is unavailable (build the web_vendor target, or pass --vendor)\n";
  o.bind = a.bind;
  o.port = a.port;
  o.tls_certificate = a.tls_cert;
  o.tls_private_key = a.tls_key;
  if (a.tls_cert.empty() && a.bind != "127.0.0.1" && a.bind != "::1" && a.bind != "localhost")
    std::cerr << "warning: listening on " << a.bind << " without TLS: passwords and patient data cross the network in "
              << "clear; pass --tls-cert and --tls-key, or put a TLS proxy in front\n";
  o.jobs.num_workers = a.workers;
  o.jobs.capacity = a.capacity;
  if (a.workers < 1 || a.capacity < 1) throw InputError("--workers and --capacity: at least 1");
  if (a.session_minutes < 1) throw InputError("--session-minutes: at least 1");
  o.session_ttl = std::chrono::minutes(a.session_minutes);
  if (a.max_upload_mib < 1 || a.max_upload_mib > 4096) throw InputError("--max-upload-mib: 1 to 4096");
  o.max_upload_bytes = static_cast<size_t>(a.max_upload_mib) << 20;
  if (a.wait_for_lock < 0) throw InputError("--wait-for-lock: at least 0 s");
  // The data folder's lock before the rig's cameras are opened or the model loaded: a second
  // serve on a busy folder touches nothing of the first.
  if (a.wait_for_lock > 0) std::cout << "handstation serve: taking the lock of " << a.data << " (waiting up to "
                                     << a.wait_for_lock << " s for another serve to stop)" << std::endl;
  o.data_lock = web::LockDataFolder(a.data, std::chrono::seconds(a.wait_for_lock));
  web::Stages stages = web::TestStages();
  if (!a.test_stages) {
    if (a.rig.empty()) throw InputError("--rig: needed unless --test-stages (e.g. config/rigs/sim-50.yaml)");
    capture::RegisterAvailableBackends();
    stages.thumbnail = Thumbnail;
    if (a.model.empty()) {
      stages.preview = RigPreviewSource(a.rig, nullptr, a.sim);
      stages.capture = RigCaptureStage(a.rig);
    } else {
      // Loaded once: a bad model file fails here, not on the first job.
      auto base = std::make_shared<const ModelBundle>(LoadModelBundle(a.model));
      stages.preview = RigPreviewSource(a.rig, &base->hand_template, a.sim);
      stages.capture = ScanChainStage(a.rig, a.model, !a.no_colmap, a.sim);
      stages.register_import = ImportChainStage(a.model);
      stages.accept_registration = [](const fs::path& session_folder, const std::string& by) {
        ScanSession::Open(session_folder).AcceptRegistration(by);
      };
      stages.rebuild = ModelRebuildStage(std::move(base));
    }
  }
  // Block the stop signals before any thread starts, so only sigwait sees them.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  web::Server server(o, std::move(stages));
  if (server.catalogue().NumAccounts() == 0)
    std::cerr << "warning: no accounts yet: add one with `handstation account add --data " << a.data
              << " --username NAME --role admin` (password on stdin)\n";
  const auto& r = server.recovery();
  if (r.interrupted_jobs > 0)
    std::cout << r.interrupted_jobs << " job(s) were interrupted by the last stop; resume them from the UI\n";
  const int port = server.Start();
  std::cout << "handstation serve: " << (server.Tls() ? "https" : "http") << "://" << a.bind << ":" << port
            << "/ (data " << a.data << ")" << std::endl;
  int sig = 0;
  sigwait(&stop, &sig);
  std::cout << "handstation serve: stopping (running jobs finish first)" << std::endl;
  server.Stop();
}

struct AccountArgs {
  std::string data, username, role;
};

void AddAccount(const AccountArgs& a) {
  std::string password;
  std::getline(std::cin, password);
  catalogue::Catalogue c(a.data);
  const catalogue::Account acc = c.CreateAccount(a.username, password, catalogue::ParseRole(a.role));
  std::cout << "account " << acc.username << " (" << catalogue::RoleName(acc.role) << ")\n";
}

}  // namespace

void RegisterServeCommands(CLI::App& app) {
  auto serve_args = std::make_shared<ServeArgs>();
  CLI::App* serve = app.add_subcommand("serve", "web UI and API for technicians, curators and admins");
  serve->add_option("--data", serve_args->data, "data folder (catalogue, scans, models)")->required();
  serve->add_option("--port", serve_args->port, "TCP port (0: any free one)")->capture_default_str();
  serve->add_option("--bind", serve_args->bind, "address to listen on")->capture_default_str();
  serve->add_option("--tls-cert", serve_args->tls_cert, "PEM certificate (chain): serve HTTPS only (with --tls-key)");
  serve->add_option("--tls-key", serve_args->tls_key, "PEM private key of --tls-cert");
  serve->add_option("--ui", serve_args->ui, "folder of the UI files")->capture_default_str();
  serve->add_option("--vendor", serve_args->vendor, "folder of the npm packages served under /vendor/ (three.js)")
      ->capture_default_str();
  serve->add_option("--rig", serve_args->rig, "rig file for the capture stage (config/rigs/*.yaml)");
  serve->add_option("--model", serve_args->model,
                    "shape model (.hsm with template and weights): each capture runs the whole scan chain");
  serve->add_flag("--no-colmap", serve_args->no_colmap, "scan chain without COLMAP (faster, no drift check)");
  serve->add_option("--sim-preset", serve_args->sim.preset, "simulated rig: the subjects' posture, standard, wide, relaxed, adducted, pointing or pinching")
      ->capture_default_str();
  serve->add_option("--sim-supersampling", serve_args->sim.supersampling,
                    "simulated rig: samples per axis at edge pixels (1: faster, coarser edges)")
      ->capture_default_str()
      ->check(CLI::Range(1, 4));
  serve->add_option("--workers", serve_args->workers, "jobs running at once")->capture_default_str();
  serve->add_option("--capacity", serve_args->capacity, "jobs waiting at most (more get 503)")->capture_default_str();
  serve->add_option("--session-minutes", serve_args->session_minutes, "login session lifetime")->capture_default_str();
  serve->add_option("--max-upload-mib", serve_args->max_upload_mib, "largest scan mesh a curator may import (MiB)")
      ->capture_default_str();
  serve->add_option("--wait-for-lock", serve_args->wait_for_lock,
                    "seconds to wait while another serve holds the data folder (a restart: its jobs finish first)")
      ->capture_default_str();
  serve->add_flag("--test-stages", serve_args->test_stages, "stand-in stages that need no rig (UI work, tests)");
  serve->callback([serve_args] { Serve(*serve_args); });

  CLI::App* account = app.add_subcommand("account", "station accounts");
  account->require_subcommand(1);
  auto acc_args = std::make_shared<AccountArgs>();
  CLI::App* add = account->add_subcommand("add", "add an account; the password is read from the first line of stdin");
  add->add_option("--data", acc_args->data, "data folder")->required();
  add->add_option("--username", acc_args->username, "user name")->required();
  add->add_option("--role", acc_args->role, "technician, curator or admin")->required();
  add->callback([acc_args] { AddAccount(*acc_args); });
}

}  // namespace hs::station
