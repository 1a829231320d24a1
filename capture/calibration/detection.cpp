#include "capture/calibration/detection.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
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
  if (!(charuco_min_foreshortening >= 0 && charuco_min_foreshortening < 1))
    throw InputError(Concat("board detection: charuco_min_foreshortening must be in [0, 1) (got ",
                            charuco_min_foreshortening, ")"));
  if (charuco_min_half_window < 1 || charuco_max_half_window < charuco_min_half_window)
    throw InputError(Concat("board detection: need 1 <= charuco_min_half_window <= charuco_max_half_window (got ",
                            charuco_min_half_window, ", ", charuco_max_half_window, ")"));
}

namespace {

cv::Mat ToGray8(const cv::Mat& image) {
  cv::Mat gray = image;
  if (gray.channels() == 3) cv::cvtColor(gray, gray, cv::COLOR_BGR2GRAY);
  if (gray.channels() == 4) cv::cvtColor(gray, gray, cv::COLOR_BGRA2GRAY);
  if (gray.depth() == CV_16U) gray.convertTo(gray, CV_8U, 1.0 / 256.0);
  return gray;
}

// Distance from p to the segment a-b.
double SegmentDistance(const cv::Point2f& p, const cv::Point2f& a, const cv::Point2f& b) {
  const cv::Point2f ab = b - a;
  const double len2 = ab.dot(ab);
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  const cv::Point2f q = a + static_cast<float>(t) * ab;
  return std::hypot(p.x - q.x, p.y - q.y);
}

// The ChArUco corners between the decoded markers. Not
// cv::aruco::interpolateCornersCharuco: in OpenCV 4.6 its corners were up to
// 12 px off in views of an oblique board (measured: docs/CALIBRATION.md;
// misplacement in 4.6 is also reported in opencv_contrib#3301, #3367). Here each corner is predicted
// from the homographies of its two adjacent markers, then refined by
// cornerSubPix with the largest square window that stays clear of every
// decoded marker. Left out: corners seen too obliquely (their markers' corners,
// hence the prediction, are unreliable there), corners with too little room
// for a window, and corners that leave their window.
void RefineCharucoCorners(const cv::Mat& gray, const cv::aruco::CharucoBoard& cb,
                          const std::vector<std::vector<cv::Point2f>>& marker_corners, const std::vector<int>& marker_ids,
                          const BoardDetectionOptions& options, BoardDetection& d) {
  std::map<int, int> detected;  // board marker index -> index into marker_ids; -1: decoded twice
  for (size_t k = 0; k < marker_ids.size(); ++k) {
    const auto it = std::find(cb.ids.begin(), cb.ids.end(), marker_ids[k]);
    if (it == cb.ids.end()) continue;
    const auto [slot, fresh] = detected.emplace(static_cast<int>(it - cb.ids.begin()), static_cast<int>(k));
    if (!fresh) slot->second = -1;  // one of the two is misdecoded: use neither
  }
  const cv::TermCriteria criteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 0.001);
  for (size_t i = 0; i < cb.chessboardCorners.size(); ++i) {
    const std::vector<int>& adjacent = cb.nearestMarkerIdx[i];
    cv::Point2f sum(0, 0);
    size_t n = 0;
    double foreshortening = 1;
    for (int m : adjacent) {
      const auto it = detected.find(m);
      if (it == detected.end() || it->second < 0) break;
      std::vector<cv::Point2f> board_quad;
      for (const auto& p : cb.objPoints[m]) board_quad.emplace_back(p.x, p.y);
      const cv::Mat H = cv::getPerspectiveTransform(board_quad, marker_corners[it->second]);
      const cv::Point2f x(cb.chessboardCorners[i].x, cb.chessboardCorners[i].y);
      const float h = 0.1f * cb.getSquareLength();
      std::vector<cv::Point2f> in = {x, x + cv::Point2f(h, 0), x + cv::Point2f(0, h)}, out;
      cv::perspectiveTransform(in, out, H);
      sum += out[0];
      ++n;
      // Singular values of the local board -> image Jacobian: their ratio is
      // about the cosine of the viewing angle.
      const cv::Matx22d J((out[1].x - out[0].x) / h, (out[2].x - out[0].x) / h, (out[1].y - out[0].y) / h,
                          (out[2].y - out[0].y) / h);
      cv::Vec2d sv;
      cv::SVD::compute(J, sv, cv::SVD::NO_UV);
      foreshortening = std::min(foreshortening, sv[1] / std::max(sv[0], 1e-12));
    }
    if (adjacent.empty() || n < adjacent.size() || foreshortening < options.charuco_min_foreshortening) continue;
    const cv::Point2f predicted = sum * (1.0f / static_cast<float>(n));
    double clearance = 1e9;
    for (const auto& quad : marker_corners)
      for (int e = 0; e < 4; ++e) clearance = std::min(clearance, SegmentDistance(predicted, quad[e], quad[(e + 1) % 4]));
    // The square window's corners reach sqrt(2) * half; 1 px for the prediction's error.
    const int half = std::min(options.charuco_max_half_window, static_cast<int>((clearance - 1.0) / std::sqrt(2.0)));
    if (half < options.charuco_min_half_window) continue;
    if (predicted.x < half + 1 || predicted.y < half + 1 || predicted.x > gray.cols - half - 2 ||
        predicted.y > gray.rows - half - 2)
      continue;
    std::vector<cv::Point2f> refined = {predicted};
    cv::cornerSubPix(gray, refined, cv::Size(half, half), cv::Size(-1, -1), criteria);
    const cv::Point2f move = refined[0] - predicted;
    if (std::max(std::abs(move.x), std::abs(move.y)) > half) continue;
    d.corner_ids.push_back(static_cast<int>(i));
    d.corners.emplace_back(refined[0].x, refined[0].y);
  }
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
  RefineCharucoCorners(gray, *cb, marker_corners, marker_ids, options, d);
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
