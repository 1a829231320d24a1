// handstation sim capture: the simulated rig images a synthetic hand through the
// real capture path (sim backend + rig renderer -> Rig::Capture -> capture set),
// with the ground truth written beside the set.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <iomanip>
#include <iostream>
#include <memory>

#include "capture/rig.h"
#include "core/error.h"
#include "core/file_util.h"
#include "sim/subject_generator.h"
#include "station/data_paths.h"
#include "station/sim_capture.h"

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

void SimCapture(const SimCaptureArgs& a) {
  SimCaptureSpec spec;
  spec.rig = a.rig;
  spec.seed = a.seed;
  spec.index = a.index;
  spec.preset = a.preset;
  spec.left = a.left;
  spec.tremor_mm = a.tremor_mm;
  spec.jitter_ms = a.jitter_ms;
  spec.grid = a.grid;
  spec.supersampling = a.supersampling;
  spec.noise = !a.no_noise;
  spec.png_compression = a.png_compression;
  const std::string name =
      a.name.empty() ? Concat(capture::LoadRigConfig(a.rig).id, "-", sim::SubjectId(a.index), "-seed", a.seed) : a.name;
  const SimCaptureOutcome c = CaptureSimulatedHand(spec, LoadTemplateOrBuild(a.template_dir), a.out, name);
  if (!a.preview.empty()) WritePreview(c.shot, a);
  WriteJson(fs::path(a.out) / (name + ".report.json"), c.report);

  const nlohmann::json& r = c.report;
  const nlohmann::json& s = r["seconds"];
  std::cout << std::fixed << std::setprecision(2) << "subject " << r["subject"].get<std::string>() << " (seed " << a.seed
            << ", " << a.preset << (r["left"].get<bool>() ? ", left" : "") << "): " << s["subject"].get<double>()
            << " s; scene " << r["scene_faces"] << " faces: " << s["scene"].get<double>() << " s; renderer setup "
            << s["renderer_setup"].get<double>() << " s\n"
            << "rig " << r["rig"].get<std::string>() << ": " << r["cameras_ok"] << "/" << r["cameras"] << " cameras in "
            << s["capture"].get<double>() << " s (render per camera: mean " << s["render_per_camera_mean"].get<double>()
            << " s, max " << s["render_per_camera_max"].get<double>() << " s, sum " << s["render_wall_sum"].get<double>()
            << " s), exposure skew " << std::setprecision(3) << r["sync_skew_ms"].get<double>() << " ms, hand coverage min "
            << r["hand_coverage"]["min"].get<double>() << " mean " << r["hand_coverage"]["mean"].get<double>() << "\n"
            << std::setprecision(2) << "capture set " << c.set.string() << " (" << r["images_written"] << " images): "
            << s["write_capture_set"].get<double>() << " s\n"
            << "truth " << c.truth.string() << ": " << s["write_truth"].get<double>() << " s\n"
            << "total " << s["total"].get<double>() << " s\n";
  if (!c.complete) {
    std::cerr << "handstation: capture incomplete: " << c.reason << "\n";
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
  cmd->add_option("--preset", a->preset, "posture preset: standard, wide, relaxed, adducted, pointing or pinching")->capture_default_str();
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
