// The rig file (hw/rig.h): parsing with errors naming the key; the device check against emulated
// peers (a ROHand and a gForce glove on pseudo-terminals, a SpaceMouse's spacenavd on a socket),
// devices without a driver reported as failed (`dq rig check` itself: tests/cli/rig_check_test.cc).
#include "hw/rig.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <thread>

#include "core/error.h"
#include "hw/glove_emulator.h"
#include "hw/rohand_emulator.h"
#include "hw/spacemouse_emulator.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

std::string error_of(const std::string& text) {
  try {
    parse_rig(text, "rig.yaml");
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "rig.yaml");
    return e.what();
  }
  return "";
}

TEST(Rig, ParsesEveryPartAndRefusesBadKeys) {
  const Rig r = parse_rig(R"(backend: real
calibration: calib/20261217T000000Z
control_hz: 15
arm: {driver: flexiv, serial: Rizon4-062077}
hand: {driver: rohand, port: /dev/ttyUSB0, node: 3}
glove: {driver: gforce, port: /dev/ttyACM0}
cameras:
  - {name: global_left, serial: "750612070851"}
  - {name: global_right, driver: realsense, serial: "104122061850"}
)",
                          "rig.yaml");
  EXPECT_EQ(r.backend, "real");
  EXPECT_EQ(r.control_hz, 15);
  ASSERT_TRUE(r.hand.has_value());
  EXPECT_EQ(r.hand->node, 3);
  EXPECT_EQ(r.hand->baud, 115200);
  EXPECT_FALSE(r.vr.has_value());
  ASSERT_EQ(r.cameras.size(), 2u);
  EXPECT_EQ(r.cameras[0].serial, "750612070851");
  EXPECT_EQ(r.cameras[0].driver, "realsense");
  EXPECT_EQ(parse_rig("backend: sim\nvr: {driver: webxr, port: 8443}\n", "rig.yaml").vr->port, "8443");
  const Rig s = parse_rig("backend: sim\n", "rig.yaml");
  EXPECT_EQ(s.sim.width, 640);
  EXPECT_TRUE(s.sim.wrist);

  EXPECT_NE(error_of("backend: sim\nsim: {width: 320, bogus: 1}\n").find("sim.bogus"), std::string::npos);
  EXPECT_NE(error_of("backend: sim\nhand: {driver: rohand, port: /dev/x, node: two}\n").find("hand.node"), std::string::npos);
  EXPECT_NE(error_of("backend: real\ncameras: [{serial: '1'}]\n").find("cameras[0]: 'name' missing"), std::string::npos);
  EXPECT_NE(error_of("backend: real\ncameras: [{name: a}, {name: a}]\n").find("repeats"), std::string::npos);
  EXPECT_NE(error_of("backend: real\nhand: {driver: schunk, port: /dev/x}\n").find("driver 'schunk' unknown"),
            std::string::npos);
  EXPECT_NE(error_of("backend: real\nhand: {driver: rohand}\n").find("hand: 'port' missing"), std::string::npos);
  EXPECT_NE(error_of("backend: moon\n").find("backend 'moon'"), std::string::npos);
  EXPECT_NE(error_of("sim: {}\n").find("backend: missing"), std::string::npos);
  EXPECT_NE(error_of("backend: sim\ncontrol_hz: -1\n").find("control_hz"), std::string::npos);
  EXPECT_NE(error_of("backend: real\n").find("names no device"), std::string::npos);
  const Rig b = parse_rig("backend: sim\nsafety: {box_min: [0.3, -0.2, 0.05], box_max: [0.7, 0.2, 0.5]}\n", "rig.yaml");
  ASSERT_TRUE(b.safety.has_value());
  EXPECT_EQ(b.safety->box_max[2], 0.5);
  EXPECT_EQ(b.safety->max_speed, 0.25);
  EXPECT_NE(error_of("backend: sim\nsafety: {box_min: [0.3, -0.2], box_max: [0.7, 0.2, 0.5]}\n").find("[x, y, z]"), std::string::npos);
  EXPECT_NE(error_of("backend: sim\nsafety: {box_min: [0.9, -0.2, 0], box_max: [0.7, 0.2, 0.5]}\n").find("box_min[0]"), std::string::npos);
  EXPECT_NE(error_of("backend: sim\nsafety: {box: 1}\n").find("safety.box"), std::string::npos);
  EXPECT_EQ(parse_rig("backend: real\ncameras: [{name: a, source: rec/a.bag}]\n", "rig.yaml").cameras[0].source, "rec/a.bag");
  EXPECT_NE(error_of("backend: real\ncameras: [{name: a, source: data/ep_000003}]\n").find("a RealSense recording (.bag)"),
            std::string::npos);
}

// The arm inputs' frames: base_R, 9 numbers row by row, orthonormal, with the determinant of the
// input's handedness (WebXR right-handed: +1; libspnav left-handed: -1); scale for the controller.
TEST(Rig, TheArmInputsFramesAreCheckedMatrices) {
  const Rig r = parse_rig("backend: sim\nvr: {driver: webxr, base_R: [0, -1, 0, 0, 0, 1, -1, 0, 0], scale: 0.5}\n", "rig.yaml");
  EXPECT_EQ(r.vr->base_R, (std::vector<double>{0, -1, 0, 0, 0, 1, -1, 0, 0}));
  EXPECT_EQ(r.vr->scale, 0.5);
  EXPECT_TRUE(parse_rig("backend: sim\nvr: {driver: webxr}\n", "rig.yaml").vr->base_R.empty());
  const Rig m = parse_rig("backend: sim\nspacemouse: {driver: spnav, base_R: [1, 0, 0, 0, 0, 1, 0, 1, 0]}\n", "rig.yaml");
  EXPECT_EQ(m.spacemouse->base_R.size(), 9u);
  EXPECT_NE(error_of("backend: sim\nvr: {driver: webxr, base_R: [1, 0, 0, 0, 1, 0]}\n").find("vr: base_R has 6 numbers"),
            std::string::npos);
  EXPECT_NE(error_of("backend: sim\nvr: {driver: webxr, base_R: [2, 0, 0, 0, 1, 0, 0, 0, 1]}\n").find("not orthonormal"),
            std::string::npos);
  // A reflection for the controller, a proper rotation for the puck: the wrong handedness.
  EXPECT_NE(error_of("backend: sim\nvr: {driver: webxr, base_R: [1, 0, 0, 0, 0, 1, 0, 1, 0]}\n").find("determinant -1; it must be +1"),
            std::string::npos);
  EXPECT_NE(error_of("backend: sim\nspacemouse: {driver: spnav, base_R: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n").find("must be -1"),
            std::string::npos);
  EXPECT_NE(error_of("backend: real\nhand: {driver: rohand, port: /dev/x, base_R: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n")
                .find("hand: 'base_R' is for the arm inputs"),
            std::string::npos);
  EXPECT_NE(error_of("backend: sim\nvr: {driver: webxr, scale: 0}\n").find("vr: scale 0 must be in (0, 10]"), std::string::npos);
  EXPECT_NE(error_of("backend: sim\nspacemouse: {driver: spnav, scale: 2}\n").find("'scale' is for vr"), std::string::npos);
}

TEST(Rig, CheckReadsTheEmulatedHandAndGloveAndReportsMissingDrivers) {
  RoHandEmulator hand;
  GloveEmulator glove;
  Rig r = parse_rig("backend: real\nhand: {driver: rohand, port: " + hand.port() + "}\nglove: {driver: gforce, port: " +
                        glove.port() + "}\narm: {driver: flexiv, serial: R4}\ncameras: [{name: global_left, serial: '7'}]\n",
                    "rig.yaml");
  CheckOptions co;
  co.seconds = 0.3;
  const auto st = check_rig(r, co);
  ASSERT_EQ(st.size(), 4u);
  auto find = [&](const std::string& d) {
    return *std::find_if(st.begin(), st.end(), [&](const DeviceStatus& s) { return s.device == d; });
  };
  const auto h = find("hand"), g = find("glove"), a = find("arm"), c = find("camera global_left");
  EXPECT_TRUE(h.ok) << h.detail;
  EXPECT_GT(h.rate_hz, 10) << h.detail;  // Modbus round trips on a pty
  EXPECT_NE(h.detail.find("protocol"), std::string::npos) << h.detail;
  EXPECT_TRUE(g.ok) << g.detail;
  EXPECT_GT(g.rate_hz, 50) << g.detail;  // the emulator streams at 100 Hz
  EXPECT_LT(g.rate_hz, 150) << g.detail;
  EXPECT_FALSE(a.ok);
  EXPECT_NE(a.detail.find("Flexiv RDK"), std::string::npos) << a.detail;
  EXPECT_FALSE(c.ok);
  // Without librealsense2 the driver is not built; with it, no device is attached here.
  EXPECT_TRUE(c.detail.find("librealsense2") != std::string::npos ||
              c.detail.find("no RealSense with serial 7") != std::string::npos)
      << c.detail;
  // A hand that does not answer (wrong node id) and a port that does not exist fail with the reason.
  r.hand->node = 7;
  r.glove->port = "/dev/does-not-exist";
  const auto st2 = check_rig(r, co);
  EXPECT_FALSE(st2[1].ok);
  EXPECT_EQ(st2[1].device, "hand");
  EXPECT_FALSE(st2[1].detail.empty());
  EXPECT_FALSE(st2[2].ok);
  EXPECT_NE(st2[2].detail.find("/dev/does-not-exist"), std::string::npos) << st2[2].detail;
}

// The SpaceMouse: its daemon answers (the emulated spacenavd) with its device name and the events
// sent while the check runs; a socket with no daemon fails naming it; the vr key no longer takes it.
TEST(Rig, CheckReadsTheSpaceMouseThroughItsDaemon) {
  SpacenavdEmulator daemon("SpaceMouse Compact (test)");
  Rig r = parse_rig("backend: real\narm: {driver: emulated}\nspacemouse: {driver: spnav, port: " + daemon.socket() + "}\n",
                    "rig.yaml");
  CheckOptions co;
  co.seconds = 0.4;
  std::thread puck([&] {
    testing::wait_for([&] { return daemon.protocol() == 1; });
    for (int i = 0; i < 10; ++i) {
      daemon.motion({0, 0, 100, 0, 0, 0});
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  const auto st = check_rig(r, co);
  puck.join();
  ASSERT_EQ(st.size(), 2u);
  EXPECT_EQ(st[1].device, "spacemouse");
  EXPECT_TRUE(st[1].ok) << st[1].detail;
  EXPECT_NE(st[1].detail.find("SpaceMouse Compact (test)"), std::string::npos) << st[1].detail;
  EXPECT_NE(st[1].detail.find("protocol v1"), std::string::npos) << st[1].detail;
  EXPECT_GT(st[1].rate_hz, 5) << st[1].detail;
  r.spacemouse->port = "/tmp/no-such-spnav.sock";
  const auto st2 = check_rig(r, co);
  EXPECT_FALSE(st2[1].ok);
  EXPECT_NE(st2[1].detail.find("/tmp/no-such-spnav.sock"), std::string::npos) << st2[1].detail;
  EXPECT_THROW(parse_rig("backend: real\narm: {driver: emulated}\nvr: {driver: spacemouse}\n", "rig.yaml"), Error);
  EXPECT_THROW(parse_rig("backend: real\narm: {driver: emulated}\nspacemouse: {driver: usb}\n", "rig.yaml"), Error);
}

}  // namespace
}  // namespace dq::hw
