#pragma once
// What the live preview of a simulated rig shows: the simulated hand lying in the
// rig, as the capture's renderer images it, at the preview's resolution. The hand
// holds still in the preview (no tremor), so each camera's picture is rendered once,
// in the background when the source is made; until then a camera answers that the
// hand is being prepared (a dark tile with that reason).
//
//   auto source = std::make_shared<SimulatedHandPreview>(rig, RigPreviewOptions{}, spec, hand_template);
//   registry.Register("sim", [source] { return std::make_unique<capture::SimBackend>(capture::SimBackendOptions{}, source); });
#include <future>
#include <map>
#include <string>

#include "capture/rig_preview.h"
#include "capture/sim_camera.h"
#include "model/hand_template.h"
#include "station/sim_capture.h"

namespace hs::station {

class SimulatedHandPreview : public capture::FrameSource {
 public:
  // rig: the full-resolution rig (every camera on the sim backend, with its nominal
  // pose); the pictures are made at the sizes PreviewRigConfig(rig, preview) asks for.
  // spec: the subject (seed, index, preset, left) and the rendering (supersampling, noise).
  SimulatedHandPreview(const capture::RigConfig& rig, const capture::RigPreviewOptions& preview, SimCaptureSpec spec,
                       model::HandTemplate hand_template);
  ~SimulatedHandPreview() override;

  // Thread-safe. InputError while the pictures are being made (or when making them
  // failed: the reason), for an unknown camera or for another size than the preview's.
  cv::Mat Render(const capture::FrameRequest& request) override;

  // Blocks until the pictures are made; seconds it took to make them (InputError when it failed).
  double WaitUntilReady();

 private:
  struct Pictures {
    std::map<std::string, cv::Mat> by_camera;
    double seconds = 0;
  };
  std::shared_future<Pictures> pictures_;
};

}  // namespace hs::station
