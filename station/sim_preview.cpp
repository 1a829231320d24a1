#include "station/sim_preview.h"

#include <chrono>

#include <Eigen/QR>
#include <opencv2/imgproc.hpp>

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

// The image motion of a rigid motion of the hand about `centre`, as one affine map (2 x 3, pixels
// at rest -> pixels moved): least squares over the centre and points 60 mm from it along each
// axis, so it is defined from any viewing direction. Identity when a point is behind the camera.
cv::Mat PreviewImageMotion(const CalibratedCamera& camera, const Eigen::Vector3d& centre, const Rigid3d& world_from_rest) {
  cv::Mat affine = (cv::Mat_<double>(2, 3) << 1, 0, 0, 0, 1, 0);
  Eigen::Matrix<double, 7, 3> from;
  Eigen::Matrix<double, 7, 2> to;
  for (int i = 0; i < 7; ++i) {
    Eigen::Vector3d p = centre;
    if (i > 0) p((i - 1) / 2) += i % 2 ? 60.0 : -60.0;
    const auto a = camera.Project(p), b = camera.Project(world_from_rest * p);
    if (!a || !b) return affine;
    from.row(i) << a->x(), a->y(), 1.0;
    to.row(i) = b->transpose();
  }
  const Eigen::Matrix<double, 3, 2> m = from.colPivHouseholderQr().solve(to);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) affine.at<double>(r, c) = m(c, r);
  return affine;
}

}  // namespace

void PreviewMotionOptions::Check() const {
  if (!(tremor_mm >= 0 && tremor_mm <= 20)) throw InputError(Concat("preview motion: tremor_mm ", tremor_mm, " outside [0, 20]"));
  if (!(drift_mm >= 0 && drift_mm <= 20)) throw InputError(Concat("preview motion: drift_mm ", drift_mm, " outside [0, 20]"));
  if (!(drift_min_hz > 0 && drift_max_hz >= drift_min_hz))
    throw InputError(Concat("preview motion: need 0 < drift_min_hz <= drift_max_hz (got ", drift_min_hz, ", ", drift_max_hz, ")"));
}

SimulatedHandPreview::SimulatedHandPreview(const capture::RigConfig& rig, const capture::RigPreviewOptions& preview,
                                           SimCaptureSpec spec, model::HandTemplate hand_template, PreviewMotionOptions motion) {
  spec.Check();
  motion.Check();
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
    const sim::RigScene scene = sim::MakeRigScene(subject, scene_options);
    sim::RigRenderer renderer(cameras, scene, render_options);
    Pictures p;
    p.centre = scene.centre;
    sim::TremorOptions tremor;  // the renderer's model; its own band (4-12 Hz)
    tremor.amplitude_mm = motion.tremor_mm;
    tremor.seed = spec.seed * 1000003ull + static_cast<std::uint64_t>(spec.index);
    p.tremor = sim::Tremor(tremor, scene.centre);
    sim::TremorOptions drift = tremor;  // the same model, slower and larger, mostly a shift
    drift.amplitude_mm = motion.drift_mm;
    drift.min_frequency_hz = motion.drift_min_hz;
    drift.max_frequency_hz = motion.drift_max_hz;
    drift.rotation_radius_mm = 300;
    drift.seed = tremor.seed + 1;
    p.drift = sim::Tremor(drift, scene.centre);
    for (std::size_t i = 0; i < cameras.size(); ++i) {
      capture::FrameRequest still;
      still.camera_id = cameras[i].id;
      still.settings = small.cameras[i].settings;
      p.by_camera[cameras[i].id] = renderer.Render(still);
      p.cameras[cameras[i].id] = cameras[i];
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
  // The hand at the frame's time (the cameras of one grab share its trigger: within milliseconds).
  const double t = request.exposure_start_ns >= 0 ? request.exposure_start_ns * 1e-9 : request.sequence * 0.25;
  const Rigid3d world_from_rest = p.drift.WorldFromRest(t) * p.tremor.WorldFromRest(t);
  cv::Mat moved;
  cv::warpAffine(it->second, moved, PreviewImageMotion(p.cameras.at(id), p.centre, world_from_rest), it->second.size(),
                 cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  return moved;
}

}  // namespace hs::station
