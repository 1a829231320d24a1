#include "capture/calibration/board.h"

#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgproc.hpp>
#include <map>
#include <sstream>

#include "core/error.h"

namespace hs::capture {

namespace {

const std::map<std::string, int>& Dictionaries() {
  static const std::map<std::string, int> names = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},     {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_4X4_250", cv::aruco::DICT_4X4_250},   {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
      {"DICT_5X5_50", cv::aruco::DICT_5X5_50},     {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
      {"DICT_5X5_250", cv::aruco::DICT_5X5_250},   {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},     {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250},   {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
      {"DICT_7X7_50", cv::aruco::DICT_7X7_50},     {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
      {"DICT_7X7_250", cv::aruco::DICT_7X7_250},   {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
  return names;
}

int DictionarySize(const std::string& name) {
  const auto pos = name.rfind('_');
  if (name == "DICT_ARUCO_ORIGINAL") return 1024;
  return std::stoi(name.substr(pos + 1));
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::stringstream in(s);
  std::string part;
  while (std::getline(in, part, sep)) parts.push_back(part);
  return parts;
}

int ParseInt(const std::string& s, const std::string& text, const char* field) {
  size_t used = 0;
  int v = 0;
  try {
    v = std::stoi(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size()) throw InputError(Concat("board '", text, "': ", field, ": '", s, "' is not an integer"));
  return v;
}

double ParseDouble(const std::string& s, const std::string& text, const char* field) {
  size_t used = 0;
  double v = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size()) throw InputError(Concat("board '", text, "': ", field, ": '", s, "' is not a number"));
  return v;
}

}  // namespace

std::vector<Eigen::Vector3d> BoardSpec::CornerPositions() const {
  std::vector<Eigen::Vector3d> X;
  X.reserve(NumCorners());
  // ChArUco corners start one square in (the board's outer edge is square
  // edges); chessboard corners at the first inner corner too, so both agree.
  for (int y = 0; y < InnerCornersY(); ++y)
    for (int x = 0; x < InnerCornersX(); ++x) X.emplace_back((x + 1) * square_mm, (y + 1) * square_mm, 0.0);
  return X;
}

std::string BoardSpec::ToString() const {
  std::ostringstream out;
  if (type == BoardType::kCharuco)
    out << "charuco:" << squares_x << "x" << squares_y << ":" << square_mm << ":" << marker_mm << ":" << dictionary;
  else
    out << "chessboard:" << InnerCornersX() << "x" << InnerCornersY() << ":" << square_mm;
  return out.str();
}

nlohmann::json BoardSpec::ToJson() const {
  nlohmann::json j = {{"type", type == BoardType::kCharuco ? "charuco" : "chessboard"},
                      {"squares_x", squares_x},
                      {"squares_y", squares_y},
                      {"square_mm", square_mm}};
  if (type == BoardType::kCharuco) {
    j["marker_mm"] = marker_mm;
    j["dictionary"] = dictionary;
  }
  return j;
}

void BoardSpec::Check(const std::string& what) const {
  if (squares_x < 3 || squares_y < 3)
    throw InputError(Concat(what, ": needs at least 3x3 squares (got ", squares_x, "x", squares_y, ")"));
  if (!(square_mm > 0)) throw InputError(Concat(what, ": square size must be > 0 mm (got ", square_mm, ")"));
  if (type == BoardType::kChessboard) return;
  if (!(marker_mm > 0 && marker_mm < square_mm))
    throw InputError(Concat(what, ": marker size must be in (0, square size ", square_mm, ") mm (got ", marker_mm, ")"));
  if (!Dictionaries().count(dictionary)) throw InputError(Concat(what, ": unknown ArUco dictionary '", dictionary, "'"));
  const int markers = squares_x * squares_y / 2;
  if (markers > DictionarySize(dictionary))
    throw InputError(Concat(what, ": ", markers, " markers needed but ", dictionary, " holds ", DictionarySize(dictionary)));
}

BoardSpec ParseBoardSpec(const std::string& text) {
  const std::vector<std::string> parts = Split(text, ':');
  BoardSpec b;
  const auto size = [&](const std::string& s, int& x, int& y) {
    const auto dims = Split(s, 'x');
    if (dims.size() != 2) throw InputError(Concat("board '", text, "': size '", s, "' must be <x>x<y>"));
    x = ParseInt(dims[0], text, "size");
    y = ParseInt(dims[1], text, "size");
  };
  if (!parts.empty() && parts[0] == "charuco") {
    if (parts.size() != 5)
      throw InputError(Concat("board '", text, "': expected charuco:<sx>x<sy>:<square mm>:<marker mm>:<dictionary>"));
    b.type = BoardType::kCharuco;
    size(parts[1], b.squares_x, b.squares_y);
    b.square_mm = ParseDouble(parts[2], text, "square size");
    b.marker_mm = ParseDouble(parts[3], text, "marker size");
    b.dictionary = parts[4];
  } else if (!parts.empty() && parts[0] == "chessboard") {
    if (parts.size() != 3) throw InputError(Concat("board '", text, "': expected chessboard:<inner x>x<inner y>:<square mm>"));
    b.type = BoardType::kChessboard;
    size(parts[1], b.squares_x, b.squares_y);
    b.squares_x += 1;
    b.squares_y += 1;
    b.square_mm = ParseDouble(parts[2], text, "square size");
    b.marker_mm = 0;
    b.dictionary.clear();
  } else {
    throw InputError(Concat("board '", text, "': type must be 'charuco' or 'chessboard'"));
  }
  b.Check(Concat("board '", text, "'"));
  return b;
}

BoardSpec BoardSpecFromJson(const nlohmann::json& j, const std::string& what) {
  try {
    BoardSpec b;
    const std::string type = j.at("type").get<std::string>();
    if (type == "charuco") {
      b.type = BoardType::kCharuco;
      b.marker_mm = j.at("marker_mm").get<double>();
      b.dictionary = j.at("dictionary").get<std::string>();
    } else if (type == "chessboard") {
      b.type = BoardType::kChessboard;
      b.marker_mm = 0;
      b.dictionary.clear();
    } else {
      throw InputError(Concat(what, ": field 'type': '", type, "' is neither charuco nor chessboard"));
    }
    b.squares_x = j.at("squares_x").get<int>();
    b.squares_y = j.at("squares_y").get<int>();
    b.square_mm = j.at("square_mm").get<double>();
    b.Check(what);
    return b;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(Concat(what, ": ", e.what()));
  }
}

cv::Ptr<cv::aruco::Dictionary> CharucoDictionary(const BoardSpec& board) {
  HS_CHECK(board.type == BoardType::kCharuco, "not a ChArUco board: ", board.ToString());
  board.Check();
  return cv::aruco::getPredefinedDictionary(Dictionaries().at(board.dictionary));
}

cv::Ptr<cv::aruco::CharucoBoard> MakeCharucoBoard(const BoardSpec& board) {
  return cv::aruco::CharucoBoard::create(board.squares_x, board.squares_y, static_cast<float>(board.square_mm),
                                         static_cast<float>(board.marker_mm), CharucoDictionary(board));
}

cv::Mat DrawBoard(const BoardSpec& board, int px_per_mm) {
  HS_CHECK(px_per_mm > 0, "px_per_mm ", px_per_mm);
  board.Check();
  const int sq = static_cast<int>(std::lround(board.square_mm * px_per_mm));
  cv::Mat img(board.squares_y * sq, board.squares_x * sq, CV_8UC1, cv::Scalar(255));
  if (board.type == BoardType::kChessboard) {
    for (int y = 0; y < board.squares_y; ++y)
      for (int x = 0; x < board.squares_x; ++x)
        if ((x + y) % 2 == 0) img(cv::Rect(x * sq, y * sq, sq, sq)).setTo(0);
    return img;
  }
  const auto cb = MakeCharucoBoard(board);
  // Squares holding a marker are white; the others black.
  std::vector<std::vector<bool>> has_marker(board.squares_y, std::vector<bool>(board.squares_x, false));
  for (const auto& corners : cb->objPoints) {
    cv::Point2f c(0, 0);
    for (const auto& p : corners) c += cv::Point2f(p.x, p.y) * 0.25f;
    has_marker[static_cast<int>(c.y / board.square_mm)][static_cast<int>(c.x / board.square_mm)] = true;
  }
  for (int y = 0; y < board.squares_y; ++y)
    for (int x = 0; x < board.squares_x; ++x)
      if (!has_marker[y][x]) img(cv::Rect(x * sq, y * sq, sq, sq)).setTo(0);
  // Each marker is warped onto its four object corners (whatever order OpenCV
  // stores them in), so the texture agrees with the detector's board model.
  const int side = static_cast<int>(std::lround(board.marker_mm * px_per_mm));
  for (size_t i = 0; i < cb->objPoints.size(); ++i) {
    cv::Mat marker;
    cb->dictionary->drawMarker(cb->ids[i], side, marker, 1);
    const std::vector<cv::Point2f> src = {{0, 0}, {float(side), 0}, {float(side), float(side)}, {0, float(side)}};
    std::vector<cv::Point2f> dst;
    for (const auto& p : cb->objPoints[i]) dst.emplace_back(p.x * px_per_mm, p.y * px_per_mm);
    cv::Mat A = cv::getAffineTransform(src.data(), dst.data());  // pixel-edge coordinates
    const cv::Rect roi = cv::boundingRect(dst) & cv::Rect(0, 0, img.cols, img.rows);
    // OpenCV warps between pixel-centre coordinates: shift by half a pixel on
    // both sides, then into the region of interest.
    for (int r = 0; r < 2; ++r)
      A.at<double>(r, 2) += 0.5 * (A.at<double>(r, 0) + A.at<double>(r, 1)) - 0.5 - (r == 0 ? roi.x : roi.y);
    cv::Mat warped, mask;
    cv::warpAffine(marker, warped, A, roi.size(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(255));
    cv::warpAffine(cv::Mat(side, side, CV_8UC1, cv::Scalar(255)), mask, A, roi.size(), cv::INTER_NEAREST,
                   cv::BORDER_CONSTANT, cv::Scalar(0));
    warped.copyTo(img(roi), mask);
  }
  return img;
}

}  // namespace hs::capture
