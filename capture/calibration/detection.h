#pragma once
// Finding a calibration board in one image.
//
//   BoardDetection d = DetectBoard(image, board);
//   if (!d.Found()) std::cerr << d.failure << "\n";   // e.g. "no ChArUco markers found"
//   for (size_t i = 0; i < d.corner_ids.size(); ++i) use(d.corner_ids[i], d.corners[i]);
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "capture/calibration/board.h"

namespace hs::capture {

struct BoardDetection {
  std::string camera_id;  // filled in by the caller (DetectBoardInSet fills both)
  std::string view_id;    // one board pose seen by several cameras shares a view id
  int image_width = 0, image_height = 0;
  std::vector<int> corner_ids;           // BoardSpec::CornerPositions() indices, ascending
  std::vector<Eigen::Vector2d> corners;  // pixels (OpenCV convention: integers at pixel centres)
  int num_markers = 0;                   // ChArUco markers decoded
  std::string failure;                   // why the board was not found; empty when found

  bool Found() const { return failure.empty() && !corner_ids.empty(); }
};

struct BoardDetectionOptions {
  int min_corners = 6;  // fewer corners than this: not found (> 0)
  // cornerSubPix half window for chessboard corners, px (11 as in OpenCV's
  // calibration sample; ChArUco corners are refined by aruco itself).
  int chessboard_subpix_half_window = 11;
  void Check() const;
};

// Accepts 8-bit or 16-bit, mono or BGR images. Never throws for an image
// without a board: the result says why instead.
BoardDetection DetectBoard(const cv::Mat& image, const BoardSpec& board, const BoardDetectionOptions& options = {});

}  // namespace hs::capture
