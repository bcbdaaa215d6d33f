// VR-controller teleoperation (hw/xr_teleop.h): the XR frame in the robot base, relative scaled
// motion, the pause clutch without a jump, rate and workspace limits, stale and lost streams; and
// the message parser refusing malformed input.
#include "hw/xr_teleop.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace dq::hw {
namespace {

const Eigen::Vector3d kStart(0.5, 0.0, 0.3);

XrFrame frame(const Eigen::Vector3d& p, bool pause = false, const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity()) {
  XrFrame f;
  f.p = p;
  f.q = q;
  f.pressed = {false, pause};
  f.values = {0, pause ? 1.0 : 0.0};
  return f;
}

// Drives the teleop at 100 Hz for `ticks` ticks with the controller at p (one frame per tick).
struct Driver {
  XrTeleop tele;
  double now = 0;
  explicit Driver(XrTeleopConfig c = {}) : tele(c, kStart, Eigen::Matrix3d::Identity()) {}
  void run(const Eigen::Vector3d& p, int ticks, bool pause = false, const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity()) {
    for (int i = 0; i < ticks; ++i) {
      now += 0.01;
      tele.on_frame(frame(p, pause, q), now);
      tele.update(now, 0.01);
    }
  }
};

TEST(XrTeleop, XrAxesMapToTheBaseAndMotionIsRelativeAndScaled) {
  XrTeleopConfig c;
  c.scale = 0.5;
  Driver d(c);
  const Eigen::Vector3d c0(0.1, 1.2, -0.3);  // wherever the controller is at the start
  d.run(c0, 1);
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kFollowing);
  EXPECT_TRUE(d.tele.target_position().isApprox(kStart));  // no jump at the start
  // 10 cm forward in XR (-Z), 4 cm right (+X), 6 cm up (+Y) -> base +x 5 cm, -y 2 cm, +z 3 cm at scale 0.5.
  d.run(c0 + Eigen::Vector3d(0.04, 0.06, -0.10), 100);
  EXPECT_TRUE((d.tele.target_position() - (kStart + Eigen::Vector3d(0.05, -0.02, 0.03))).norm() < 1e-9)
      << d.tele.target_position().transpose();
}

TEST(XrTeleop, RotationAboutXrUpTurnsTheTcpAboutBaseZ) {
  Driver d;
  d.run(Eigen::Vector3d::Zero(), 1);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(30 * M_PI / 180, Eigen::Vector3d::UnitY()));
  d.run(Eigen::Vector3d::Zero(), 100, false, q);
  const Eigen::Matrix3d want = Eigen::AngleAxisd(30 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_LT((d.tele.target_rotation() - want).norm(), 1e-9);
}

TEST(XrTeleop, PauseHoldsAndReleaseReReferencesWithoutAJump) {
  Driver d;
  d.run(Eigen::Vector3d::Zero(), 1);
  d.run(Eigen::Vector3d(0, 0, -0.05), 50);  // base +x 5 cm
  const Eigen::Vector3d held = d.tele.target_position();
  EXPECT_NEAR(held.x(), kStart.x() + 0.05, 1e-9);
  // Pause held while the operator moves the controller back 30 cm: the target holds.
  d.run(Eigen::Vector3d(0, 0, 0.25), 40, true);
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kPaused);
  EXPECT_TRUE(d.tele.target_position().isApprox(held));
  // Released there: no jump; the motion from then on is relative to the new controller pose.
  d.run(Eigen::Vector3d(0, 0, 0.25), 1);
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kFollowing);
  EXPECT_LT((d.tele.target_position() - held).norm(), 1e-12);
  d.run(Eigen::Vector3d(0, 0, 0.22), 50);  // 3 cm forward
  EXPECT_NEAR(d.tele.target_position().x(), held.x() + 0.03, 1e-9);
}

TEST(XrTeleop, RateAndWorkspaceLimits) {
  XrTeleopConfig c;
  Driver d(c);
  d.run(Eigen::Vector3d::Zero(), 1);
  // A 1 m jump of the controller: the target moves max_speed x dt per tick, then stops at the box.
  d.run(Eigen::Vector3d(0, 0, -1.0), 1);
  EXPECT_NEAR((d.tele.target_position() - kStart).norm(), c.max_speed * 0.01, 1e-12);
  d.run(Eigen::Vector3d(0, 0, -1.0), 500);
  EXPECT_NEAR(d.tele.target_position().x(), c.box_max.x(), 1e-12);
  EXPECT_TRUE(d.tele.clipped());
  // A fast turn is limited to max_angular_speed x dt per tick.
  Driver r(c);
  r.run(Eigen::Vector3d::Zero(), 1);
  r.run(Eigen::Vector3d::Zero(), 1, false, Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitY())));
  EXPECT_NEAR(Eigen::AngleAxisd(r.tele.target_rotation()).angle(), c.max_angular_speed * 0.01, 1e-9);
}

TEST(XrTeleop, StaleStreamHoldsAndLostStreamStaysLostUntilReset) {
  XrTeleopConfig c;
  Driver d(c);
  d.run(Eigen::Vector3d::Zero(), 1);
  d.run(Eigen::Vector3d(0, 0, -0.05), 50);
  const Eigen::Vector3d held = d.tele.target_position();
  // No frames for 0.2 s (> stale_s): held.
  for (int i = 0; i < 20; ++i) {
    d.now += 0.01;
    d.tele.update(d.now, 0.01);
  }
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kStale);
  EXPECT_TRUE(d.tele.target_position().isApprox(held));
  // Frames return from a controller that moved meanwhile: no jump (re-referenced).
  d.run(Eigen::Vector3d(0, 0, 0.3), 1);
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kFollowing);
  EXPECT_LT((d.tele.target_position() - held).norm(), 1e-12);
  // No frames for 0.6 s (> lost_s): lost, and frames do not revive it.
  for (int i = 0; i < 60; ++i) {
    d.now += 0.01;
    d.tele.update(d.now, 0.01);
  }
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kLost);
  d.run(Eigen::Vector3d(0, 0, 0.1), 10);
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kLost);
  d.tele.reset(kStart, Eigen::Matrix3d::Identity());
  d.run(Eigen::Vector3d(0, 0, 0.1), 1);
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kFollowing);
}

// A frame near the largest double with a base_R that mixes axes overflows once rotated (inf - inf:
// NaN), and a NaN passes the box clamp and the rate limit (their comparisons are false for it).
// Such a frame is not followed: the target holds, finite and in the box, and the next good frame
// takes over without a jump. (The parser refuses these values; a frame made in code may not be.)
TEST(XrTeleop, AnOverflowingPoseWithARotatedBaseRHoldsTheTarget) {
  XrTeleopConfig c;
  c.base_R_xr = Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()).toRotationMatrix() * c.base_R_xr;
  Driver d(c);
  for (double v : {1.7e308, -1.7e308}) {
    d.run(Eigen::Vector3d(v, v, v), 3);
    d.run(Eigen::Vector3d(v, -v, 0.5 * v), 3);
    EXPECT_TRUE(d.tele.target_position().allFinite()) << d.tele.target_position().transpose();
    EXPECT_TRUE(d.tele.target_rotation().allFinite());
    EXPECT_LT((d.tele.target_position() - kStart).norm(), 1e-12);
  }
  EXPECT_GE(d.tele.rejected(), 12);
  d.run(Eigen::Vector3d(0.0, 1.0, 0.0), 1);  // a good frame: re-referenced, no jump
  EXPECT_EQ(d.tele.state(), XrTeleop::State::kFollowing);
  EXPECT_LT((d.tele.target_position() - kStart).norm(), 1e-12);
  d.run(Eigen::Vector3d(0.0, 1.0, -0.01), 10);  // then it follows
  EXPECT_GT((d.tele.target_position() - kStart).norm(), 0.005);
  EXPECT_TRUE(d.tele.target_position().allFinite());
}

TEST(XrMessage, ParsesTheSchemaAndRefusesEverythingElse) {
  const XrFrame f = parse_xr_message(
      R"({"v": 1, "t": 3.5, "pose": [0.1, 1.2, -0.3, 0, 0, 0, 1], "buttons": [{"pressed": false, "value": 0}, {"pressed": true, "value": 1}], "axes": [0.5, -0.5]})");
  EXPECT_DOUBLE_EQ(f.t, 3.5);
  EXPECT_TRUE(f.p.isApprox(Eigen::Vector3d(0.1, 1.2, -0.3)));
  EXPECT_TRUE(f.button(1));
  EXPECT_FALSE(f.button(0));
  EXPECT_FALSE(f.button(7));
  EXPECT_EQ(f.axes.size(), 2u);
  auto why = [](const std::string& m) -> std::string {
    try {
      parse_xr_message(m);
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), "xr message");
      return e.what();
    }
    return "accepted";
  };
  EXPECT_NE(why(std::string(5000, ' ')).find("more than"), std::string::npos);
  EXPECT_NE(why("{not json").find("not JSON"), std::string::npos);
  EXPECT_NE(why(R"({"v": 2, "pose": [0,0,0,0,0,0,1]})").find("version"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1})").find("'pose'"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1, "pose": [0,0,0,0,0,0]})").find("'pose'"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1, "pose": [0,0,"x",0,0,0,1]})").find("not a number"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1, "pose": [0,0,0,0,0,0,2]})").find("norm"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1, "pose": [0,0,0,0,0,0,1], "buttons": [{"value": 1}]})").find("pressed"), std::string::npos);
  EXPECT_NE(why(R"([1, 2])").find("object"), std::string::npos);
  // Finite but huge: a pose beyond 100 m of the origin (1.7e308 would overflow once rotated).
  EXPECT_NE(why(R"({"v": 1, "pose": [1.7e308, 0, 0, 0, 0, 0, 1]})").find("out of range"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1, "pose": [0, -101, 0, 0, 0, 0, 1]})").find("out of range"), std::string::npos);
  EXPECT_NE(why(R"({"v": 1, "pose": [0, 0, 0, 0, 0, 0, 1], "axes": [1e300]})").find("out of range"), std::string::npos);
  EXPECT_EQ(why(R"({"v": 1, "pose": [0, 99, 0, 0, 0, 0, 1]})"), "accepted");
  EXPECT_FALSE(f.hand.has_value());

  // Hand tracking: 25 joints and the handedness.
  auto hand_msg = [](int n, const std::string& side) {
    std::string joints;
    for (int i = 0; i < n; ++i) joints += (i ? "," : "") + std::string("[") + std::to_string(0.01 * i) + ", 1.0, -0.3]";
    return R"({"v": 1, "pose": [0,0,0,0,0,0,1], "hand": {"handedness": ")" + side + R"(", "joints": [)" + joints + "]}}";
  };
  const XrFrame h = parse_xr_message(hand_msg(25, "left"));
  ASSERT_TRUE(h.hand.has_value());
  EXPECT_FALSE(h.hand->right);
  EXPECT_TRUE(h.hand->joints[24].isApprox(Eigen::Vector3d(0.24, 1.0, -0.3)));
  EXPECT_LT(hand_msg(25, "right").size(), 4096u);  // fits the message limit
  EXPECT_NE(why(hand_msg(24, "right")).find("25"), std::string::npos);
  EXPECT_NE(why(hand_msg(25, "both")).find("handedness"), std::string::npos);
  std::string huge_hand = hand_msg(25, "right");
  huge_hand.replace(huge_hand.find("1.0"), 3, "1.7e308");
  EXPECT_NE(why(huge_hand).find("out of range"), std::string::npos);
}

}  // namespace
}  // namespace dq::hw
