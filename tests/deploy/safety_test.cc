#include "deploy/safety.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>

#include "core/error.h"

#include "core/geometry.h"

namespace dq::deploy {
namespace {

TEST(Safety, ClipsIntoTheShrunkBox) {
  SafetyFilter f;
  TcpPose start;
  start.p = {0.5, 0.38, 0.2};
  f.reset(start);
  TcpPose t = start;
  t.p = {0.5, 0.41, 0.2};  // outside in y by 1 cm; within one tick's translation
  SafetyResult r;
  f.filter(t, &r);
  EXPECT_TRUE(r.clipped);
  EXPECT_NEAR(r.steps[r.n - 1].p.y(), 0.4 - 0.002, 1e-12);
  f.reset(TcpPose{{0.5, 0.1, 0.01}, Eigen::Matrix3d::Identity()});
  t.p = {0.5, 0.1, -0.3};
  f.filter(t, &r);
  EXPECT_TRUE(r.clipped);
  EXPECT_NEAR(r.steps[r.n - 1].p.z(), 0.002, 1e-12);
}

TEST(Safety, LimitsTranslationAndSplitsRotationIntoSmallSteps) {
  SafetyConfig cfg;
  cfg.max_speed = 0.1;           // 0.01 m per tick at 10 Hz
  cfg.max_angular_speed = 12.0;  // 1.2 rad per tick
  SafetyFilter f(cfg, 10);
  TcpPose start;
  start.p = {0.5, 0.0, 0.2};
  f.reset(start);
  TcpPose t;
  t.p = {0.6, 0.0, 0.2};
  t.R = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  SafetyResult r;
  f.filter(t, &r);
  EXPECT_TRUE(r.rate_limited);
  EXPECT_FALSE(r.clipped);
  ASSERT_EQ(r.n, 6);  // ceil(1.0 / (pi/16))
  Eigen::Matrix3d prev = start.R;
  for (int i = 0; i < r.n; ++i) {
    EXPECT_LE(geom::rotation_angle(prev, r.steps[i].R), M_PI / 16 + 1e-9);
    prev = r.steps[i].R;
  }
  EXPECT_NEAR((r.steps[r.n - 1].p - start.p).norm(), 0.01, 1e-12);
  EXPECT_TRUE(r.steps[r.n - 1].R.isApprox(t.R, 1e-9));
  // A rotation beyond the per-tick limit is cut to it.
  t.R = Eigen::AngleAxisd(3.0, Eigen::Vector3d::UnitX()).toRotationMatrix() * t.R;
  f.filter(t, &r);
  EXPECT_TRUE(r.rate_limited);
  EXPECT_NEAR(geom::rotation_angle(f.last().R, Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()).toRotationMatrix()), 1.2, 1e-9);
}

// The limits are speeds: a target 1 m away, filtered for one second of ticks, is approached at
// max_speed (0.2 m/s) and max_angular_speed (0.6 rad/s) whether the loop runs at 10 or at 200 Hz
// (per tick they would be 20x more at 200 Hz).
TEST(Safety, SpeedLimitsDoNotDependOnTheControlRate) {
  SafetyConfig cfg;
  cfg.max_speed = 0.2;
  cfg.max_angular_speed = 0.6;
  for (double hz : {10.0, 200.0}) {
    SafetyFilter f(cfg, hz);
    EXPECT_NEAR(f.max_translation_per_tick(), 0.2 / hz, 1e-15);
    TcpPose start;
    start.p = {0.3, 0.0, 0.2};
    f.reset(start);
    TcpPose t;
    t.p = {0.79, 0.0, 0.2};
    t.R = Eigen::AngleAxisd(3.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    SafetyResult r;
    for (int i = 0; i < static_cast<int>(hz); ++i) {  // one second
      f.filter(t, &r);
      ASSERT_TRUE(r.rate_limited) << hz << " Hz, tick " << i;
    }
    EXPECT_NEAR((f.last().p - start.p).norm(), 0.2, 1e-9) << hz << " Hz";
    EXPECT_NEAR(geom::rotation_angle(start.R, f.last().R), 0.6, 1e-6) << hz << " Hz";
  }
  EXPECT_THROW(SafetyFilter(cfg, 0), UsageError);
}

// A target with a NaN (or an infinity) is refused; the last command stays where it was. The box and
// the rate limit would not stop a NaN: cwiseMax / norm comparisons are false for it.
TEST(Safety, ANonFiniteTargetIsRefused) {
  SafetyFilter f;
  TcpPose start;
  start.p = {0.5, 0.0, 0.2};
  f.reset(start);
  SafetyResult r;
  for (int k = 0; k < 3; ++k) {
    TcpPose t = start;
    t.p[k] = std::nan("");
    EXPECT_THROW(f.filter(t, &r), Error) << k;
    EXPECT_EQ(r.n, 0);
    t = start;
    t.R(k, k) = std::numeric_limits<double>::infinity();
    EXPECT_THROW(f.filter(t, &r), Error) << k;
  }
  EXPECT_TRUE(f.last().p.isApprox(start.p));
  TcpPose ok = start;
  ok.p.x() += 0.01;
  f.filter(ok, &r);
  EXPECT_EQ(r.n, 1);
  EXPECT_TRUE(r.steps[0].p.allFinite());
}

}  // namespace
}  // namespace dq::deploy
