// dq/calib internal: the OpenCV aruco objects of a BoardSpec.
#pragma once
#include <opencv2/aruco/charuco.hpp>

#include "calib/board.h"

namespace dq::calib::internal {

cv::Ptr<cv::aruco::Dictionary> dictionary(const std::string& name);  // throws dq::Error for an unknown name
cv::Ptr<cv::aruco::CharucoBoard> charuco(const BoardSpec& b);

}  // namespace dq::calib::internal
