#include "station/sim_capture.h"

#include <algorithm>
#include <chrono>
#include <iostream>
#include <memory>

#include "capture/capture_set.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/timing.h"
#include "capture/hand_coverage.h"
#include "sim/rig_renderer.h"
#include "sim/rig_truth.h"
#include "sim/subject_generator.h"

namespace hs::station {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
}  // namespace

bool IsSimulatedRig(const capture::RigConfig& rig) {
  return !rig.cameras.empty() &&
         std::all_of(rig.cameras.begin(), rig.cameras.end(), [](const auto& c) { return c.backend == "sim"; });
}

void SimCaptureSpec::Check() const {
  sim::ParsePosturePreset(preset);
  if (index < 0) throw InputError(Concat("sim capture: index ", index, " is negative"));
  if (!(tremor_mm >= 0 && tremor_mm <= 20)) throw InputError(Concat("sim capture: tremor_mm ", tremor_mm, " outside [0, 20]"));
  if (!(jitter_ms >= 0 && jitter_ms <= 500)) throw InputError(Concat("sim capture: jitter_ms ", jitter_ms, " outside [0, 500]"));
  if (!(grid >= 0.2 && grid <= 2.0)) throw InputError(Concat("sim capture: grid ", grid, " mm outside [0.2, 2]"));
  if (supersampling < 1 || supersampling > 4) throw InputError(Concat("sim capture: supersampling ", supersampling, " outside 1..4"));
  if (png_compression < 0 || png_compression > 9)
    throw InputError(Concat("sim capture: png_compression ", png_compression, " outside 0..9"));
}

json SimCaptureSpec::ToJson() const {
  return {{"rig", rig},           {"seed", seed}, {"index", index}, {"preset", preset},
          {"left", left},         {"tremor_mm", tremor_mm},         {"jitter_ms", jitter_ms},
          {"grid_mm", grid},      {"supersampling", supersampling}, {"noise", noise},
          {"png_compression", png_compression}};
}

SimCaptureSpec SimCaptureSpec::FromJson(const json& j, const std::string& what) {
  SimCaptureSpec s;
  try {
    s.rig = j.at("rig").get<std::string>();
    s.seed = j.at("seed").get<std::uint64_t>();
    s.index = j.at("index").get<int>();
    s.preset = j.at("preset").get<std::string>();
    s.left = j.at("left").get<bool>();
    s.tremor_mm = j.at("tremor_mm").get<double>();
    s.jitter_ms = j.at("jitter_ms").get<double>();
    s.grid = j.at("grid_mm").get<double>();
    s.supersampling = j.at("supersampling").get<int>();
    s.noise = j.at("noise").get<bool>();
    s.png_compression = j.at("png_compression").get<int>();
  } catch (const json::exception& e) {
    throw InputError(Concat(what, ": simulated capture: ", e.what()));
  }
  s.Check();
  return s;
}

SimCaptureOutcome CaptureSimulatedHand(const SimCaptureSpec& spec, const model::HandTemplate& hand_template,
                                       const fs::path& out, const std::string& name) {
  spec.Check();
  const auto t_start = std::chrono::steady_clock::now();
  capture::RigConfig config = capture::LoadRigConfig(spec.rig);
  for (auto& c : config.cameras) {
    if (c.backend != "sim")
      throw InputError(Concat(spec.rig, ": camera '", c.id, "' uses backend '", c.backend,
                              "'; a simulated capture needs every camera on the sim backend"));
    if (spec.jitter_ms > 0)
      c.address += Concat(c.address.find('?') == std::string::npos ? "?" : "&", "jitter_ms=", spec.jitter_ms);
  }
  const std::vector<CalibratedCamera> cameras = capture::NominalCameras(config);

  auto t0 = std::chrono::steady_clock::now();
  sim::SubjectOptions subject_options;
  subject_options.preset = sim::ParsePosturePreset(spec.preset);
  subject_options.write_scan = false;
  subject_options.left_hand_fraction = spec.left ? 1.0 : 0.0;
  const sim::SubjectGenerator generator(hand_template, subject_options);
  const sim::Subject subject = generator.Generate(spec.seed, spec.index);
  const double subject_s = SecondsSince(t0);

  t0 = std::chrono::steady_clock::now();
  sim::RigSceneOptions scene_options;
  scene_options.grid_spacing = spec.grid;
  scene_options.tremor.amplitude_mm = spec.tremor_mm;
  scene_options.tremor.seed = spec.seed * 1000003ull + static_cast<std::uint64_t>(spec.index);
  sim::RigScene scene = sim::MakeRigScene(subject, scene_options);
  const double scene_s = SecondsSince(t0);
  const int faces = scene.mesh.NumFaces();

  t0 = std::chrono::steady_clock::now();
  sim::RigRenderOptions render_options;
  render_options.supersampling = spec.supersampling;
  render_options.noise = spec.noise;
  render_options.noise_seed = spec.seed;
  auto renderer = std::make_shared<sim::RigRenderer>(cameras, std::move(scene), render_options);
  const double renderer_s = SecondsSince(t0);

  capture::BackendRegistry registry;
  registry.Register("sim", [renderer] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, renderer); });
  t0 = std::chrono::steady_clock::now();
  capture::Rig rig(config, registry);
  for (const auto& [id, why] : rig.OpenFailures()) std::cerr << "warning: " << why << "\n";
  capture::RigCaptureOptions capture_options;
  capture_options.grab_timeout = std::chrono::milliseconds(2000);
  SimCaptureOutcome outcome;
  outcome.shot = rig.Capture(capture_options);
  const capture::RigCaptureResult& shot = outcome.shot;
  const double capture_s = SecondsSince(t0);

  t0 = std::chrono::steady_clock::now();
  capture::CaptureSetWriteOptions write_options;
  write_options.png_compression = spec.png_compression;
  write_options.Check();
  const capture::CaptureSetWriteResult written = capture::WriteCaptureSet(shot, out, name, nullptr, write_options);
  const double write_s = SecondsSince(t0);

  t0 = std::chrono::steady_clock::now();
  std::vector<std::pair<std::string, double>> exposures;
  for (const auto& c : shot.cameras)
    if (c.ok())
      exposures.emplace_back(c.camera_id, renderer->TimeOf(c.frame.sequence, c.frame.trigger_time_ns, c.frame.exposure_start_ns));
  sim::RigTruth truth = sim::MakeRigTruth(*renderer, exposures);
  truth.generator_seed = spec.seed;
  truth.subject_index = spec.index;
  truth.preset = spec.preset;
  outcome.truth = out / (name + ".truth");
  sim::WriteRigTruth(outcome.truth, truth);
  const double truth_s = SecondsSince(t0);

  // The quality gate's hand-coverage measure on what was captured.
  double coverage_min = 1, coverage_sum = 0;
  int coverage_n = 0;
  for (const auto& c : shot.cameras) {
    if (!c.ok()) continue;
    const double v = capture::HandCoverage(cameras[renderer->CameraIndex(c.camera_id)], c.frame.image);
    coverage_min = std::min(coverage_min, v), coverage_sum += v, ++coverage_n;
  }
  const std::vector<double> per_camera = renderer->RenderSeconds();
  double sum = 0, worst = 0;
  for (double s : per_camera) sum += s, worst = std::max(worst, s);
  outcome.set = written.path;
  outcome.complete = written.complete && shot.Complete();
  outcome.reason = !shot.Complete() ? shot.FailureSummary() : written.reason;
  outcome.report = {{"rig", config.id},
                    {"subject", subject.id},
                    {"left", subject.left},
                    {"spec", spec.ToJson()},
                    {"cameras", shot.cameras.size()},
                    {"cameras_ok", shot.NumOk()},
                    {"scene_faces", faces},
                    {"sync_skew_ms", shot.sync_skew_ns * 1e-6},
                    {"hand_coverage", {{"min", coverage_min}, {"mean", coverage_n ? coverage_sum / coverage_n : 0.0}}},
                    {"seconds", {{"subject", subject_s},
                                 {"scene", scene_s},
                                 {"renderer_setup", renderer_s},
                                 {"capture", capture_s},
                                 {"write_capture_set", write_s},
                                 {"write_truth", truth_s},
                                 {"total", SecondsSince(t_start)},
                                 {"render_per_camera_mean", per_camera.empty() ? 0 : sum / per_camera.size()},
                                 {"render_per_camera_max", worst},
                                 {"render_wall_sum", sum}}},
                    {"capture_set", written.path.string()},
                    {"images_written", written.written.size()},
                    {"truth", outcome.truth.string()},
                    {"complete", outcome.complete}};
  if (!outcome.complete) outcome.report["reason"] = outcome.reason;
  return outcome;
}

}  // namespace hs::station
