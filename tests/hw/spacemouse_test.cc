// The SpaceMouse input (hw/spacemouse.h) against the emulated spacenavd through the real libspnav:
// the protocol-v1 handshake and the device name, motion and button events as sent, an unplugged
// device and a daemon that goes away; and velocity-mode teleoperation: full deflection moves the
// target at max_speed along the mapped base axis, the dead band, the pause button holds it and
// release continues without a jump, a puck with no event for idle_s stops, the workspace box, a
// twist turns the target about the base axis.
#include "hw/spacemouse.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/error.h"
#include "hw/spacemouse_emulator.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

using testing::wait_for;

bool next(SpaceMouse& m, SpaceMouseEvent* e) {
  return wait_for([&] { return m.poll(e); });
}

TEST(SpaceMouse, EventsThroughLibspnavFromTheEmulatedDaemon) {
  SpacenavdEmulator daemon("SpaceNavigator (test)");
  SpaceMouse mouse(daemon.socket());
  EXPECT_EQ(mouse.protocol(), 1);
  EXPECT_EQ(mouse.device_name(), "SpaceNavigator (test)");
  SpaceMouseEvent e;
  EXPECT_FALSE(mouse.poll(&e));
  ASSERT_TRUE(daemon.motion({10, -20, 350, 0, 5, -7}, 16));
  ASSERT_TRUE(next(mouse, &e));
  EXPECT_EQ(e.kind, SpaceMouseEvent::Kind::kMotion);
  EXPECT_EQ(e.axes, (std::array<int, 6>{10, -20, 350, 0, 5, -7}));
  EXPECT_EQ(e.period_ms, 16);
  ASSERT_TRUE(daemon.button(1, true));
  ASSERT_TRUE(next(mouse, &e));
  EXPECT_EQ(e.kind, SpaceMouseEvent::Kind::kButton);
  EXPECT_EQ(e.button, 1);
  EXPECT_TRUE(e.press);
  ASSERT_TRUE(daemon.button(1, false));
  ASSERT_TRUE(next(mouse, &e));
  EXPECT_FALSE(e.press);
  ASSERT_TRUE(daemon.unplug());
  ASSERT_TRUE(next(mouse, &e));
  EXPECT_EQ(e.kind, SpaceMouseEvent::Kind::kDeviceRemoved);
  daemon.stop();  // the daemon exits: the next poll says so
  EXPECT_THROW(wait_for([&] { return mouse.poll(&e) && false; }), Error);
}

TEST(SpaceMouse, NoDaemonIsOneLine) {
  try {
    SpaceMouse m("/nonexistent/spnav.sock");
    FAIL() << "opened";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/spnav.sock"), std::string::npos) << e.what();
  }
}

SpaceMouseEvent motion(std::array<int, 6> a) {
  SpaceMouseEvent e;
  e.kind = SpaceMouseEvent::Kind::kMotion;
  e.axes = a;
  return e;
}
SpaceMouseEvent press(int b, bool down) {
  SpaceMouseEvent e;
  e.kind = SpaceMouseEvent::Kind::kButton;
  e.button = b;
  e.press = down;
  return e;
}

// Runs `seconds` of 100 Hz ticks, re-sending `axes` every tick (a deflected puck jitters, so it
// keeps sending).
void drive(SpaceMouseTeleop& t, double* now, double seconds, std::array<int, 6> axes) {
  const double dt = 0.01;
  for (int i = 0; i < static_cast<int>(std::lround(seconds / dt)); ++i) {
    *now += dt;
    t.on_event(motion(axes), *now);
    t.update(*now, dt);
  }
}

TEST(SpaceMouseTeleop, VelocityModeWithTheClutch) {
  SpaceMouseTeleopConfig cfg;  // 0.15 m/s, 0.8 rad/s at 350 counts
  const Eigen::Vector3d p0(0.5, 0.0, 0.3);
  SpaceMouseTeleop t(cfg, p0, Eigen::Matrix3d::Identity());
  double now = 0;
  // Full deflection away from the operator (device +z) for 1 s: base +x at 0.15 m/s.
  drive(t, &now, 1.0, {0, 0, 350, 0, 0, 0});
  EXPECT_EQ(t.state(), SpaceMouseTeleop::State::kMoving);
  EXPECT_NEAR(t.target_position().x(), 0.65, 1e-9);
  EXPECT_NEAR(t.target_position().y(), 0.0, 1e-12);
  // Half deflection to the right (device +x) for 1 s: base -y at 0.075 m/s; beyond full scale is full.
  drive(t, &now, 1.0, {175, 0, 0, 0, 0, 0});
  EXPECT_NEAR(t.target_position().y(), -0.075, 1e-9);
  drive(t, &now, 0.5, {0, 3000, 0, 0, 0, 0});  // up (device +y): base +z, clamped to full speed
  EXPECT_NEAR(t.target_position().z(), 0.375, 1e-9);
  // Inside the dead band (5% of 350 = 17.5 counts): nothing moves.
  const Eigen::Vector3d before = t.target_position();
  drive(t, &now, 1.0, {17, -17, 10, 0, 0, 0});
  EXPECT_EQ(t.state(), SpaceMouseTeleop::State::kIdle);
  EXPECT_EQ(t.target_position(), before);
  // The pause button held: the deflection is ignored; released, motion goes on from the held target.
  t.on_event(press(0, true), now);
  drive(t, &now, 1.0, {0, 0, 350, 0, 0, 0});
  EXPECT_EQ(t.state(), SpaceMouseTeleop::State::kPaused);
  EXPECT_EQ(t.target_position(), before);
  t.on_event(press(0, false), now);
  drive(t, &now, 0.01, {0, 0, 350, 0, 0, 0});
  EXPECT_NEAR((t.target_position() - before).norm(), 0.0015, 1e-9);  // one tick's step, no jump
  // No event for longer than idle_s (the puck held still, or the daemon quiet): the target stops.
  const Eigen::Vector3d held = t.target_position();
  for (int i = 0; i < 50; ++i) {
    now += 0.01;
    t.update(now, 0.01);
  }
  EXPECT_EQ(t.state(), SpaceMouseTeleop::State::kIdle);
  EXPECT_NEAR((t.target_position() - held).norm(), 0.15 * 0.2, 0.15 * 0.011);  // moved until idle_s, then stopped
  // The workspace box: pushing forward for 10 s ends at box_max.x.
  drive(t, &now, 10.0, {0, 0, 350, 0, 0, 0});
  EXPECT_DOUBLE_EQ(t.target_position().x(), cfg.box_max.x());
  EXPECT_TRUE(t.clipped());
  // A twist about the device's up axis (ry) for 1 s: yaw about base +z at 0.8 rad/s.
  SpaceMouseTeleop r(cfg, p0, Eigen::Matrix3d::Identity());
  now = 0;
  drive(r, &now, 1.0, {0, 0, 0, 0, 350, 0});
  const Eigen::AngleAxisd aa(r.target_rotation());
  EXPECT_NEAR(aa.angle(), 0.8, 1e-9);
  EXPECT_NEAR(aa.axis().z(), 1.0, 1e-9);
  EXPECT_EQ(r.target_position(), p0);
  // The device unplugged: lost, until reset.
  r.on_event(SpaceMouseEvent{SpaceMouseEvent::Kind::kDeviceRemoved}, now);
  r.update(now + 0.01, 0.01);
  EXPECT_EQ(r.state(), SpaceMouseTeleop::State::kLost);
}

}  // namespace
}  // namespace dq::hw
