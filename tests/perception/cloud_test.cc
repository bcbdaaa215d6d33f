#include "perception/cloud.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/perception/scene.h"

namespace dq::perception {
namespace {

TEST(Backproject, PinholeGeometryAndColour) {
  episode::CameraInfo c;
  c.name = "c";
  c.width = 4;
  c.height = 3;
  c.K = {100, 0, 1.5, 0, 200, 1.0, 0, 0, 1};
  cv::Mat depth(3, 4, CV_16UC1, cv::Scalar(0)), color(3, 4, CV_8UC3, cv::Scalar(0, 0, 0));
  depth.at<uint16_t>(2, 3) = 1500;  // u=3, v=2, 1.5 m
  color.at<cv::Vec3b>(2, 3) = cv::Vec3b(255, 0, 51);  // BGR
  depth.at<uint16_t>(0, 0) = 50;  // 5 cm: closer than min depth, dropped
  PointCloud p = backproject(depth, color, c);
  ASSERT_EQ(p.size(), 1);
  EXPECT_FLOAT_EQ(p.xyz(0, 0), (3 - 1.5f) / 100 * 1.5f);
  EXPECT_FLOAT_EQ(p.xyz(0, 1), (2 - 1.0f) / 200 * 1.5f);
  EXPECT_FLOAT_EQ(p.xyz(0, 2), 1.5f);
  EXPECT_FLOAT_EQ(p.rgb(0, 0), 0.2f);  // R
  EXPECT_FLOAT_EQ(p.rgb(0, 2), 1.0f);  // B
  EXPECT_THROW(backproject(cv::Mat(2, 2, CV_16UC1), cv::Mat(), c), Error);
}

TEST(EpisodeCloud, TwoCamerasMergeOntoTheSamePlaneInTheBaseFrame) {
  using testing::look_at_camera;
  auto a = look_at_camera("a", {1.0, -0.6, 0.7}, {0.3, 0, 0}, 64, 48);
  auto b = look_at_camera("b", {-0.4, 0.7, 0.9}, {0.3, 0, 0}, 64, 48);
  std::vector<PointCloud> parts;
  for (auto* c : {&a, &b}) {
    cv::Mat d, col;
    testing::render_plane(*c, &d, &col);
    PointCloud p = backproject(d, col, *c);
    ASSERT_GT(p.size(), 1000);
    transform_in_place(p, c->base_T_cam);
    parts.push_back(p);
  }
  PointCloud all = concat(parts);
  // Every point lies on z = 0 up to the 1 mm depth quantisation (scaled by the slant).
  EXPECT_LT(all.xyz.col(2).cwiseAbs().maxCoeff(), 0.004f);
  Box box;
  box.min = {0.0f, -0.2f, -0.01f};
  box.max = {0.6f, 0.2f, 0.01f};
  PointCloud c = crop(all, box);
  EXPECT_GT(c.size(), 0);
  EXPECT_LT(c.size(), all.size());
  for (int64_t i = 0; i < c.size(); ++i) EXPECT_TRUE(box.contains(c.xyz.row(i).transpose()));
}

// The control loop's reuse-buffer path gives frames_cloud()'s points (to float rounding of the
// transform), in the same order, and a second call reuses the buffer.
TEST(FramesCloudInto, MatchesFramesCloudAndReusesItsBuffer) {
  using testing::look_at_camera;
  std::vector<episode::CameraInfo> infos = {look_at_camera("a", {1.0, -0.6, 0.7}, {0.3, 0, 0}, 64, 48),
                                            look_at_camera("b", {-0.4, 0.7, 0.9}, {0.3, 0, 0}, 64, 48)};
  for (auto& c : infos) c.has_depth = true;
  std::vector<episode::CameraFrame> frames(2);
  for (int i = 0; i < 2; ++i) testing::render_plane(infos[i], &frames[i].depth, &frames[i].color);
  Box box;
  box.min = {0.0f, -0.2f, -0.01f};
  box.max = {0.6f, 0.2f, 0.01f};
  for (int stride : {1, 2}) {
    BackprojectOptions opt;
    opt.stride = stride;
    PointCloud ref = frames_cloud(frames, infos, box, opt);
    ASSERT_GT(ref.size(), 100);
    CloudBuffer buf;
    buf.reserve(CloudBuffer::max_points(infos, opt));
    EXPECT_EQ(buf.capacity(), 2 * ((48 + stride - 1) / stride) * ((64 + stride - 1) / stride));
    const float* storage = buf.xyz.data();
    for (int rep = 0; rep < 2; ++rep) {
      frames_cloud_into(frames, infos, box, opt, {}, &buf);
      EXPECT_EQ(buf.xyz.data(), storage) << "reused, not reallocated";
      // Points within a rounding of the crop border may fall on either side; all others match.
      ASSERT_NEAR(static_cast<double>(buf.n), static_cast<double>(ref.size()), 2.0);
      int64_t n = std::min<int64_t>(buf.n, ref.size());
      int64_t same = 0;
      for (int64_t i = 0; i < n; ++i)
        same += (buf.xyz.row(i) - ref.xyz.row(i)).cwiseAbs().maxCoeff() < 1e-5f && buf.rgb.row(i) == ref.rgb.row(i);
      EXPECT_GE(same, n - 2);
    }
    // Only camera 1.
    PointCloud ref1 = frames_cloud(frames, infos, box, opt, {1});
    frames_cloud_into(frames, infos, box, opt, {1}, &buf);
    EXPECT_NEAR(static_cast<double>(buf.n), static_cast<double>(ref1.size()), 2.0);
  }
  // Too small a buffer grows (allocating) rather than overflowing.
  CloudBuffer small;
  small.reserve(10);
  frames_cloud_into(frames, infos, box, {}, {}, &small);
  EXPECT_GT(small.n, 10);
  EXPECT_THROW(frames_cloud_into({frames[0]}, infos, box, {}, {}, &small), Error);
}

}  // namespace
}  // namespace dq::perception
