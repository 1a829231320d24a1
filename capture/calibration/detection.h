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
#include "capture/capture_set.h"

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
  // calibration sample).
  int chessboard_subpix_half_window = 11;
  // ChArUco corners: cornerSubPix half window, px, as large as the distance to
  // the nearest marker allows, at most max; a corner with less room than min
  // (a board seen very obliquely) is left out.
  int charuco_max_half_window = 10;
  int charuco_min_half_window = 3;
  // ChArUco corners where the board is seen more obliquely than this (the
  // local foreshortening, about the cosine of the viewing angle; 0.3 is 72.5
  // degrees) are left out.
  double charuco_min_foreshortening = 0.3;
  // ArUco markers are searched in an image scaled by this (<= 1; 0.5 is about
  // 3x faster on 1640x1232 images); ChArUco corners are always refined at full resolution.
  double marker_search_scale = 1.0;
  void Check() const;
};

// Accepts 8-bit or 16-bit, mono or BGR images. Never throws for an image
// without a board: the result says why instead.
BoardDetection DetectBoard(const cv::Mat& image, const BoardSpec& board, const BoardDetectionOptions& options = {});

// Every image of a capture set; view_id = the set's name, camera_id = the
// camera's id. Images are decoded and searched on `num_threads` threads.
// InputError when an image cannot be read.
std::vector<BoardDetection> DetectBoardInCaptureSet(const CaptureSet& set, const BoardSpec& board,
                                                    const BoardDetectionOptions& options = {}, int num_threads = 2);

// The complete capture sets directly under `dir` (folders holding a
// metadata.json, not *.partial), sorted by name. InputError if `dir` is not a folder.
std::vector<std::filesystem::path> FindCaptureSets(const std::filesystem::path& dir);

}  // namespace hs::capture
