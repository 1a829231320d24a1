#pragma once
// Calibration boards: a ChArUco board (OpenCV aruco: chessboard squares with
// ArUco markers in the white ones, corners identified even when the board is
// partly out of view) or a plain chessboard (all inner corners must be seen).
//
// Board frame (millimetres): the printed face lies in z = 0, x along the
// rows of squares, y down the columns (as the board appears in an image taken
// head-on), z into the board; a camera sees the printed face from z < 0.
//
//   BoardSpec board = ParseBoardSpec("charuco:10x7:15:11:DICT_5X5_100");
//   std::vector<Eigen::Vector3d> X = board.CornerPositions();   // corner id -> board frame
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace cv::aruco {
class CharucoBoard;
class Dictionary;
}  // namespace cv::aruco

namespace hs::capture {

enum class BoardType { kCharuco, kChessboard };

struct BoardSpec {
  BoardType type = BoardType::kCharuco;
  // Squares along x and y. A chessboard is written with its inner corners
  // (OpenCV's pattern size), i.e. squares - 1, in ParseBoardSpec/ToString.
  int squares_x = 10, squares_y = 7;
  double square_mm = 15.0;
  double marker_mm = 11.0;                 // ChArUco only; < square_mm
  std::string dictionary = "DICT_5X5_100";  // ChArUco only: a predefined OpenCV dictionary

  int InnerCornersX() const { return squares_x - 1; }
  int InnerCornersY() const { return squares_y - 1; }
  int NumCorners() const { return InnerCornersX() * InnerCornersY(); }
  double WidthMm() const { return squares_x * square_mm; }
  double HeightMm() const { return squares_y * square_mm; }
  // Corner id -> position in the board frame (z = 0), #NumCorners(). Corner
  // id = row * InnerCornersX() + column; ChArUco ids equal OpenCV's charuco ids.
  std::vector<Eigen::Vector3d> CornerPositions() const;

  // "charuco:<sx>x<sy>:<square mm>:<marker mm>:<dictionary>" or
  // "chessboard:<inner x>x<inner y>:<square mm>".
  std::string ToString() const;
  nlohmann::json ToJson() const;
  // InputError naming `what` and the field for impossible values (too few
  // squares, marker not smaller than the square, unknown dictionary, more
  // markers than the dictionary holds).
  void Check(const std::string& what = "board") const;
};

// Parses the ToString() form; InputError naming the text and what was wrong.
BoardSpec ParseBoardSpec(const std::string& text);
BoardSpec BoardSpecFromJson(const nlohmann::json& j, const std::string& what);

// The OpenCV objects of a ChArUco spec (the board's chessboardCorners are
// identical to CornerPositions()).
cv::Ptr<cv::aruco::Dictionary> CharucoDictionary(const BoardSpec& board);
cv::Ptr<cv::aruco::CharucoBoard> MakeCharucoBoard(const BoardSpec& board);

// A print-ready image of the board face, `px_per_mm` pixels per millimetre,
// texel (i, j) covering board x in [i, i+1) / px_per_mm, y likewise. Drawn
// here (markers by the dictionary) so that texel and board coordinates match
// exactly. CV_8UC1, white 255, black 0.
cv::Mat DrawBoard(const BoardSpec& board, int px_per_mm);

}  // namespace hs::capture
