#include "capture/rig_preview.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"

namespace hs::capture {
namespace {

RigConfig PreviewRig() {
  return ParseRigConfig(
      "id: preview-test\n"
      "calibration_id: nominal\n"
      "defaults: {backend: sim, width: 1640, height: 1232, pixel_format: Mono8, exposure_us: 8000, gain_db: 0, trigger: software}\n"
      "cameras:\n"
      "  - {id: cam00, address: cam00}\n"
      "  - {id: cam01, address: \"cam01?never_answer=1\"}\n"
      "  - {id: cam02, address: cam02, pixel_format: Mono16}\n",
      "preview.yaml");
}

TEST(RigPreview, MosaicOfEveryCameraWithTheFailedOnesMarked) {
  RigPreviewOptions o;
  o.grab_timeout = std::chrono::milliseconds(100);
  RigPreview preview(PreviewRig(), o);
  EXPECT_EQ(preview.config().cameras[0].settings.width, 320);  // asked at low resolution
  EXPECT_EQ(preview.config().cameras[0].settings.height, 240);
  const RigPreviewFrame f = preview.Grab();
  EXPECT_EQ(f.columns, 3);
  EXPECT_EQ(f.rows, 1);
  EXPECT_EQ(f.tile_width, 128);
  ASSERT_EQ(f.cameras.size(), 3u);
  EXPECT_TRUE(f.cameras[0].ok);
  EXPECT_FALSE(f.cameras[1].ok);
  EXPECT_FALSE(f.cameras[1].reason.empty());
  EXPECT_TRUE(f.cameras[2].ok);
  const cv::Mat mosaic = cv::imdecode(f.jpeg, cv::IMREAD_COLOR);
  ASSERT_FALSE(mosaic.empty());
  EXPECT_EQ(mosaic.cols, 3 * 128);
  EXPECT_EQ(mosaic.rows, f.tile_height);
  // The failed camera's tile is the dark red one.
  const cv::Scalar failed = cv::mean(mosaic(cv::Rect(128 + 8, 20, 112, f.tile_height - 30)));
  EXPECT_GT(failed[2], failed[0] + 40) << failed;
  // The slow network's picture: half the size, fewer bytes, the same tiles.
  const cv::Mat small = cv::imdecode(f.jpeg_small, cv::IMREAD_COLOR);
  ASSERT_FALSE(small.empty());
  EXPECT_EQ(small.cols, mosaic.cols / 2);
  EXPECT_EQ(small.rows, mosaic.rows / 2);
  EXPECT_LT(f.jpeg_small.size(), f.jpeg.size() / 2);
  const cv::Scalar failed_small = cv::mean(small(cv::Rect(64 + 4, 10, 56, f.tile_height / 2 - 15)));
  EXPECT_GT(failed_small[2], failed_small[0] + 40) << failed_small;
  // Released cameras are opened again by the next grab.
  preview.Release();
  EXPECT_EQ(preview.Grab().cameras.size(), 3u);
}

TEST(RigPreview, BadOptionsAreNamed) {
  RigPreviewOptions o;
  o.tile_width = 4;
  EXPECT_THROW(RigPreview(PreviewRig(), o), InputError);
  o = {};
  o.jpeg_quality = 0;
  try {
    RigPreview p(PreviewRig(), o);
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("jpeg_quality"), std::string::npos) << e.what();
  }
  o = {};
  o.small_jpeg_quality = 101;
  EXPECT_THROW(RigPreview(PreviewRig(), o), InputError);
}

TEST(RigPreview, ThumbnailsKeepTheAspectAndFitTheLimit) {
  cv::Mat image(1232, 1640, CV_16UC1, cv::Scalar(30000));
  const std::vector<unsigned char> jpeg = EncodeThumbnailJpeg(image, PixelFormat::kMono16, 320);
  const cv::Mat t = cv::imdecode(jpeg, cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(t.empty());
  EXPECT_EQ(t.cols, 320);
  EXPECT_EQ(t.rows, 240);
  EXPECT_NEAR(cv::mean(t)[0], 30000 / 256.0, 2);
}

}  // namespace
}  // namespace hs::capture
