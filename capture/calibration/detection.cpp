#include "capture/calibration/detection.h"

#include <algorithm>
#include <atomic>
#include <numeric>
#include <thread>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/version.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace hs::capture {

void BoardDetectionOptions::Check() const {
  if (min_corners < 1) throw InputError(Concat("board detection: min_corners must be >= 1 (got ", min_corners, ")"));
  if (!(marker_search_scale > 0 && marker_search_scale <= 1))
    throw InputError(Concat("board detection: marker_search_scale must be in (0, 1] (got ", marker_search_scale, ")"));
  if (chessboard_subpix_half_window < 1)
    throw InputError(Concat("board detection: chessboard_subpix_half_window must be >= 1 (got ",
                            chessboard_subpix_half_window, ")"));
}

namespace {

cv::Mat ToGray8(const cv::Mat& image) {
  cv::Mat gray = image;
  if (gray.channels() == 3) cv::cvtColor(gray, gray, cv::COLOR_BGR2GRAY);
  if (gray.channels() == 4) cv::cvtColor(gray, gray, cv::COLOR_BGRA2GRAY);
  if (gray.depth() == CV_16U) gray.convertTo(gray, CV_8U, 1.0 / 256.0);
  return gray;
}

void DetectCharuco(const cv::Mat& gray, const BoardSpec& board, const BoardDetectionOptions& options,
                   BoardDetection& d) {
  const auto cb = MakeCharucoBoard(board);
  std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
  std::vector<int> marker_ids;
  auto params = cv::aruco::DetectorParameters::create();
  const double s = options.marker_search_scale;
  if (s < 1) {
    cv::Mat small;
    cv::resize(gray, small, cv::Size(), s, s, cv::INTER_AREA);
    cv::aruco::detectMarkers(small, cb->dictionary, marker_corners, marker_ids, params, rejected);
    if (!marker_ids.empty()) cv::aruco::refineDetectedMarkers(small, cb, marker_corners, marker_ids, rejected);
    // Pixel centres: full = (small + 0.5) / s - 0.5.
    for (auto& quad : marker_corners)
      for (auto& p : quad) p = (p + cv::Point2f(0.5f, 0.5f)) * static_cast<float>(1.0 / s) - cv::Point2f(0.5f, 0.5f);
  } else {
    cv::aruco::detectMarkers(gray, cb->dictionary, marker_corners, marker_ids, params, rejected);
    if (!marker_ids.empty()) cv::aruco::refineDetectedMarkers(gray, cb, marker_corners, marker_ids, rejected);
  }
  d.num_markers = static_cast<int>(marker_ids.size());
  if (marker_ids.empty()) {
    d.failure = "no ChArUco markers found";
    return;
  }
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, cb, corners, ids);
  // Since opencv_contrib 4.5.4 (PR 3024) the interpolation returns its
  // cornerSubPix result shifted by +0.5 px in x and y (opencv#25539, fixed
  // upstream only in 2026 by removing that shift): undo it. The rendered-board
  // test checks the corners against projected truth to 0.1 px.
#if CV_VERSION_MAJOR == 4 && (CV_VERSION_MINOR > 5 || (CV_VERSION_MINOR == 5 && CV_VERSION_REVISION >= 4))
  for (auto& c : corners) c -= cv::Point2f(0.5f, 0.5f);
#endif
  std::vector<size_t> order(ids.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return ids[a] < ids[b]; });
  for (size_t i : order) {
    d.corner_ids.push_back(ids[i]);
    d.corners.emplace_back(corners[i].x, corners[i].y);
  }
  if (d.corner_ids.empty()) d.failure = Concat(d.num_markers, " marker(s) but no chessboard corner between them");
}

void DetectChessboard(const cv::Mat& gray, const BoardSpec& board, const BoardDetectionOptions& options,
                      BoardDetection& d) {
  const cv::Size pattern(board.InnerCornersX(), board.InnerCornersY());
  std::vector<cv::Point2f> corners;
  if (!cv::findChessboardCorners(gray, pattern, corners,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK)) {
    d.failure = Concat("no ", pattern.width, "x", pattern.height, " chessboard found (all inner corners must be visible)");
    return;
  }
  const int w = options.chessboard_subpix_half_window;
  cv::cornerSubPix(gray, corners, cv::Size(w, w), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.0001));
  for (size_t i = 0; i < corners.size(); ++i) {
    d.corner_ids.push_back(static_cast<int>(i));
    d.corners.emplace_back(corners[i].x, corners[i].y);
  }
}

}  // namespace

BoardDetection DetectBoard(const cv::Mat& image, const BoardSpec& board, const BoardDetectionOptions& options) {
  options.Check();
  board.Check();
  BoardDetection d;
  d.image_width = image.cols;
  d.image_height = image.rows;
  if (image.empty()) {
    d.failure = "empty image";
    return d;
  }
  const cv::Mat gray = ToGray8(image);
  if (board.type == BoardType::kCharuco)
    DetectCharuco(gray, board, options, d);
  else
    DetectChessboard(gray, board, options, d);
  if (d.failure.empty() && static_cast<int>(d.corner_ids.size()) < options.min_corners) {
    d.failure = Concat("only ", d.corner_ids.size(), " corner(s) found, ", options.min_corners, " needed");
  }
  if (!d.failure.empty()) {
    d.corner_ids.clear();
    d.corners.clear();
  }
  return d;
}

std::vector<BoardDetection> DetectBoardInCaptureSet(const CaptureSet& set, const BoardSpec& board,
                                                    const BoardDetectionOptions& options, int num_threads) {
  options.Check();
  HS_CHECK(num_threads >= 1, "num_threads ", num_threads);
  std::vector<BoardDetection> out(set.cameras.size());
  std::vector<std::string> errors(set.cameras.size());
  std::atomic<size_t> next{0};
  const auto work = [&] {
    for (size_t i; (i = next++) < out.size();) {
      try {
        out[i] = DetectBoard(set.LoadImage(set.cameras[i]), board, options);
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
      out[i].camera_id = set.cameras[i].id;
      out[i].view_id = set.name;
    }
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < num_threads; ++t) threads.emplace_back(work);
  work();
  for (auto& t : threads) t.join();
  for (const auto& e : errors)
    if (!e.empty()) throw InputError(e);
  return out;
}

std::vector<std::filesystem::path> FindCaptureSets(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(Concat(dir.string(), ": not a folder"));
  std::vector<fs::path> sets;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (!entry.is_directory() || entry.path().extension() == ".partial") continue;
    if (fs::exists(entry.path() / "metadata.json")) sets.push_back(entry.path());
  }
  std::sort(sets.begin(), sets.end());
  return sets;
}

}  // namespace hs::capture
