#pragma once
// What the live preview of a simulated rig shows: the simulated hand lying in the
// rig, as the capture's renderer images it, at the preview's resolution, moving as a
// real hand does (PreviewMotionOptions). Each camera's picture is rendered once, at
// rest, in the background when the source is made (until then a camera answers that
// the hand is being prepared: a dark tile with that reason); each frame then moves it
// by the image motion of the hand at the frame's exposure time, so a grab renders nothing.
//
//   auto source = std::make_shared<SimulatedHandPreview>(rig, RigPreviewOptions{}, spec, hand_template);
//   registry.Register("sim", [source] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, source); });
#include <future>
#include <map>
#include <string>

#include "capture/rig_preview.h"
#include "capture/sim_camera.h"
#include "core/camera_model.h"
#include "model/hand_template.h"
#include "sim/rig_renderer.h"
#include "station/sim_capture.h"

namespace hs::station {

// How the preview's hand moves: a physiological tremor and a slow drift, each sim/'s Tremor
// (a sum of sinusoids per axis, seeded by the subject's seed) about the hand's centre, at the
// frame's exposure time (FrameRequest::exposure_start_ns; the sequence at 4 frames a second
// without one), so a frame is a function of its time. A picture follows the motion as one
// affine map of the image (fitted to the motion of points around the hand's centre): the
// rest and the background move with it (about a mosaic pixel or less at these amplitudes).
struct PreviewMotionOptions {
  double tremor_mm = 0.2;                        // RMS, 4-12 Hz; 0: none
  double drift_mm = 1.0;                         // RMS, drift_min_hz to drift_max_hz; 0: none
  double drift_min_hz = 0.05, drift_max_hz = 0.3;
  void Check() const;                            // InputError naming the field
};

class SimulatedHandPreview : public capture::FrameSource {
 public:
  // rig: the full-resolution rig (every camera on the sim backend, with its nominal
  // pose); the pictures are made at the sizes PreviewRigConfig(rig, preview) asks for.
  // spec: the subject (seed, index, preset, left) and the rendering (supersampling, noise).
  SimulatedHandPreview(const capture::RigConfig& rig, const capture::RigPreviewOptions& preview, SimCaptureSpec spec,
                       model::HandTemplate hand_template, PreviewMotionOptions motion = {});
  ~SimulatedHandPreview() override;

  // Thread-safe. InputError while the pictures are being made (or when making them
  // failed: the reason), for an unknown camera or for another size than the preview's.
  cv::Mat Render(const capture::FrameRequest& request) override;

  // Blocks until the pictures are made; seconds it took to make them (InputError when it failed).
  double WaitUntilReady();

 private:
  struct Pictures {
    std::map<std::string, cv::Mat> by_camera;  // at rest
    std::map<std::string, CalibratedCamera> cameras;  // at the preview's size
    sim::Tremor tremor, drift;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // of the hand, world
    double seconds = 0;
  };
  std::shared_future<Pictures> pictures_;
};

}  // namespace hs::station
