// handstation scan: one scan session, the whole chain (capture, quality gate,
// reconstruct, register, correct posture, fit, restore posture, measure, evaluate on
// the simulated rig, export), resumable (station/scan_session.h).
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <chrono>
#include <condition_variable>
#include <iomanip>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include "capture/backends.h"
#include "capture/rig.h"
#include "core/error.h"
#include "station/commands.h"
#include "station/scan_session.h"

namespace hs::station {
namespace fs = std::filesystem;
namespace {

struct ScanArgs {
  std::string session, rerun;
  bool accept_registration = false, verify = false;
  ScanSessionConfig config;
  SimCaptureSpec sim;
  std::vector<CLI::Option*> config_options;  // given with an existing session: an error
  std::vector<CLI::Option*> sim_options;     // the simulated subject's: given with --scan-mesh, an error
};

// Stage lines on the terminal; on a TTY a running stage shows its elapsed time.
class ProgressPrinter {
 public:
  ProgressPrinter() : tty_(isatty(STDOUT_FILENO)) {}
  ~ProgressPrinter() { StopTicker(); }

  void operator()(const StageProgress& p) {
    using Event = StageProgress::Event;
    StopTicker();
    const std::string head = Concat("[", p.index, "/", p.count, "] ", std::left, std::setw(12), StageName(p.stage));
    std::ostringstream line;
    line << std::fixed << std::setprecision(1);
    switch (p.event) {
      case Event::kStart:
        if (tty_) StartTicker(head);
        else std::cout << head << "running" << std::endl;
        return;
      case Event::kSkip: line << head << "skipped (" << p.message << ")"; break;
      case Event::kDone: line << head << "done in " << p.seconds << " s: " << p.message; break;
      case Event::kFail: line << head << "FAILED after " << p.seconds << " s"; break;
    }
    std::cout << (tty_ ? "\r\033[K" : "") << line.str() << std::endl;
  }

 private:
  void StartTicker(const std::string& head) {
    stop_ = false;
    ticker_ = std::thread([this, head] {
      const auto t0 = std::chrono::steady_clock::now();
      std::unique_lock lock(mutex_);
      do {
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::cout << "\r\033[K" << head << "running " << static_cast<int>(s) << " s" << std::flush;
      } while (!wake_.wait_for(lock, std::chrono::seconds(1), [this] { return stop_; }));
    });
  }
  void StopTicker() {
    if (!ticker_.joinable()) return;
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    ticker_.join();
  }

  bool tty_;
  std::thread ticker_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
};

// --verify: the done stages' files against their recorded checksums; nothing runs.
void VerifyScan(const fs::path& folder) {
  const ScanSession session = ScanSession::Open(folder);
  const SessionCheck check = session.Verify();
  for (const std::string& d : check.damaged) std::cout << "damaged: " << d << "\n";
  for (const std::string& stage : check.unchecked) std::cout << "not checked: " << stage << " (finished before checksums were recorded)\n";
  if (!check.damaged.empty())
    throw InputError(Concat("scan session ", folder.string(), ": ", check.damaged.size(), " damaged file(s), the first in stage ",
                            StageName(*check.first_damaged), "; redo it with `handstation scan --session ", folder.string(),
                            " --rerun ", StageName(*check.first_damaged), "`"));
  std::cout << "scan session " << folder.string() << ": " << check.files << " files of " << check.stages
            << " done stages match their checksums\n";
}

void RunScan(ScanArgs& a) {
  const fs::path folder(a.session);
  if (a.verify) {
    if (!a.rerun.empty() || a.accept_registration) throw InputError("--verify runs nothing: not with --rerun or --accept-registration");
    for (const auto* options : {&a.config_options, &a.sim_options})
      for (const CLI::Option* o : *options)
        if (o->count() > 0) throw InputError(Concat("--verify checks an existing session: not with ", o->get_name()));
    VerifyScan(folder);
    return;
  }
  const bool exists = fs::exists(folder / "session.json");
  std::optional<ScanSession> session;
  if (exists) {
    std::string given;
    for (const CLI::Option* o : a.config_options)
      if (o->count() > 0) given += (given.empty() ? "" : ", ") + o->get_name();
    if (!given.empty())
      throw InputError(Concat(folder.string(), ": the session exists and its configuration is fixed in session.json (",
                              given, " given); resume without them, or start a new session folder"));
    session.emplace(ScanSession::Open(folder));
    std::cout << "resuming session " << folder.string() << "\n";
  } else {
    std::string sim_given;
    for (const CLI::Option* o : a.sim_options)
      if (o->count() > 0) sim_given += (sim_given.empty() ? "" : ", ") + o->get_name();
    if (!a.config.scan_mesh.empty() && !sim_given.empty())
      throw InputError(Concat("--scan-mesh and ", sim_given, " are exclusive: an existing scan mesh has no simulated capture"));
    // A rig of simulated cameras images a simulated subject; any other rig captures itself.
    if (a.config.capture_set.empty() && a.config.scan_mesh.empty() && IsSimulatedRig(capture::LoadRigConfig(a.config.rig)))
      a.config.sim = a.sim;
    session.emplace(ScanSession::Create(folder, a.config));
    std::cout << "new session " << folder.string() << " (patient " << a.config.patient << ")\n";
  }
  if (session->config().capture_set.empty() && session->config().scan_mesh.empty()) capture::RegisterAvailableBackends();
  std::optional<SessionStage> from;
  if (!a.rerun.empty()) from = ParseStage(a.rerun);
  if (a.accept_registration) {
    if (from && static_cast<int>(*from) <= static_cast<int>(SessionStage::kRegister))
      throw InputError("--accept-registration accepts the registration there is; with --rerun register there is none yet");
    const char* user = std::getenv("USER");
    session->AcceptRegistration(user ? user : "command line");
    std::cout << "registration accepted (its check said "
              << session->state()["registration_accepted"]["verdict"].get<std::string>() << ")\n";
  }
  ProgressPrinter printer;
  session->Run([&printer](const StageProgress& p) { printer(p); }, from);

  std::cout << "report " << (session->StageFolder(SessionStage::kExport) / "report.html").string() << "\n";
  const fs::path pdf = session->StageFolder(SessionStage::kExport) / "report.pdf";
  if (fs::exists(pdf)) std::cout << "report " << pdf.string() << "\n";
}

}  // namespace

void RegisterScanCommands(CLI::App& app) {
  auto a = std::make_shared<ScanArgs>();
  a->sim.seed = 1001;  // the main job's new hand: not one of the training population's seeds
  CLI::App* cmd = app.add_subcommand(
      "scan", "one scan session: capture, quality gate, reconstruct, register, correct, fit, restore, measure, export "
              "(resumable: run again to continue)");
  cmd->add_option("--session", a->session, "session folder (created, or resumed when it holds a session)")->required();
  cmd->add_option("--rerun", a->rerun, "re-run this stage and the ones after it (e.g. register)");
  cmd->add_flag("--accept-registration", a->accept_registration,
                "go on past a registration whose self-check said review or failed, after looking at it");
  cmd->add_flag("--verify", a->verify,
                "check a session's finished stages against the checksums recorded in session.json (runs nothing)");
  auto& c = a->config;
  auto& o = a->config_options;
  o.push_back(cmd->add_option("--model", c.model, "shape model (.hsm, built with --template and --weights)"));
  o.push_back(cmd->add_option("--patient", c.patient, "pseudonymous patient id")->capture_default_str());
  o.push_back(cmd->add_option("--capture-set", c.capture_set, "import this capture set instead of capturing"));
  o.push_back(cmd->add_option("--scan-mesh", c.scan_mesh,
                              "start from this scan mesh (PLY, OBJ or STL, mm): no capture, quality gate or reconstruction"));
  o.push_back(cmd->add_option("--scan-mesh-scale", c.scan_mesh_scale,
                              "the scan mesh's coordinates times this are mm (10: a mesh in cm, 1000: in m)")
                  ->capture_default_str());
  o.push_back(cmd->add_option("--rig", c.rig, "rig file")->capture_default_str());
  o.push_back(cmd->add_option("--calibration", c.calibration, "rig calibration (`capture calibrate`; default: nominal cameras)"));
  o.push_back(cmd->add_flag("--no-colmap", [&c](std::int64_t) { c.run_colmap = false; }, "skip COLMAP in the reconstruction"));
  o.push_back(cmd->add_option("--registration-preset", c.registration_preset, "standard | wide")->capture_default_str());
  o.push_back(cmd->add_flag("--no-shape-prior", [&c](std::int64_t) { c.registration_shape_prior = false; },
                            "register without the model as a shape prior (faster, less accurate)"));
  o.push_back(cmd->add_option("--components", c.components, "model components to fit")->capture_default_str());
  o.push_back(cmd->add_flag("--continue-after-retake", c.continue_after_retake, "go on when the quality gate says retake"));
  o.push_back(cmd->add_flag("--no-pdf", [&c](std::int64_t) { c.pdf = false; }, "no PDF report (HTML only)"));
  auto& s = a->sim;
  const size_t first_sim_option = o.size();
  o.push_back(cmd->add_option("--sim-seed", s.seed, "simulated subject: generator seed")->capture_default_str());
  o.push_back(cmd->add_option("--sim-index", s.index, "simulated subject: index")->capture_default_str());
  o.push_back(cmd->add_option("--sim-preset", s.preset, "simulated subject's posture: standard, wide, relaxed, adducted, pointing or pinching")->capture_default_str());
  o.push_back(cmd->add_flag("--sim-left", s.left, "simulated subject: a left hand"));
  o.push_back(cmd->add_option("--sim-tremor-mm", s.tremor_mm, "simulated subject: RMS tremor, mm")->capture_default_str());
  o.push_back(cmd->add_option("--sim-jitter-ms", s.jitter_ms, "simulated rig: exposure skew, ms")->capture_default_str());
  o.push_back(cmd->add_option("--sim-supersampling", s.supersampling,
                              "simulated rig: samples per axis at edge pixels (1: faster, coarser edges)")
                  ->capture_default_str()
                  ->check(CLI::Range(1, 4)));
  a->sim_options.assign(o.begin() + static_cast<std::ptrdiff_t>(first_sim_option), o.end());
  cmd->callback([a] {
    a->sim.rig = a->config.rig;
    RunScan(*a);
  });
}

}  // namespace hs::station
