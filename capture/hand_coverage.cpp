#include "capture/hand_coverage.h"

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace hs::capture {

void HandCoverageOptions::Check() const {
  if (working_volume.isEmpty() || !(working_volume.volume() > 0))
    throw InputError("hand coverage: working_volume must be a non-empty box");
  if (!(min_level >= 0 && min_level < 255)) throw InputError(Concat("hand coverage: min_level must be in [0, 255) (got ", min_level, ")"));
  if (!(min_local_sd >= 0)) throw InputError(Concat("hand coverage: min_local_sd must be >= 0 (got ", min_local_sd, ")"));
}

double HandCoverage(const CalibratedCamera& camera, const cv::Mat& image, const HandCoverageOptions& options) {
  options.Check();
  if (image.cols != camera.width || image.rows != camera.height)
    throw InputError(Concat("hand coverage: camera ", camera.id, ": image is ", image.cols, "x", image.rows,
                            ", the calibration ", camera.width, "x", camera.height));
  // The projected working volume: convex hull of points on the box (distortion bends its edges a little).
  std::vector<cv::Point2f> points;
  const Eigen::Vector3d lo = options.working_volume.min(), size = options.working_volume.sizes();
  constexpr int kSteps = 6;
  for (int i = 0; i <= kSteps; ++i)
    for (int j = 0; j <= kSteps; ++j)
      for (int k = 0; k <= kSteps; ++k) {
        const Eigen::Vector3d p = lo + size.cwiseProduct(Eigen::Vector3d(i, j, k) / kSteps);
        if (const auto px = camera.Project(p)) points.emplace_back(static_cast<float>(px->x()), static_cast<float>(px->y()));
      }
  if (points.size() < 3) return 0.0;
  std::vector<cv::Point2f> hull;
  cv::convexHull(points, hull);
  std::vector<cv::Point> poly;
  for (const auto& p : hull) poly.emplace_back(cvRound(p.x), cvRound(p.y));
  cv::Mat region = cv::Mat::zeros(image.size(), CV_8UC1);
  cv::fillConvexPoly(region, poly, cv::Scalar(255));
  const int expected = cv::countNonZero(region);
  if (expected == 0) return 0.0;

  cv::Mat grey;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  else grey = image;
  cv::Mat g;
  grey.convertTo(g, CV_32F, grey.depth() == CV_16U ? 1.0 / 256 : 1.0);
  cv::Mat mean, sq;
  cv::blur(g, mean, cv::Size(7, 7));
  cv::blur(g.mul(g), sq, cv::Size(7, 7));
  cv::Mat var = sq - mean.mul(mean);
  cv::Mat bright, textured, fg;
  cv::compare(mean, options.min_level, bright, cv::CMP_GT);
  cv::compare(var, options.min_local_sd * options.min_local_sd, textured, cv::CMP_GE);
  cv::bitwise_and(bright, textured, fg);
  cv::bitwise_and(fg, region, fg);
  return static_cast<double>(cv::countNonZero(fg)) / expected;
}

std::function<double(const CaptureSetCamera&, const cv::Mat&)> MakeHandCoverage(std::vector<CalibratedCamera> cameras,
                                                                                 HandCoverageOptions options) {
  options.Check();
  return [cameras = std::move(cameras), options](const CaptureSetCamera& cam, const cv::Mat& image) {
    for (const auto& c : cameras)
      if (c.id == cam.id) return HandCoverage(c, image, options);
    throw InputError(Concat("hand coverage: no calibration for camera '", cam.id, "'"));
  };
}

}  // namespace hs::capture
