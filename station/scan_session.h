#pragma once
// A scan session: the whole chain for one hand as a folder of stages, resumable.
//
//   ScanSession s = ScanSession::Create(folder, config);   // or ScanSession::Open(folder)
//   s.Run(progress);                                        // runs every stage not done yet
//
//   <folder>/session.json      format, the effective configuration, each stage's state,
//                              summary, error and seconds (rewritten atomically)
//   <folder>/capture/          set/ (capture set), set.truth/ (simulated rig only), report.json;
//                              from an existing scan mesh: scan.<ply|obj|stl> (copied), report.json
//   <folder>/quality/          report.json: the quality gate's verdict and reasons (skipped for a scan mesh)
//   <folder>/reconstruct/      scan.ply, dense_points.ply, report.json (a scan mesh: only converted to scan.ply, in mm)
//   <folder>/register/         registered.ply (template topology), residuals.csv, joints.json, report.json
//   <folder>/correct/          corrected.ply (registered hand in the template posture), report.json
//   <folder>/fit/              fitted_standard.ply, coefficients.json, report.json
//   <folder>/restore/          fitted_restored.ply (scan posture), deviation.csv, report.json
//   <folder>/measure/          measurements.json
//   <folder>/evaluate/         (simulated rig) every stage against the simulator's ground truth
//   <folder>/export/           scan.stl, fitted_{standard,restored}.{ply,obj,stl}, deviation.ply
//                              (fit vs scan heat map), pictures, report.html, report.pdf
//
// A stage writes into <stage>.partial/ and renames it when complete, then records itself
// done in session.json: an interrupted stage leaves no folder that looks complete and
// re-runs alone on the next Run(). Re-running a stage re-runs the stages after it.
#include <array>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>
#include <string>

#include "station/sim_capture.h"

namespace hs::station {

// In the chain's order (evaluate before export, so that the report can show it).
enum class SessionStage { kCapture, kQuality, kReconstruct, kRegister, kCorrect, kFit, kRestore, kMeasure, kEvaluate, kExport };
constexpr int kNumSessionStages = 10;
const char* StageName(SessionStage stage);
SessionStage ParseStage(const std::string& name);  // InputError naming the value and the stages

struct ScanSessionConfig {
  std::string patient = "anonymous";  // pseudonymous id: letters, digits, '-', '_' (no names)
  std::string model;                  // .hsm built with its template and skinning weights
  // Where the images come from: a simulated hand on the sim rig, an existing capture set
  // (imported: copied), or, with neither, the rig itself (capture::Rig on its backends).
  std::optional<SimCaptureSpec> sim;
  std::string capture_set;
  // Or no images at all: an existing scan mesh (PLY, OBJ or STL, millimetres), copied into the
  // session by the capture stage; the quality gate is skipped, the reconstruction only converts
  // it to reconstruct/scan.ply, and the chain goes on from the registration.
  std::string scan_mesh;
  // The scan mesh's coordinates times this are millimetres (10 for cm, 1000 for m): applied when
  // reconstruct/scan.ply is written, so every file from there on is in mm. Only with scan_mesh.
  double scan_mesh_scale = 1.0;
  std::string rig = "config/rigs/sim-50.yaml";  // the rig's nominal cameras, unless `calibration`
  std::string calibration;            // `capture calibrate`'s file
  bool run_colmap = true;
  std::string registration_preset = "standard";  // standard | wide
  // The session's model as the registration's shape prior (register/shape_prior.h; figures
  // with and without it in docs/REGISTRATION.md).
  bool registration_shape_prior = true;
  int components = 20;
  bool continue_after_retake = false; // a "retake" verdict stops the session unless set
  bool pdf = true;                    // report.pdf by headless Chromium when it is installed
  void Check() const;                 // InputError naming the field
  nlohmann::json ToJson() const;
  static ScanSessionConfig FromJson(const nlohmann::json& j, const std::string& what);
};

struct StageProgress {
  SessionStage stage;
  int index = 0, count = kNumSessionStages;  // 1-based position in the chain
  enum class Event { kStart, kSkip, kDone, kFail } event = Event::kStart;
  double seconds = 0;
  std::string message;  // summary line (done), error (fail)
};
using ProgressCallback = std::function<void(const StageProgress&)>;

// What ScanSession::Verify found: the done stages' files against the checksums recorded when
// each stage finished.
struct SessionCheck {
  int stages = 0, files = 0;                  // checked
  std::vector<std::string> damaged;           // "register/registered.ply: changed since ..." or ": missing"
  std::optional<SessionStage> first_damaged;  // the stage to re-run
  std::vector<std::string> unchecked;         // done before checksums were recorded
};

class ScanSession {
 public:
  // InputError when the folder holds a session already or the config is bad.
  static ScanSession Create(const std::filesystem::path& folder, const ScanSessionConfig& config);
  // InputError naming the folder when there is no readable session.json.
  static ScanSession Open(const std::filesystem::path& folder);

  // Runs the stages not done, in order (evaluate only when the capture has a simulator
  // truth). `from`: re-run that stage and every stage after it. Throws InputError when a
  // stage fails (recorded as failed with its error; earlier stages' outputs stay).
  void Run(const ProgressCallback& progress = {}, std::optional<SessionStage> from = {});

  // The registration's self-check (register/registration_check.h) stops the chain before the
  // posture correction unless it says ok; a person who has looked at the registration accepts
  // it here (recorded in session.json with its verdict; a new registration needs a new
  // acceptance). InputError when the session has no registration yet.
  void AcceptRegistration(const std::string& by);

  const std::filesystem::path& folder() const { return folder_; }
  const ScanSessionConfig& config() const { return config_; }
  const nlohmann::json& state() const { return state_; }
  std::filesystem::path StageFolder(SessionStage stage) const { return folder_ / StageName(stage); }
  bool Done(SessionStage stage) const;

  // Integrity: each stage's files get a checksum in session.json when it finishes
  // (`stages.<name>.files`, catalogue::ChecksumPath: BLAKE2b-256). Verify compares them with the
  // files; Run checks them before the export stage and when it finds every stage done, and
  // throws an InputError naming the damaged file and the --rerun that redoes it.
  // `before`: only the stages before that one.
  SessionCheck Verify(std::optional<SessionStage> before = {}) const;

 private:
  ScanSession(std::filesystem::path folder, ScanSessionConfig config, nlohmann::json state);
  void Save() const;
  nlohmann::json RunStage(SessionStage stage, const std::filesystem::path& out);

  std::filesystem::path folder_;
  ScanSessionConfig config_;
  nlohmann::json state_;
  struct Cache;  // model, template and weights, loaded once per Run
  std::shared_ptr<Cache> cache_;
};

}  // namespace hs::station
