#include "station/sim_preview.h"

#include <chrono>

#include "capture/rig.h"
#include "core/error.h"
#include "sim/hand_posture.h"
#include "sim/rig_renderer.h"
#include "sim/subject_generator.h"

namespace hs::station {
namespace {

// The same camera at another resolution: focal lengths and principal point scale with
// the image (pixel centres at integers), the distortion of normalized coordinates stays.
CalibratedCamera Resized(CalibratedCamera c, int width, int height) {
  const double sx = double(width) / c.width, sy = double(height) / c.height;
  c.intrinsics.fx *= sx;
  c.intrinsics.fy *= sy;
  c.intrinsics.cx = (c.intrinsics.cx + 0.5) * sx - 0.5;
  c.intrinsics.cy = (c.intrinsics.cy + 0.5) * sy - 0.5;
  c.width = width;
  c.height = height;
  return c;
}

}  // namespace

SimulatedHandPreview::SimulatedHandPreview(const capture::RigConfig& rig, const capture::RigPreviewOptions& preview,
                                           SimCaptureSpec spec, model::HandTemplate hand_template) {
  spec.Check();
  const capture::RigConfig small = capture::PreviewRigConfig(rig, preview);
  std::vector<CalibratedCamera> cameras = capture::NominalCameras(rig);
  for (std::size_t i = 0; i < cameras.size(); ++i)
    cameras[i] = Resized(cameras[i], small.cameras[i].settings.width, small.cameras[i].settings.height);
  pictures_ = std::async(std::launch::async, [=, hand_template = std::move(hand_template)] {
    const auto t0 = std::chrono::steady_clock::now();
    sim::SubjectOptions subject_options;
    subject_options.preset = sim::ParsePosturePreset(spec.preset);
    subject_options.write_scan = false;
    subject_options.left_hand_fraction = spec.left ? 1.0 : 0.0;
    const sim::Subject subject = sim::SubjectGenerator(hand_template, subject_options).Generate(spec.seed, spec.index);
    sim::RigSceneOptions scene_options;
    scene_options.grid_spacing = spec.grid;
    sim::RigRenderOptions render_options;
    render_options.supersampling = spec.supersampling;
    render_options.noise = spec.noise;
    render_options.noise_seed = spec.seed;
    sim::RigRenderer renderer(cameras, sim::MakeRigScene(subject, scene_options), render_options);
    Pictures p;
    for (std::size_t i = 0; i < cameras.size(); ++i) {
      capture::FrameRequest still;
      still.camera_id = cameras[i].id;
      still.settings = small.cameras[i].settings;
      p.by_camera[cameras[i].id] = renderer.Render(still);
    }
    p.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return p;
  }).share();
}

SimulatedHandPreview::~SimulatedHandPreview() {
  if (pictures_.valid()) pictures_.wait();  // the background work uses nothing of this object, but let it end
}

double SimulatedHandPreview::WaitUntilReady() { return pictures_.get().seconds; }

cv::Mat SimulatedHandPreview::Render(const capture::FrameRequest& request) {
  if (pictures_.wait_for(std::chrono::seconds(0)) != std::future_status::ready)
    throw InputError("simulated hand: still being placed in the rig (the preview starts in a few seconds)");
  const Pictures& p = [&]() -> const Pictures& {
    try {
      return pictures_.get();
    } catch (const std::exception& e) {
      throw InputError(Concat("simulated hand: ", e.what()));
    }
  }();
  const std::string& id = request.camera_id.empty() ? request.name : request.camera_id;
  const auto it = p.by_camera.find(id);
  if (it == p.by_camera.end()) throw InputError(Concat("simulated hand preview: no camera '", id, "' in the rig"));
  if (it->second.cols != request.settings.width || it->second.rows != request.settings.height)
    throw InputError(Concat("simulated hand preview: camera ", id, " asked for ", request.settings.width, "x",
                            request.settings.height, ", the preview renders ", it->second.cols, "x", it->second.rows));
  return it->second.clone();
}

}  // namespace hs::station
