// dq/calib: the calibration target — a ChArUco board (a chessboard whose white squares carry
// ArUco markers), its geometry, its image (to print, or as the simulated board's texture) and its
// detection in a colour image (OpenCV 4.6 aruco).
#pragma once
#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace dq::calib {

struct BoardSpec {
  int squares_x = 7, squares_y = 5;  // chessboard squares; (x-1)*(y-1) inner corners
  double square_m = 0.05;            // square side (m)
  double marker_m = 0.037;           // marker side (m)
  std::string dictionary = "DICT_4X4_50";
  int num_corners() const { return (squares_x - 1) * (squares_y - 1); }
  double width_m() const { return squares_x * square_m; }
  double height_m() const { return squares_y * square_m; }
};
nlohmann::json to_json(const BoardSpec& b);
// Throws dq::Error(where, ...) on a missing/invalid field (sizes, unknown dictionary).
BoardSpec board_from_json(const nlohmann::json& j, const std::string& where);

// The board's inner corners in the board frame (metres, z = 0), indexed by ChArUco corner id.
std::vector<Eigen::Vector3d> board_corners(const BoardSpec& b);

// The board as an 8-bit grey image: `px_per_square` pixels per square and a white margin of
// `margin_px` on every side (so the squares cover exactly the inner
// (squares_x*px) x (squares_y*px) pixels).
cv::Mat board_image(const BoardSpec& b, int px_per_square, int margin_px);

struct Detection {
  std::vector<int> ids;                // ChArUco corner ids
  std::vector<cv::Point2f> corners;    // pixel positions (OpenCV convention: pixel centres at integers)
  int markers = 0;                     // ArUco markers found
  int size() const { return static_cast<int>(ids.size()); }
};
// Detects the board's markers and interpolates its corners (with the intrinsics, sub-pixel refined).
// K row-major 3x3, dist plumb-bob (may be empty). Returns an empty detection when the board is not seen.
Detection detect(const cv::Mat& color, const BoardSpec& b, const std::array<double, 9>& K,
                 const std::vector<double>& dist);

}  // namespace dq::calib
