#include "station/scan_session.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <regex>
#include <sstream>

#include "capture/calibration/calibration_file.h"
#include "capture/capture_set.h"
#include "capture/quality_gate.h"
#include "capture/rig.h"
#include "catalogue/catalogue.h"
#include "core/child_process.h"
#include "core/durable.h"
#include "core/file_lock.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "model/hand_measurements.h"
#include "model/posture_correction.h"
#include "model/skeleton.h"
#include "model/ssm_fit.h"
#include "reconstruct/reconstruction.h"
#include "register/registration.h"
#include "register/shape_prior.h"
#include "capture/hand_coverage.h"
#include "sim/rig_truth.h"
#include "station/model_bundle.h"
#include "station/session_report.h"
#include "station/sim_evaluation.h"
#include "station/stage_outputs.h"

namespace hs::station {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kFormat = "handstation.scan_session/1";
constexpr std::array<const char*, kNumSessionStages> kStageNames = {
    "capture", "quality", "reconstruct", "register", "correct", "fit", "restore", "measure", "evaluate", "export"};
constexpr std::array<SessionStage, kNumSessionStages> kOrder = {
    SessionStage::kCapture, SessionStage::kQuality, SessionStage::kReconstruct, SessionStage::kRegister,
    SessionStage::kCorrect, SessionStage::kFit,     SessionStage::kRestore,     SessionStage::kMeasure,
    SessionStage::kEvaluate, SessionStage::kExport};

int OrderOf(SessionStage s) { return static_cast<int>(s); }

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

TriangleMesh WithTemplateTopology(const model::HandTemplate& t, const Vertices& V, bool flip_faces = false) {
  TriangleMesh m;
  m.V = V;
  m.F = t.mesh.F;
  if (flip_faces) m.F.col(1).swap(m.F.col(2));
  m.labels = t.mesh.labels;
  return m;
}

Vertices Mirrored(Vertices V) {
  V.col(0) *= -1;
  return V;
}

// Distances from `points` to `surface`, negative inside (against the face normal).
Eigen::VectorXd SignedDistances(const Vertices& points, const TriangleMesh& surface) {
  const SurfaceQuery query(surface);
  Eigen::VectorXd d(points.rows());
  for (int i = 0; i < points.rows(); ++i) {
    const Eigen::Vector3d p = points.row(i);
    const SurfaceQuery::Hit hit = query.Closest(p);
    const Eigen::Vector3d a = surface.V.row(surface.F(hit.face, 0)), b = surface.V.row(surface.F(hit.face, 1)),
                          c = surface.V.row(surface.F(hit.face, 2));
    d(i) = (p - hit.point).dot((b - a).cross(c - a)) < 0 ? -hit.distance : hit.distance;
  }
  return d;
}

}  // namespace

const char* StageName(SessionStage stage) { return kStageNames[static_cast<int>(stage)]; }

SessionStage ParseStage(const std::string& name) {
  for (SessionStage s : kOrder)
    if (name == StageName(s)) return s;
  std::string all;
  for (SessionStage s : kOrder) all += std::string(all.empty() ? "" : ", ") + StageName(s);
  throw InputError(Concat("unknown stage '", name, "' (stages: ", all, ")"));
}

// ---------------------------------------------------------------------------
// Configuration

void ScanSessionConfig::Check() const {
  if (!std::regex_match(patient, std::regex("[A-Za-z0-9_-]{1,64}")))
    throw InputError(Concat("patient '", patient, "': a pseudonymous id of 1-64 letters, digits, '-' or '_'"));
  if (model.empty()) throw InputError("model: a shape model file (.hsm) is needed (see `model build`)");
  if (!scan_mesh.empty() && (sim || !capture_set.empty()))
    throw InputError(Concat("scan_mesh and ", sim ? "sim" : "", sim && !capture_set.empty() ? " and " : "",
                            capture_set.empty() ? "" : "capture_set",
                            " are exclusive: an existing scan mesh replaces the capture and the reconstruction"));
  if (!std::isfinite(scan_mesh_scale) || scan_mesh_scale <= 0)
    throw InputError(Concat("scan_mesh_scale ", scan_mesh_scale, ": a positive number (1 for a mesh in mm, 10 in cm, 1000 in m)"));
  if (scan_mesh.empty() && scan_mesh_scale != 1.0)
    throw InputError(Concat("scan_mesh_scale ", scan_mesh_scale, ": applies to a scan mesh only (no scan_mesh given)"));
  if (!capture_set.empty() && sim) throw InputError("capture: a capture set to import and a simulated subject are exclusive");
  if (sim) sim->Check();
  if (registration_preset != "standard" && registration_preset != "wide")
    throw InputError(Concat("registration preset '", registration_preset, "' is not one of standard, wide"));
  if (components < 1) throw InputError(Concat("components ", components, ": at least 1"));
}

json ScanSessionConfig::ToJson() const {
  return {{"patient", patient},
          {"model", model},
          {"sim", sim ? sim->ToJson() : json(nullptr)},
          {"capture_set", capture_set},
          {"scan_mesh", scan_mesh},
          {"scan_mesh_scale", scan_mesh_scale},
          {"rig", rig},
          {"calibration", calibration},
          {"run_colmap", run_colmap},
          {"registration_preset", registration_preset},
          {"registration_shape_prior", registration_shape_prior},
          {"components", components},
          {"continue_after_retake", continue_after_retake},
          {"pdf", pdf}};
}

ScanSessionConfig ScanSessionConfig::FromJson(const json& j, const std::string& what) {
  ScanSessionConfig c;
  try {
    c.patient = j.at("patient").get<std::string>();
    c.model = j.at("model").get<std::string>();
    if (!j.at("sim").is_null()) c.sim = SimCaptureSpec::FromJson(j.at("sim"), what);
    c.capture_set = j.at("capture_set").get<std::string>();
    c.scan_mesh = j.value("scan_mesh", "");  // sessions before it: none
    c.scan_mesh_scale = j.value("scan_mesh_scale", 1.0);
    c.rig = j.at("rig").get<std::string>();
    c.calibration = j.at("calibration").get<std::string>();
    c.run_colmap = j.at("run_colmap").get<bool>();
    c.registration_preset = j.at("registration_preset").get<std::string>();
    c.registration_shape_prior = j.value("registration_shape_prior", false);  // sessions before it: without
    c.components = j.at("components").get<int>();
    c.continue_after_retake = j.at("continue_after_retake").get<bool>();
    c.pdf = j.at("pdf").get<bool>();
  } catch (const json::exception& e) {
    throw InputError(Concat(what, ": configuration: ", e.what()));
  }
  c.Check();
  return c;
}

// ---------------------------------------------------------------------------
// Session folder and state

struct ScanSession::Cache {
  ModelBundle bundle;
  std::unique_ptr<model::PostureCorrector> corrector;
};

ScanSession::ScanSession(fs::path folder, ScanSessionConfig config, json state)
    : folder_(std::move(folder)), config_(std::move(config)), state_(std::move(state)) {}

ScanSession ScanSession::Create(const fs::path& folder, const ScanSessionConfig& given) {
  given.Check();
  // Absolute paths, so that the session resumes from any working directory.
  ScanSessionConfig config = given;
  for (std::string* p : {&config.model, &config.capture_set, &config.scan_mesh, &config.rig, &config.calibration})
    if (!p->empty()) *p = fs::absolute(*p).lexically_normal().string();
  if (config.sim) config.sim->rig = fs::absolute(config.sim->rig).lexically_normal().string();
  if (!config.scan_mesh.empty() && !fs::is_regular_file(config.scan_mesh))
    throw InputError(Concat("scan_mesh '", config.scan_mesh, "': no such file"));
  if (fs::exists(folder / "session.json"))
    throw InputError(Concat(folder.string(), ": holds a session already; resume it (without a new configuration) ",
                            "or choose another folder"));
  EnsureDirectory(folder);
  json stages = json::object();
  for (SessionStage s : kOrder) stages[StageName(s)] = {{"state", "pending"}};
  json state = {{"format", kFormat}, {"created_utc", UtcTimestamp()}, {"config", config.ToJson()}, {"stages", stages}};
  ScanSession session(folder, config, state);
  session.Save();
  return session;
}

namespace {

json ReadSessionState(const fs::path& folder) {
  const fs::path file = folder / "session.json";
  if (!fs::is_regular_file(file)) throw InputError(Concat(folder.string(), ": no session.json (not a scan session)"));
  json state = ReadJson(file);
  if (state.value("format", "") != kFormat)
    throw InputError(Concat(file.string(), ": format '", state.value("format", ""), "', expected ", kFormat));
  for (SessionStage s : kOrder)
    if (!state["stages"].contains(StageName(s))) state["stages"][StageName(s)] = {{"state", "pending"}};
  return state;
}

// One process at a time changes a session (a `handstation scan` beside a `serve` on the same
// folder): the lock is on the folder itself, so nothing is added to it.
DirectoryLock LockSession(const fs::path& folder) { return DirectoryLock(folder, Concat("scan session ", folder.string())); }

// Every file of a finished stage folder with its checksum, by path relative to the folder.
json FileChecksums(const fs::path& folder) {
  std::vector<fs::path> all;
  for (const auto& e : fs::recursive_directory_iterator(folder))
    if (e.is_regular_file()) all.push_back(e.path());
  std::sort(all.begin(), all.end());
  json files = json::object();
  for (const fs::path& f : all) files[fs::relative(f, folder).generic_string()] = catalogue::ChecksumPath(f);
  return files;
}

// InputError when `check` found a damaged file: the files, and the --rerun that redoes them.
void ThrowIfDamaged(const SessionCheck& check, const fs::path& folder, const std::string& when) {
  if (check.damaged.empty()) return;
  std::string files;
  for (const std::string& d : check.damaged) files += (files.empty() ? "" : "; ") + d;
  throw InputError(Concat("scan session ", folder.string(), ": ", files, " (found ", when,
                          "): nothing of it is reused; redo it with `handstation scan --session ", folder.string(),
                          " --rerun ", StageName(*check.first_damaged), "`"));
}

}  // namespace

SessionCheck ScanSession::Verify(std::optional<SessionStage> before) const {
  SessionCheck check;
  for (SessionStage stage : kOrder) {
    if (before && OrderOf(stage) >= OrderOf(*before)) break;
    const json& st = state_["stages"][StageName(stage)];
    if (st.value("state", "") != "done") continue;
    if (!st.contains("files")) {
      check.unchecked.push_back(StageName(stage));
      continue;
    }
    ++check.stages;
    for (const auto& [rel, sum] : st["files"].items()) {
      ++check.files;
      const fs::path file = StageFolder(stage) / rel;
      const std::string name = (fs::path(StageName(stage)) / rel).generic_string();
      std::error_code ec;
      std::string problem;
      if (!fs::is_regular_file(file, ec)) problem = "missing";
      else if (catalogue::ChecksumPath(file) != sum.get<std::string>()) problem = "changed since the stage finished (its checksum differs)";
      if (problem.empty()) continue;
      check.damaged.push_back(Concat(name, ": ", problem));
      if (!check.first_damaged) check.first_damaged = stage;
    }
  }
  return check;
}

ScanSession ScanSession::Open(const fs::path& folder) {
  json state = ReadSessionState(folder);
  ScanSessionConfig config = ScanSessionConfig::FromJson(state.at("config"), (folder / "session.json").string());
  return ScanSession(folder, std::move(config), std::move(state));
}

void ScanSession::Save() const {
  json s = state_;
  s["updated_utc"] = UtcTimestamp();
  WriteJson(folder_ / "session.json", s);
}

bool ScanSession::Done(SessionStage stage) const {
  const json& st = state_["stages"][StageName(stage)];
  return (st.value("state", "") == "done" && fs::is_directory(StageFolder(stage))) || st.value("state", "") == "skipped";
}

void ScanSession::Run(const ProgressCallback& progress, std::optional<SessionStage> from) {
  auto report = [&](SessionStage s, StageProgress::Event e, double seconds, const std::string& message) {
    if (!progress) return;
    StageProgress p;
    p.stage = s;
    p.index = OrderOf(s) + 1;
    p.event = e;
    p.seconds = seconds;
    p.message = message;
    progress(p);
  };
  const DirectoryLock lock = LockSession(folder_);
  state_ = ReadSessionState(folder_);  // as the last run left it, which may have been another process's
  // A COLMAP (or Chromium) that a killed run left must not write into a folder this run reuses.
  KillStaleChildren(folder_);
  const bool all_done = !from && std::all_of(kOrder.begin(), kOrder.end(), [this](SessionStage s) { return Done(s); });
  if (all_done) ThrowIfDamaged(Verify(), folder_, "on a resume with every stage done");
  if (!cache_ && !all_done) {  // the model first: a bad model file should not wait for a capture to fail
    cache_ = std::make_shared<Cache>();
    cache_->bundle = LoadModelBundle(config_.model);
    cache_->corrector = std::make_unique<model::PostureCorrector>(cache_->bundle.hand_template, cache_->bundle.weights);
  }
  bool rerun = false;  // once a stage runs, every later stage's outputs are stale
  for (SessionStage stage : kOrder) {
    const std::string name = StageName(stage);
    json& st = state_["stages"][name];
    if (from && OrderOf(stage) >= OrderOf(*from)) rerun = true;
    const bool has_truth = fs::is_directory(StageFolder(SessionStage::kCapture) / "set.truth");
    if (stage == SessionStage::kEvaluate && Done(SessionStage::kCapture) && !has_truth) {
      st = {{"state", "skipped"}, {"reason", "no simulator truth beside the capture set"}};
      Save();
      report(stage, StageProgress::Event::kSkip, 0, "no simulator truth");
      continue;
    }
    if (stage == SessionStage::kQuality && !config_.scan_mesh.empty()) {
      st = {{"state", "skipped"}, {"reason", "an existing scan mesh: no images to check"}};
      Save();
      report(stage, StageProgress::Event::kSkip, 0, "no images (an existing scan mesh)");
      continue;
    }
    if (!rerun && Done(stage)) {
      report(stage, StageProgress::Event::kSkip, st.value("seconds", 0.0), "done before");
      continue;
    }
    rerun = true;
    // The files the clinic gets are made from the earlier stages' outputs as they were recorded.
    if (stage == SessionStage::kExport) ThrowIfDamaged(Verify(stage), folder_, "before the export");
    report(stage, StageProgress::Event::kStart, 0, "");
    const fs::path partial = folder_ / (name + ".partial");
    fs::remove_all(partial);
    EnsureDirectory(partial);
    st = {{"state", "running"}, {"started_utc", UtcTimestamp()}};
    Save();
    const auto t0 = std::chrono::steady_clock::now();
    json summary;
    try {
      summary = RunStage(stage, partial);
    } catch (const std::exception& e) {
      const fs::path failed = folder_ / (name + ".failed");
      fs::remove_all(failed);
      fs::rename(partial, failed);  // what the stage wrote before failing, for inspection
      st = {{"state", "failed"}, {"error", e.what()}, {"seconds", SecondsSince(t0)}, {"finished_utc", UtcTimestamp()}};
      Save();
      report(stage, StageProgress::Event::kFail, SecondsSince(t0), e.what());
      throw InputError(Concat("stage ", name, " failed: ", e.what(), " (session ", folder_.string(),
                              "; fix the cause and run again to resume from this stage)"));
    }
    if (stage == SessionStage::kRegister) state_.erase("registration_accepted");  // a new registration
    fs::remove_all(StageFolder(stage));
    fs::remove_all(folder_ / (name + ".failed"));
    RenameDurably(partial, StageFolder(stage));  // its files on disk before the stage is recorded done
    const double seconds = SecondsSince(t0);
    st = {{"state", "done"}, {"seconds", seconds}, {"finished_utc", UtcTimestamp()}, {"summary", summary},
          {"files", FileChecksums(StageFolder(stage))}};
    Save();
    report(stage, StageProgress::Event::kDone, seconds, summary.value("line", ""));
  }
}

// ---------------------------------------------------------------------------
// Stages

void ScanSession::AcceptRegistration(const std::string& by) {
  const DirectoryLock lock = LockSession(folder_);
  state_ = ReadSessionState(folder_);
  if (!Done(SessionStage::kRegister))
    throw InputError(Concat(folder_.string(), ": no registration to accept yet (the register stage has not run)"));
  const json registration = ReadJson(StageFolder(SessionStage::kRegister) / "report.json");
  state_["registration_accepted"] = {{"verdict", registration.value("verdict", "ok")}, {"by", by},
                                     {"utc", UtcTimestamp()}};
  Save();
}

json ScanSession::RunStage(SessionStage stage, const fs::path& out) {
  Cache& cache = *cache_;  // loaded by Run()
  const fs::path capture_dir = StageFolder(SessionStage::kCapture);
  auto cameras = [&] {
    if (!config_.calibration.empty()) return capture::ReadCalibration(config_.calibration).cameras;
    return capture::NominalCameras(capture::LoadRigConfig(config_.rig));
  };
  auto left_hand = [&] {
    return ReadJson(StageFolder(SessionStage::kRegister) / "report.json").value("chirality", "right") == "left";
  };
  auto stage_summary = [](json summary, const std::string& line) {
    summary["line"] = line;
    return summary;
  };

  switch (stage) {
    case SessionStage::kCapture: {
      if (!config_.scan_mesh.empty()) {  // nothing to capture: the mesh is copied as it is
        const TriangleMesh mesh = ReadMesh(config_.scan_mesh);  // InputError naming the file
        std::string ext = fs::path(config_.scan_mesh).extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return std::tolower(ch); });
        fs::copy_file(config_.scan_mesh, out / ("scan" + ext));
        const json r = {{"scan_mesh", config_.scan_mesh}, {"file", "scan" + ext}, {"vertices", mesh.NumVertices()},
                        {"faces", mesh.NumFaces()}, {"note", "an existing scan mesh: nothing was captured"}};
        WriteJson(out / "report.json", r);
        return stage_summary({{"imported", "scan_mesh"}, {"vertices", mesh.NumVertices()}, {"faces", mesh.NumFaces()}},
                             Concat("scan mesh imported from ", config_.scan_mesh, ": ", mesh.NumVertices(), " vertices, ",
                                    mesh.NumFaces(), " faces (nothing captured)"));
      }
      if (config_.sim) {
        const SimCaptureOutcome c = CaptureSimulatedHand(*config_.sim, cache.bundle.hand_template, out, "set");
        WriteJson(out / "report.json", c.report);
        if (!c.complete) throw InputError(Concat("capture incomplete: ", c.reason));
        return stage_summary({{"cameras", c.report["cameras_ok"]}, {"seconds", c.report["seconds"]["total"]}},
                             Concat(c.report["cameras_ok"].get<int>(), " images (simulated subject ",
                                    c.report["subject"].get<std::string>(), ")"));
      }
      if (config_.capture_set.empty()) {  // the rig itself
        const capture::RigConfig rig_config = capture::LoadRigConfig(config_.rig);
        capture::Rig rig(rig_config);
        const capture::RigCaptureResult shot = rig.Capture();
        if (!shot.Complete()) throw InputError(Concat("rig ", rig_config.id, ": ", shot.FailureSummary()));
        const capture::CaptureSetWriteResult w = capture::WriteCaptureSet(shot, out, "set");
        if (!w.complete) throw InputError(Concat("capture set ", w.path.string(), ": ", w.reason));
        const json r = {{"rig", rig_config.id}, {"cameras", shot.cameras.size()}, {"sync_skew_ms", shot.sync_skew_ns * 1e-6},
                        {"seconds", shot.seconds}};
        WriteJson(out / "report.json", r);
        return stage_summary(r, Concat(shot.cameras.size(), " images from rig ", rig_config.id));
      }
      const capture::CaptureSet set = capture::ReadCaptureSet(config_.capture_set);  // InputError for a broken set
      fs::copy(config_.capture_set, out / "set", fs::copy_options::recursive);
      const fs::path truth = fs::path(config_.capture_set).string() + ".truth";
      if (fs::is_directory(truth)) fs::copy(truth, out / "set.truth", fs::copy_options::recursive);
      const json r = {{"imported", config_.capture_set}, {"cameras", set.cameras.size()}, {"truth", fs::is_directory(truth)}};
      WriteJson(out / "report.json", r);
      return stage_summary(r, Concat(set.cameras.size(), " images imported from ", config_.capture_set));
    }
    case SessionStage::kQuality: {
      capture::QualityGateOptions options;
      options.hand_coverage = capture::MakeHandCoverage(cameras());
      const capture::QualityReport q = capture::CheckCaptureSet(capture::ReadCaptureSet(capture_dir / "set"), options);
      json r = q.ToJson();
      WriteJson(out / "report.json", r);
      std::string reasons;
      for (const auto& why : q.reasons) reasons += (reasons.empty() ? "" : "; ") + why;
      if (q.verdict == capture::Verdict::kRetake && !config_.continue_after_retake)
        throw InputError(Concat("quality gate says retake: ", reasons));
      return stage_summary({{"verdict", capture::ToString(q.verdict)}, {"reasons", q.reasons}},
                           q.verdict == capture::Verdict::kAccept ? "accept" : "retake (continued): " + reasons);
    }
    case SessionStage::kReconstruct: {
      if (!config_.scan_mesh.empty()) {  // the existing scan mesh is the scan
        const std::string file = ReadJson(capture_dir / "report.json").at("file").get<std::string>();
        TriangleMesh mesh = ReadMesh(capture_dir / file);
        mesh.V *= config_.scan_mesh_scale;  // to millimetres, the unit of every file from here on
        WriteMesh(out / "scan.ply", mesh);
        const bool watertight = IsWatertight(mesh);
        const json r = {{"imported", true}, {"from", "capture/" + file}, {"scale_to_mm", config_.scan_mesh_scale},
                        {"meshing", {{"vertices", mesh.NumVertices()}, {"faces", mesh.NumFaces()}, {"watertight", watertight}}},
                        {"cameras_used", 0}, {"note", "an existing scan mesh, converted to PLY in mm: not reconstructed"}};
        WriteJson(out / "report.json", r);
        return stage_summary({{"vertices", mesh.NumVertices()}, {"watertight", watertight}, {"imported", true},
                              {"scale_to_mm", config_.scan_mesh_scale}},
                             Concat(mesh.NumVertices(), " vertices from the imported scan mesh (not reconstructed",
                                    config_.scan_mesh_scale == 1.0 ? "" : Concat(", scaled by ", config_.scan_mesh_scale, " to mm"),
                                    "), watertight ", watertight ? "yes" : "no"));
      }
      reconstruct::ReconstructionOptions options;
      options.run_colmap = config_.run_colmap;
      const capture::CaptureSet set = capture::ReadCaptureSet(capture_dir / "set");
      // With a calibration file every camera of the set must be in it (InputError naming the one missing).
      const std::vector<CalibratedCamera> calibrated =
          config_.calibration.empty() ? cameras() : reconstruct::CamerasForCaptureSet(set, cameras(), config_.calibration);
      const reconstruct::ReconstructionResult result = reconstruct::ReconstructCaptureSet(set, calibrated, out / "work", options);
      const json r = WriteReconstructionOutputs(out, result, {{"rig", config_.rig}, {"calibration", config_.calibration}});
      const json moved = result.report.drift.is_null() ? json::array() : result.report.drift["moved"];
      return stage_summary({{"vertices", result.mesh.NumVertices()}, {"watertight", r["meshing"]["watertight"]},
                            {"cameras_used", r["cameras_used"]}, {"warnings", result.report.warnings.size()},
                            {"moved_cameras", moved}},
                           Concat(result.mesh.NumVertices(), " vertices, ", r["cameras_used"].get<int>(), " cameras, ",
                                  result.report.warnings.size(), " warnings",
                                  moved.empty() ? std::string() : Concat("; moved since calibration: ", moved.dump(), " (recalibrate)")));
    }
    case SessionStage::kRegister: {
      const TriangleMesh scan = ReadMesh(StageFolder(SessionStage::kReconstruct) / "scan.ply");
      reg::RegistrationOptions options = reg::RegistrationOptionsForPreset(config_.registration_preset);
      std::optional<reg::ShapePrior> prior;
      std::string prior_off;
      if (config_.registration_shape_prior) {
        try {
          prior = reg::ShapePriorFromModel(cache.bundle.file.model, cache.bundle.hand_template);
          options.shape_prior = &*prior;
        } catch (const InputError& e) {  // e.g. a kernel model: registered without the prior, said so
          prior_off = Concat("registered without the shape prior: ", e.what());
        }
      }
      reg::RegistrationResult r;
      try {
        r = reg::RegisterScan(cache.bundle.hand_template, cache.bundle.weights, scan, options);
      } catch (const InputError& e) {
        // register/ names its own --scale; an imported mesh's scale is the session's (or the upload's units).
        const double d = BoundingBox(scan.V).diagonal().norm();
        if (config_.scan_mesh.empty() || (d >= options.preparation.min_diagonal_mm && d <= options.preparation.max_diagonal_mm))
          throw;
        throw InputError(Concat(e.what(), "; the scan mesh's coordinates were taken times ", config_.scan_mesh_scale,
                                " as mm: give its units (`scan --scan-mesh-scale`, or the units of the upload)"));
      }
      if (!prior_off.empty()) r.warnings.push_back(prior_off);
      // The report's "shape_prior" is the fit (null without a prior: the warning says why).
      WriteRegistrationOutputs(out, r, {{"preset", config_.registration_preset},
                                        {"template_id", cache.bundle.hand_template.id}});
      return stage_summary({{"chirality", reg::ChiralityName(r.chirality)}, {"residual_mean_mm", r.residual_matched.mean},
                            {"warnings", r.warnings}},
                           Concat(reg::ChiralityName(r.chirality), " hand, residual ", r.residual_matched.mean,
                                  " mm over matched vertices, ", r.warnings.size(), " warnings"));
    }
    case SessionStage::kCorrect: {
      const json registration = ReadJson(StageFolder(SessionStage::kRegister) / "report.json");
      const std::string verdict = registration.value("verdict", "ok");  // sessions before the check: none
      if (verdict != "ok" && !state_.contains("registration_accepted")) {
        std::string reasons;
        for (const auto& reason : registration.at("check").at("reasons")) reasons += "; " + reason.get<std::string>();
        throw InputError(Concat("the registration's self-check says ", verdict, reasons,
                                ". Look at register/registered.ply over reconstruct/scan.ply, then accept it "
                                "(handstation scan --session ", folder_.string(),
                                " --accept-registration) or register again (--rerun register)"));
      }
      // The model is of right hands: a left hand is corrected and fitted mirrored.
      const bool left = left_hand();
      Vertices V = ReadMesh(StageFolder(SessionStage::kRegister) / "registered.ply").V;
      if (left) V = Mirrored(V);
      const model::PostureCorrectionResult corrected = cache.corrector->Correct(V);
      WriteMesh(out / "corrected.ply", WithTemplateTopology(cache.bundle.hand_template, corrected.V));
      json r = corrected.ReportJson();
      r["corrected_from_posed"] = model::BoneTransformsToJson(corrected.corrected_from_posed);
      r["mirrored"] = left;
      WriteJson(out / "report.json", r);
      return stage_summary({{"max_correction_deg", corrected.max_correction_deg}},
                           Concat("largest bone correction ", corrected.max_correction_deg, " deg"));
    }
    case SessionStage::kFit: {
      model::FitOptions options;
      options.num_components = config_.components;
      const model::FitResult fit =
          model::SsmFitter(cache.bundle.file.model, options).Fit(ReadMesh(StageFolder(SessionStage::kCorrect) / "corrected.ply").V);
      WriteMesh(out / "fitted_standard.ply", WithTemplateTopology(cache.bundle.hand_template, fit.fitted_in_input));
      const json coefficients = {{"model", config_.model},
                                 {"template_id", cache.bundle.hand_template.id},
                                 {"components", fit.coefficients.size()},
                                 {"coefficients", std::vector<double>(fit.coefficients.data(),
                                                                      fit.coefficients.data() + fit.coefficients.size())}};
      WriteJson(out / "coefficients.json", coefficients);
      const json r = {{"components", fit.coefficients.size()}, {"rmse_mm", fit.rmse_mm}, {"max_error_mm", fit.max_error_mm},
                      {"iterations", fit.iterations}, {"converged", fit.converged},
                      {"note", "fit of the model to the posture-corrected registration (standard posture)"}};
      WriteJson(out / "report.json", r);
      return stage_summary(r, Concat(fit.coefficients.size(), " components, RMSE ", fit.rmse_mm, " mm"));
    }
    case SessionStage::kRestore: {
      const json correction = ReadJson(StageFolder(SessionStage::kCorrect) / "report.json");
      const auto transforms = model::BoneTransformsFromJson(correction.at("corrected_from_posed"), "correct/report.json");
      Vertices restored =
          cache.corrector->Restore(ReadMesh(StageFolder(SessionStage::kFit) / "fitted_standard.ply").V, transforms);
      const bool left = correction.value("mirrored", false);
      if (left) restored = Mirrored(restored);
      const TriangleMesh mesh = WithTemplateTopology(cache.bundle.hand_template, restored, left);
      WriteMesh(out / "fitted_restored.ply", mesh);
      // Deviation of the fit from the scan, where the template meets the scan (the wrist
      // cap lies inside the forearm stub and is left out by the registration's confidence).
      const TriangleMesh scan = ReadMesh(StageFolder(SessionStage::kReconstruct) / "scan.ply");
      const Eigen::VectorXd deviation = SignedDistances(restored, scan);
      std::ostringstream csv;
      csv << "vertex,signed_deviation_mm\n";
      for (int i = 0; i < deviation.size(); ++i) csv << i << ',' << deviation(i) << '\n';
      WriteTextAtomically(out / "deviation.csv", csv.str());
      const DistanceStats stats = Summarize(deviation.cwiseAbs());
      const json r = {{"deviation_mm", ToJson(stats)},
                      {"outside_fraction", (deviation.array() > 0).cast<double>().mean()},
                      {"note", "fitted model in the scan posture against the scan surface; signed: + outside the scan"}};
      WriteJson(out / "report.json", r);
      return stage_summary(r, Concat("fit vs scan: mean ", stats.mean, " mm, p95 ", stats.p95, " mm"));
    }
    case SessionStage::kMeasure: {
      const model::HandMeasurements m =
          model::MeasureHand(cache.bundle.hand_template, ReadMesh(StageFolder(SessionStage::kFit) / "fitted_standard.ply").V);
      json r = m.ToJson();
      r["measured_on"] = "fitted model, standard posture";
      WriteJson(out / "measurements.json", r);
      return stage_summary({{"hand_length_mm", m.hand_length_mm}, {"hand_breadth_mm", m.hand_breadth_mm}},
                           Concat("hand length ", m.hand_length_mm, " mm, breadth ", m.hand_breadth_mm, " mm, wrist ",
                                  m.wrist_circumference_mm, " mm"));
    }
    case SessionStage::kEvaluate: {
      const json r = EvaluateSessionAgainstTruth(folder_, cache.bundle.hand_template);
      WriteJson(out / "evaluation.json", r);
      return stage_summary(r["summary"], r["summary"].value("line", ""));
    }
    case SessionStage::kExport: {
      const json r = ExportSession(folder_, cache.bundle.hand_template, out, config_.pdf);
      return stage_summary(r, Concat("report ", (StageFolder(SessionStage::kExport) / "report.html").string()));
    }
  }
  HS_CHECK(false, "unhandled stage");
  return {};
}

}  // namespace hs::station
