// handstation sim capture: the simulated rig images a synthetic hand through the
// real capture path (sim backend + rig renderer -> Rig::Capture -> capture set),
// with the ground truth written beside the set.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <iomanip>
#include <iostream>
#include <memory>

#include "capture/capture_set.h"
#include "capture/hand_coverage.h"
#include "capture/rig.h"
#include "capture/sim_camera.h"
#include "core/error.h"
#include "core/file_util.h"
#include "sim/rig_renderer.h"
#include "sim/rig_truth.h"
#include "sim/subject_generator.h"
#include "station/data_paths.h"

namespace hs::station {

namespace fs = std::filesystem;

namespace {

struct SimCaptureArgs {
  std::string rig = "config/rigs/sim-50.yaml";
  std::uint64_t seed = 1;
  int index = 0;
  std::string preset = "standard";
  bool left = false;
  double tremor_mm = 0;
  double jitter_ms = 0;
  double grid = 0.5;
  int supersampling = 2;
  bool no_noise = false;
  std::string out;
  std::string name;
  std::string template_dir;
  int png_compression = 1;
  std::string preview;
  std::vector<std::string> preview_cameras = {"cam00", "cam19", "cam27", "cam45"};
  int preview_scale = 5;
};

// A 2-column mosaic of some cameras' images, reduced by `scale` (grey PNG).
void WritePreview(const capture::RigCaptureResult& shot, const SimCaptureArgs& a) {
  std::vector<cv::Mat> tiles;
  for (const std::string& id : a.preview_cameras) {
    const auto it = std::find_if(shot.cameras.begin(), shot.cameras.end(), [&](const auto& c) { return c.camera_id == id; });
    if (it == shot.cameras.end() || !it->ok()) throw InputError(Concat("--preview-cameras: no image from camera '", id, "'"));
    cv::Mat grey = it->frame.image;
    if (grey.channels() == 3) cv::cvtColor(grey, grey, cv::COLOR_BGR2GRAY);
    if (grey.depth() != CV_8U) grey.convertTo(grey, CV_8U, 1.0 / 256);
    cv::Mat small;
    cv::resize(grey, small, cv::Size(grey.cols / a.preview_scale, grey.rows / a.preview_scale), 0, 0, cv::INTER_AREA);
    if (!tiles.empty() && small.size() != tiles[0].size()) cv::resize(small, small, tiles[0].size(), 0, 0, cv::INTER_AREA);
    tiles.push_back(small);
  }
  if (tiles.empty()) return;
  const int columns = std::min<int>(2, tiles.size()), rows = (static_cast<int>(tiles.size()) + columns - 1) / columns;
  const int w = tiles[0].cols, h = tiles[0].rows;
  cv::Mat mosaic(rows * h, columns * w, CV_8UC1, cv::Scalar(0));
  for (size_t i = 0; i < tiles.size(); ++i)
    tiles[i].copyTo(mosaic(cv::Rect(static_cast<int>(i % columns) * w, static_cast<int>(i / columns) * h, w, h)));
  std::vector<uchar> png;
  if (!cv::imencode(".png", mosaic, png, {cv::IMWRITE_PNG_COMPRESSION, 9})) throw InputError(Concat("cannot encode ", a.preview));
  WriteFileAtomically(a.preview, [&](std::ostream& out) { out.write(reinterpret_cast<const char*>(png.data()), png.size()); });
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

void SimCapture(const SimCaptureArgs& a) {
  const auto t_start = std::chrono::steady_clock::now();
  capture::RigConfig config = capture::LoadRigConfig(a.rig);
  for (auto& c : config.cameras) {
    if (c.backend != "sim")
      throw InputError(Concat(a.rig, ": camera '", c.id, "' uses backend '", c.backend,
                              "'; sim capture needs every camera on the sim backend"));
    // The rig's exposure skew: a per-frame latency in [0, jitter) per camera.
    if (a.jitter_ms > 0) c.address += Concat(c.address.find('?') == std::string::npos ? "?" : "&", "jitter_ms=", a.jitter_ms);
  }
  const std::vector<CalibratedCamera> cameras = capture::NominalCameras(config);

  auto t0 = std::chrono::steady_clock::now();
  sim::SubjectOptions subject_options;
  subject_options.preset = sim::ParsePosturePreset(a.preset);
  subject_options.write_scan = false;
  subject_options.left_hand_fraction = a.left ? 1.0 : 0.0;
  const sim::SubjectGenerator generator(LoadTemplateOrBuild(a.template_dir), subject_options);
  const sim::Subject subject = generator.Generate(a.seed, a.index);
  const double subject_s = Seconds(t0);

  t0 = std::chrono::steady_clock::now();
  sim::RigSceneOptions scene_options;
  scene_options.grid_spacing = a.grid;
  scene_options.tremor.amplitude_mm = a.tremor_mm;
  scene_options.tremor.seed = a.seed * 1000003ull + static_cast<std::uint64_t>(a.index);
  sim::RigScene scene = sim::MakeRigScene(subject, scene_options);
  const double scene_s = Seconds(t0);
  const int faces = scene.mesh.NumFaces();

  t0 = std::chrono::steady_clock::now();
  sim::RigRenderOptions render_options;
  render_options.supersampling = a.supersampling;
  render_options.noise = !a.no_noise;
  render_options.noise_seed = a.seed;
  auto renderer = std::make_shared<sim::RigRenderer>(cameras, std::move(scene), render_options);
  const double renderer_s = Seconds(t0);

  capture::BackendRegistry registry;
  registry.Register("sim", [renderer] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, renderer); });
  t0 = std::chrono::steady_clock::now();
  capture::Rig rig(config, registry);
  for (const auto& [id, why] : rig.OpenFailures()) std::cerr << "warning: " << why << "\n";
  capture::RigCaptureOptions capture_options;
  capture_options.grab_timeout = std::chrono::milliseconds(2000);
  const capture::RigCaptureResult shot = rig.Capture(capture_options);
  const double capture_s = Seconds(t0);
  if (!shot.Complete()) std::cerr << shot.FailureSummary();

  t0 = std::chrono::steady_clock::now();
  const std::string name = a.name.empty() ? Concat(config.id, "-", subject.id, "-seed", a.seed) : a.name;
  capture::CaptureSetWriteOptions write_options;
  write_options.png_compression = a.png_compression;
  write_options.Check();
  const capture::CaptureSetWriteResult written = capture::WriteCaptureSet(shot, a.out, name, nullptr, write_options);
  const double write_s = Seconds(t0);

  if (!a.preview.empty()) WritePreview(shot, a);

  t0 = std::chrono::steady_clock::now();
  std::vector<std::pair<std::string, double>> exposures;
  for (const auto& c : shot.cameras)
    if (c.ok())
      exposures.emplace_back(c.camera_id, renderer->TimeOf(c.frame.sequence, c.frame.trigger_time_ns, c.frame.exposure_start_ns));
  sim::RigTruth truth = sim::MakeRigTruth(*renderer, exposures);
  truth.generator_seed = a.seed;
  truth.subject_index = a.index;
  truth.preset = a.preset;
  const fs::path truth_dir = fs::path(a.out) / (name + ".truth");
  sim::WriteRigTruth(truth_dir, truth);
  const double truth_s = Seconds(t0);

  // The quality gate's hand-coverage measure on what was captured.
  double coverage_min = 1, coverage_sum = 0;
  int coverage_n = 0;
  for (const auto& c : shot.cameras) {
    if (!c.ok()) continue;
    const int i = renderer->CameraIndex(c.camera_id);
    const double v = capture::HandCoverage(cameras[i], c.frame.image);
    coverage_min = std::min(coverage_min, v), coverage_sum += v, ++coverage_n;
  }
  const std::vector<double> per_camera = renderer->RenderSeconds();
  double sum = 0, worst = 0;
  for (double s : per_camera) sum += s, worst = std::max(worst, s);
  const double mean = per_camera.empty() ? 0 : sum / per_camera.size();
  const double total_s = Seconds(t_start);
  nlohmann::json report = {{"rig", config.id},
                           {"subject", subject.id},
                           {"seed", a.seed},
                           {"index", a.index},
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
                                        {"total", total_s},
                                        {"render_per_camera_mean", mean},
                                        {"render_per_camera_max", worst},
                                        {"render_wall_sum", sum}}},
                           {"capture_set", written.path.string()},
                           {"truth", truth_dir.string()}};
  WriteJson(fs::path(a.out) / (name + ".report.json"), report);

  std::cout << std::fixed << std::setprecision(2) << "subject " << subject.id << " (seed " << a.seed << ", " << a.preset
            << (subject.left ? ", left" : "") << "): " << subject_s << " s; scene " << faces << " faces: " << scene_s
            << " s; renderer setup " << renderer_s << " s\n"
            << "rig " << config.id << ": " << shot.NumOk() << "/" << shot.cameras.size() << " cameras in " << capture_s
            << " s (render per camera: mean " << mean << " s, max " << worst << " s, sum " << sum
            << " s), exposure skew " << std::setprecision(3) << shot.sync_skew_ns * 1e-6 << " ms, hand coverage min "
            << coverage_min << " mean " << (coverage_n ? coverage_sum / coverage_n : 0.0) << "\n"
            << std::setprecision(2) << "capture set " << written.path.string() << " (" << written.written.size()
            << " images): " << write_s << " s\n"
            << "truth " << truth_dir.string() << ": " << truth_s << " s\n"
            << "total " << total_s << " s\n";
  if (!written.complete || !shot.Complete()) {
    std::cerr << "handstation: capture incomplete: " << written.reason << "\n";
    throw CLI::RuntimeError(1);
  }
}

}  // namespace

void RegisterSimCaptureCommand(CLI::App& sim) {
  auto a = std::make_shared<SimCaptureArgs>();
  CLI::App* cmd = sim.add_subcommand("capture", "image a synthetic hand with a simulated rig: capture set + ground truth");
  cmd->add_option("--rig", a->rig, "rig file (every camera on the sim backend)")->capture_default_str();
  cmd->add_option("--seed", a->seed, "subject generator seed")->capture_default_str();
  cmd->add_option("--index", a->index, "subject index")->capture_default_str()->check(CLI::Range(0, 1000000));
  cmd->add_option("--preset", a->preset, "posture preset: standard or wide")->capture_default_str();
  cmd->add_flag("--left", a->left, "a left hand (mirrored right hand)");
  cmd->add_option("--tremor-mm", a->tremor_mm, "RMS hand tremor, mm (0: steady)")->capture_default_str()->check(CLI::Range(0.0, 20.0));
  cmd->add_option("--jitter-ms", a->jitter_ms, "per-camera exposure latency in [0, J) ms: the sync skew the tremor acts over")
      ->capture_default_str()->check(CLI::Range(0.0, 500.0));
  cmd->add_option("--grid", a->grid, "hand mesh isosurface spacing, mm")->capture_default_str()->check(CLI::Range(0.2, 2.0));
  cmd->add_option("--supersampling", a->supersampling, "samples per axis at edge pixels")->capture_default_str()->check(CLI::Range(1, 4));
  cmd->add_flag("--no-noise", a->no_noise, "no sensor noise");
  cmd->add_option("--out", a->out, "folder for the capture set, its truth and report")->required();
  cmd->add_option("--name", a->name, "capture set name (default: <rig>-<subject>-seed<N>)");
  cmd->add_option("--template", a->template_dir, "template folder (default: the built-in one)");
  cmd->add_option("--png-compression", a->png_compression, "zlib level 0..9")->capture_default_str();
  cmd->add_option("--preview", a->preview, "also write a reduced mosaic of some cameras (PNG)");
  cmd->add_option("--preview-cameras", a->preview_cameras, "cameras of the preview mosaic")->capture_default_str();
  cmd->add_option("--preview-scale", a->preview_scale, "reduction of the preview tiles")->capture_default_str()->check(CLI::Range(1, 16));
  cmd->callback([a] { SimCapture(*a); });
}

}  // namespace hs::station
