#include "calib/board.h"

#include <fmt/format.h>

#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/internal/aruco.h"
#include "core/error.h"

namespace dq::calib {

namespace internal {

cv::Ptr<cv::aruco::Dictionary> dictionary(const std::string& name) {
  static const std::map<std::string, int> kNames = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},   {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_5X5_50", cv::aruco::DICT_5X5_50},   {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},   {"DICT_6X6_250", cv::aruco::DICT_6X6_250},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
  auto it = kNames.find(name);
  if (it == kNames.end()) {
    std::string known;
    for (const auto& [k, v] : kNames) known += (known.empty() ? "" : ", ") + k;
    throw dq::Error(fmt::format("unknown ArUco dictionary '{}' (known: {})", name, known));
  }
  return cv::aruco::getPredefinedDictionary(it->second);
}

cv::Ptr<cv::aruco::CharucoBoard> charuco(const BoardSpec& b) {
  return cv::aruco::CharucoBoard::create(b.squares_x, b.squares_y, static_cast<float>(b.square_m),
                                         static_cast<float>(b.marker_m), dictionary(b.dictionary));
}

}  // namespace internal

nlohmann::json to_json(const BoardSpec& b) {
  return {{"type", "charuco"},       {"squares_x", b.squares_x}, {"squares_y", b.squares_y},
          {"square_m", b.square_m},  {"marker_m", b.marker_m},   {"dictionary", b.dictionary}};
}

BoardSpec board_from_json(const nlohmann::json& j, const std::string& where) {
  BoardSpec b;
  try {
    if (j.value("type", std::string("charuco")) != "charuco")
      throw dq::Error(where, fmt::format("board type '{}': only 'charuco' is supported", j.value("type", "")));
    b.squares_x = j.at("squares_x").get<int>();
    b.squares_y = j.at("squares_y").get<int>();
    b.square_m = j.at("square_m").get<double>();
    b.marker_m = j.at("marker_m").get<double>();
    b.dictionary = j.at("dictionary").get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    throw dq::Error(where, std::string("board: ") + e.what());
  }
  if (b.squares_x < 3 || b.squares_y < 3)
    throw dq::Error(where, fmt::format("board: {}x{} squares, needs at least 3x3", b.squares_x, b.squares_y));
  if (!(b.square_m > 0) || !(b.marker_m > 0) || b.marker_m >= b.square_m)
    throw dq::Error(where, fmt::format("board: square {} m, marker {} m: need 0 < marker < square", b.square_m,
                                       b.marker_m));
  internal::dictionary(b.dictionary);  // validates the name
  int markers = (b.squares_x * b.squares_y) / 2;
  int dict_size = internal::dictionary(b.dictionary)->bytesList.rows;
  if (markers > dict_size)
    throw dq::Error(where, fmt::format("board: {} markers do not fit dictionary {} ({} markers)", markers,
                                       b.dictionary, dict_size));
  return b;
}

std::vector<Eigen::Vector3d> board_corners(const BoardSpec& b) {
  auto board = internal::charuco(b);
  std::vector<Eigen::Vector3d> v;
  for (const auto& c : board->chessboardCorners) v.emplace_back(c.x, c.y, c.z);
  return v;
}

cv::Mat board_image(const BoardSpec& b, int px_per_square, int margin_px) {
  auto board = internal::charuco(b);
  cv::Mat img;
  board->draw(cv::Size(b.squares_x * px_per_square + 2 * margin_px, b.squares_y * px_per_square + 2 * margin_px), img,
              margin_px, 1);
  return img;
}

Detection detect(const cv::Mat& color, const BoardSpec& b, const std::array<double, 9>& K,
                 const std::vector<double>& dist) {
  Detection out;
  if (color.empty()) return out;
  cv::Mat grey;
  if (color.channels() == 3)
    cv::cvtColor(color, grey, cv::COLOR_BGR2GRAY);
  else
    grey = color;
  auto board = internal::charuco(b);
  auto params = cv::aruco::DetectorParameters::create();
  std::vector<std::vector<cv::Point2f>> mcorners, rejected;
  std::vector<int> mids;
  cv::aruco::detectMarkers(grey, board->dictionary, mcorners, mids, params, rejected);
  out.markers = static_cast<int>(mids.size());
  if (mids.empty()) return out;
  cv::Mat Km(3, 3, CV_64F);
  for (int i = 0; i < 9; ++i) Km.at<double>(i / 3, i % 3) = K[i];
  cv::Mat D = dist.empty() ? cv::Mat() : cv::Mat(dist).clone();
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(mcorners, mids, grey, board, corners, ids, Km, D, 2);
  out.corners = std::move(corners);
  out.ids = std::move(ids);
  return out;
}

}  // namespace dq::calib
