// The live preview of a simulated rig shows the simulated hand, at the preview's size.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "capture/rig.h"
#include "capture/rig_preview.h"
#include "core/error.h"
#include "sim/template_builder.h"
#include "station/sim_preview.h"

namespace hs::station {
namespace {

TEST(SimulatedHandPreview, ShowsTheHandAtThePreviewSizeOnceReady) {
  capture::RigConfig rig = capture::LoadRigConfig(HS_SOURCE_DIR "/config/rigs/sim-50.yaml");
  rig.cameras.resize(6);  // enough views for the test, a sixth of the rendering
  const capture::RigPreviewOptions options;
  SimCaptureSpec spec;
  spec.seed = 1000;
  spec.grid = 1.0;
  spec.supersampling = 1;
  SimulatedHandPreview preview(rig, options, spec, sim::BuildTemplate({.target_edge_length = 3.0}));  // a coarse template: quicker
  const capture::RigConfig small = capture::PreviewRigConfig(rig, options);
  capture::FrameRequest request;
  request.camera_id = "cam00";
  request.settings = small.cameras[0].settings;
  ASSERT_EQ(request.settings.width, 320);
  ASSERT_EQ(request.settings.height, 240);
  const double seconds = preview.WaitUntilReady();
  std::printf("6 preview pictures of the simulated hand made in %.2f s\n", seconds);

  // Every camera sees the hand: bright skin under the projectors against the rig's dark
  // interior, so a good part of the picture is far above the background level.
  for (int i = 0; i < 6; ++i) {
    request.camera_id = small.cameras[i].id;
    request.settings = small.cameras[i].settings;
    const cv::Mat image = preview.Render(request);
    ASSERT_EQ(image.cols, 320);
    ASSERT_EQ(image.rows, 240);
    ASSERT_EQ(image.type(), CV_8UC1);
    const double bright = cv::countNonZero(image > 60) / double(image.total());
    EXPECT_GT(bright, 0.05) << request.camera_id;
    EXPECT_LT(bright, 0.9) << request.camera_id;
    EXPECT_GT(cv::countNonZero(image < 30) / double(image.total()), 0.05) << request.camera_id << ": no background";
  }
  // The same picture each time (the hand holds still): a preview grab renders nothing.
  const cv::Mat again = preview.Render(request);
  EXPECT_EQ(cv::norm(again, preview.Render(request), cv::NORM_INF), 0);

  request.settings.width = 640;
  EXPECT_THROW(preview.Render(request), InputError);
  request.camera_id = "cam99";
  request.settings = small.cameras[0].settings;
  EXPECT_THROW(preview.Render(request), InputError);
}

}  // namespace
}  // namespace hs::station
