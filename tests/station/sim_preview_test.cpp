// The live preview of a simulated rig shows the simulated hand, at the preview's size, moving as a real hand does.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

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
  sim::TemplateOptions coarse;  // a coarse template: quicker
  coarse.target_edge_length = 3.0;
  SimulatedHandPreview preview(rig, options, spec, sim::BuildTemplate(coarse));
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
  // The same picture for the same frame time; the hand moves from frame to frame (4 a second) by
  // a fraction of a pixel to a pixel or so, and drifts by a few pixels over half a minute.
  request.exposure_start_ns = 123'456'000'000;
  const cv::Mat again = preview.Render(request);
  EXPECT_EQ(cv::norm(again, preview.Render(request), cv::NORM_INF), 0);
  const auto shift = [](const cv::Mat& a, const cv::Mat& b) {
    cv::Mat fa, fb;
    a.convertTo(fa, CV_64F);
    b.convertTo(fb, CV_64F);
    const cv::Point2d d = cv::phaseCorrelate(fa, fb);
    return std::hypot(d.x, d.y);
  };
  double largest = 0, smallest = 1e9, render_ms = 0;
  cv::Mat previous = again;
  for (int frame = 1; frame <= 12; ++frame) {
    request.exposure_start_ns += 250'000'000;
    const auto t0 = std::chrono::steady_clock::now();
    const cv::Mat image = preview.Render(request);
    render_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / 12;
    const double px = shift(previous, image);
    const double mean_difference = cv::norm(previous, image, cv::NORM_L1) / double(image.total());
    std::printf("frame %2d: moved %.3f px, mean difference %.2f levels\n", frame, px, mean_difference);
    EXPECT_GT(mean_difference, 0.0) << "frame " << frame << " is the one before";
    largest = std::max(largest, px);
    smallest = std::min(smallest, px);
    previous = image;
  }
  EXPECT_GT(largest, 0.05) << "px: the hand holds still";
  EXPECT_LT(largest, 3.0) << "px between frames: more than a hand's tremor";
  request.exposure_start_ns += 30'000'000'000;
  const double drifted = shift(again, preview.Render(request));
  std::printf("consecutive frames moved %.3f to %.3f px (320 px wide); 33 s later %.3f px from the first; %.3f ms a frame\n",
              smallest, largest, drifted, render_ms);
  EXPECT_LT(drifted, 12.0) << "px: more than a resting hand's drift";

  request.settings.width = 640;
  EXPECT_THROW(preview.Render(request), InputError);
  request.camera_id = "cam99";
  request.settings = small.cameras[0].settings;
  EXPECT_THROW(preview.Render(request), InputError);
}

}  // namespace
}  // namespace hs::station
