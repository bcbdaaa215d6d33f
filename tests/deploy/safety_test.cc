#include "deploy/safety.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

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
  cfg.max_translation_per_tick = 0.01;
  cfg.max_rotation_per_tick = 1.2;
  SafetyFilter f(cfg);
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

}  // namespace
}  // namespace dq::deploy
