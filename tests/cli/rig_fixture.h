// The emulated rig of the `dq collect --rig` tests (rig_collect_test.cc, rig_faults_test.cc): an
// emulated ROHand and gForce glove on pseudo-terminals, the emulated arm (logging every command it
// gets to arm.jsonl), a playback camera, and the VR controller as a scripted page.
#pragma once
#include <fmt/format.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "hw/glove.h"
#include "hw/glove_emulator.h"
#include "hw/rohand_emulator.h"
#include "tests/testing/testing.h"
#include "tests/testing/xr_client.h"

namespace dq::hw {

// A controller frame: the grip at XR x (metres; XR +X is the robot's -y), buttons 1 (squeeze) and 4 (A).
inline std::string frame(double x, bool squeeze, bool a) {
  return fmt::format(
      R"({{"v": 1, "t": 0, "pose": [{}, 1.2, -0.3, 0, 0, 0, 1], "buttons": [{{"pressed": false, "value": 0}}, )"
      R"({{"pressed": {}, "value": 0}}, {{"pressed": false, "value": 0}}, {{"pressed": false, "value": 0}}, )"
      R"({{"pressed": {}, "value": 0}}, {{"pressed": false, "value": 0}}], "axes": [0, 0, 0, 0]}})",
      x, squeeze ? "true" : "false", a ? "true" : "false");
}

// The emulated rig with the glove (its operator calibration: 800 open .. 3200 fist) and an arm
// input given as its rig.yaml line.
struct GloveRig {
  testing::TempDir tmp{"rigcollect"};
  RoHandEmulator hand;
  GloveEmulator glove;
  // The glove's raw readings (looped); by default half closed. Empty: the emulator's open/close cycle.
  explicit GloveRig(std::vector<std::array<uint16_t, kGloveChannels>> rows = {{2000, 2000, 2000, 2000, 2000, 2000}})
      : glove(std::move(rows)) {}
  std::string path = (tmp / "rig.yaml").string(), out = (tmp / "data").string();
  std::string arm_log = (tmp / "arm.jsonl").string();  // every command the emulated arm got (arm.h)
  // The rig's camera: global_left of this recording (the sample's, 10 Hz, unless a test sets it).
  std::string camera = testing::source_path("sample_data/pick_place/ep_000000").string();
  void write(const std::string& arm_input) {
    GloveCalibration cal;
    cal.operator_name = "tester";
    cal.open.fill(800);
    cal.fist.fill(3200);
    cal.save((tmp / "glove.json").string());
    const std::string& ep = camera;
    std::ofstream(path) << "backend: real\ncontrol_hz: 10\narm: {driver: emulated, log: " << arm_log
                        << "}\nhand: {driver: rohand, port: "
                        << hand.port() << "}\nglove: {driver: gforce, port: " << glove.port()
                        << ", calibration: " << (tmp / "glove.json").string() << "}\n" << arm_input
                        << "\ncameras:\n  - {name: global_left, driver: playback, source: " << ep << "}\n";
  }
};

// With the VR controller.
struct Rig : GloveRig {
  int port = testing::free_port();
  Rig() { write(fmt::format("vr: {{driver: webxr, port: {}}}", port)); }
  explicit Rig(std::vector<std::array<uint16_t, kGloveChannels>> rows) : GloveRig(std::move(rows)) {
    write(fmt::format("vr: {{driver: webxr, port: {}}}", port));
  }
  // Connects as the page would: paired with the code on dq's terminal (a reconnecting page keeps
  // its session credential), its origin.
  std::string session;
  std::unique_ptr<testing::XrClient> connect() { return testing::connect_as_page(port, &session); }
};

// Sends `frame(x(t), ...)` at 50 Hz for `seconds`; stops quietly once the session has closed the
// connection (it ends when its episodes are recorded, or on a fault).
template <class X>
inline void stream(testing::XrClient& c, double seconds, X x, bool squeeze, bool a) {
  const int n = static_cast<int>(seconds * 50);
  for (int i = 0; i < n; ++i) {
    try {
      c.send(frame(x(static_cast<double>(i) / n), squeeze, a));
    } catch (const std::exception&) {
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

}  // namespace dq::hw
