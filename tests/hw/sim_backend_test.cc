// The simulated backend: capture into reused images (rendered on the camera thread), the
// robot state into a reused struct, determinism, and real-time pacing.
#include <gtest/gtest.h>

#include <chrono>

#include <opencv2/core.hpp>

#include "core/error.h"
#include "hw/backend.h"

namespace dq::hw {
namespace {

std::unique_ptr<Backend> make(bool realtime, uint64_t seed = 3) {
  SimBackendOptions o;
  o.task = "pick_place";
  o.seed = seed;
  o.width = 64;
  o.height = 48;
  o.control_hz = 50;
  o.realtime = realtime;
  return make_sim_backend(o);
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(SimBackend, CapturesIntoTheSameImagesAndStateEveryTick) {
  auto b = make(false);
  std::vector<episode::CameraFrame> frames;
  double stamp = -1;
  b->capture(frames, &stamp);
  ASSERT_EQ(frames.size(), b->describe().cameras.size());
  const uchar* c0 = frames[0].color.data;
  const uchar* d0 = frames[1].depth.data;
  EXPECT_GT(cv::countNonZero(frames[0].depth), 64 * 48 / 2);
  RobotState s;
  b->read_state(s);
  const double* j0 = s.joints.data();
  EXPECT_EQ(s.joints.size(), b->state().joints.size());
  EXPECT_EQ(s.tcp, b->state().tcp);
  // Move the arm for a few ticks: the images change, the buffers stay.
  cv::Mat first = frames[0].color.clone();
  auto tcp = s.tcp;
  for (int t = 0; t < 10; ++t) {
    tcp[2] += 0.01;
    b->command({tcp}, s.hand);
    b->advance();
    double st2 = 0;
    b->capture(frames, &st2);
    EXPECT_GT(st2, stamp);
    stamp = st2;
    b->read_state(s);
  }
  EXPECT_EQ(frames[0].color.data, c0);
  EXPECT_EQ(frames[1].depth.data, d0);
  EXPECT_EQ(s.joints.data(), j0);
  EXPECT_FALSE(same(first, frames[0].color)) << "the camera thread renders the state after advance()";
}

TEST(SimBackend, SameSeedAndCommandsGiveTheSameImages) {
  auto a = make(false, 9), b = make(false, 9);
  std::vector<episode::CameraFrame> fa, fb;
  RobotState s;
  a->read_state(s);
  auto tcp = s.tcp;
  for (int t = 0; t < 5; ++t) {
    a->capture(fa, nullptr);
    b->capture(fb, nullptr);
    for (size_t c = 0; c < fa.size(); ++c) {
      EXPECT_TRUE(same(fa[c].color, fb[c].color)) << "tick " << t;
      EXPECT_TRUE(same(fa[c].depth, fb[c].depth)) << "tick " << t;
    }
    tcp[1] += 0.01;
    a->command({tcp}, s.hand);
    b->command({tcp}, s.hand);
    a->advance();
    b->advance();
  }
}

// Pacing: with realtime on, advance() ends at the period boundaries, so ticks cannot run
// faster than the control rate (a lower bound: sleep_until never returns early).
TEST(SimBackend, RealtimePacingHoldsTheControlRate) {
  auto b = make(true);
  std::vector<episode::CameraFrame> frames;
  b->capture(frames, nullptr);  // the first period starts here
  auto t0 = std::chrono::steady_clock::now();
  for (int t = 0; t < 10; ++t) {
    b->advance();
    b->capture(frames, nullptr);
  }
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(s, 9 * 0.02);  // the first boundary is one period after the first capture
}

TEST(SimBackend, SafeStopHoldsTheArm) {
  auto b = make(false);
  RobotState s;
  b->read_state(s);
  b->safe_stop();
  EXPECT_TRUE(b->stopped());
  auto tcp = s.tcp;
  tcp[2] += 0.1;
  for (int t = 0; t < 10; ++t) {
    b->command({tcp}, s.hand);
    b->advance();
  }
  RobotState e;
  b->read_state(e);
  EXPECT_NEAR(e.tcp[2], s.tcp[2], 0.01);
}

TEST(SimBackend, ReportsACalibrationsExtrinsicsWhenGiven) {
  SimBackendOptions o;
  o.width = 64;
  o.height = 48;
  o.allow_egl = false;
  const episode::Meta truth = make_sim_backend(o)->describe();
  ASSERT_FALSE(truth.cameras.empty());
  for (const auto& c : truth.cameras) {
    auto T = c.base_T_cam;
    T[3] += 0.004;  // a calibration 4 mm off in x
    o.base_T_cam[c.name] = T;
  }
  o.calibration = {{"dir", "cal/run1"}, {"sha256", "abc"}};
  const episode::Meta m = make_sim_backend(o)->describe();
  for (size_t i = 0; i < m.cameras.size(); ++i) {
    EXPECT_NEAR(m.cameras[i].base_T_cam[3], truth.cameras[i].base_T_cam[3] + 0.004, 1e-15);
    EXPECT_EQ(m.cameras[i].base_T_cam[7], truth.cameras[i].base_T_cam[7]);
  }
  EXPECT_EQ(m.extra["calibration"]["sha256"], "abc");
  // A camera the calibration does not cover is an error, not the truth in disguise.
  o.base_T_cam.erase(truth.cameras[0].name);
  EXPECT_THROW(make_sim_backend(o), Error);
}

}  // namespace
}  // namespace dq::hw
