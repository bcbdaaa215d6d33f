// The target that builds tests/testing/pch.h once for every test executable (tests/CMakeLists.txt).
// Its own test checks that the header's main third-party pieces are usable as the tests use them.
#include "tests/testing/pch.h"

TEST(TestingPch, HeadersUsable) {
  const nlohmann::json j = {{"a", 1}};
  const Eigen::Vector3f v(1, 2, 3);
  const cv::Mat m(2, 3, CV_8UC1, cv::Scalar(7));
  EXPECT_EQ(fmt::format("{}{}{}", j.at("a").get<int>(), v.sum(), static_cast<int>(m.at<unsigned char>(1, 2))), "167");
}
