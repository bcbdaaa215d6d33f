// dq collect --rig on a real-backend rig, end to end against emulated peers on this machine: a
// scripted controller (paired with the code dq prints, the page's origin, WebSocket frames with poses and button
// presses), an emulated gForce glove and ROHand on pseudo-terminals, the emulated arm and playback
// cameras. The episode it records validates, starts and ends on the controller's A button, has the
// clutch at 0 while the squeeze is held (the arm holds, and does not jump on release), and carries
// the glove's mapped hand targets. An unplugged glove stops the arm, keeps the frames (outcome
// aborted) and ends the session with one line naming the glove's port. And the same recording
// through the served page itself, in headless Chromium with a scripted navigator.xr. A VR stream
// that stalls and reconnects holds the arm and re-references without a jump. And with a
// SpaceMouse for the arm (an emulated spacenavd, through the real libspnav): velocity mode, the
// pause button, the daemon going away.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <thread>

#include "data_formats/episode.h"
#include "hw/glove.h"
#include "hw/glove_emulator.h"
#include "hw/rohand_emulator.h"
#include "hw/spacemouse_emulator.h"
#include "tests/cli/rig_fixture.h"
#include "tests/testing/browser.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"
#include "tests/testing/xr_client.h"

namespace dq::hw {
namespace {

TEST(RigCollect, ATeleoperatedEpisodeWithPauseAndGlove) {
  Rig rig;
  testing::StdinFrom no_terminal;  // episodes by the controller's buttons only
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--who", "tester", "--episodes", "1",
                         "--session-seconds", "60", "--out", rig.out});
  });
  try {
    auto c = rig.connect();
    stream(*c, 0.4, [](double) { return 0.0; }, false, false);   // reference pose
    stream(*c, 0.3, [](double) { return 0.0; }, false, true);    // A: start
    stream(*c, 0.3, [](double) { return 0.0; }, false, false);
    stream(*c, 1.0, [](double u) { return 0.05 * u; }, false, false);        // the arm follows: y -5 cm
    stream(*c, 0.8, [](double u) { return 0.05 + 0.10 * u; }, true, false);  // paused: the hand moves, the arm holds
    stream(*c, 1.0, [](double u) { return 0.15 + 0.05 * u; }, false, false); // released: y -5 cm more, no jump
    stream(*c, 0.5, [](double) { return 0.20; }, false, false);
    stream(*c, 0.3, [](double) { return 0.20; }, false, true);    // A: end as a success
    stream(*c, 1.0, [](double) { return 0.20; }, false, false);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "controller: " << e.what();
  }
  dq.join();
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ds = episode::Dataset::open(rig.out);
  ASSERT_EQ(ds.episodes().size(), 1u);
  const auto ep = ds.episode(0);
  EXPECT_EQ(ep.annotations().outcome, "success");
  EXPECT_EQ(ep.meta().source, "real");
  EXPECT_EQ(ep.meta().operator_name, "tester");
  EXPECT_EQ(ep.meta().task, "pick_place");
  ASSERT_GE(ep.num_frames(), 30);
  const double y0 = ep.frame(0).action_tcp[1];
  int paused = 0;
  double max_step = 0;
  for (int64_t i = 0; i < ep.num_frames(); ++i) {
    paused += ep.frame(i).clutch == 0;
    if (i > 0) max_step = std::max(max_step, std::abs(ep.frame(i).action_tcp[1] - ep.frame(i - 1).action_tcp[1]));
  }
  EXPECT_GE(paused, 5);                                   // ~0.8 s of squeeze at 10 Hz
  const auto& last = ep.frame(ep.num_frames() - 1);
  EXPECT_NEAR(last.action_tcp[1] - y0, -0.10, 0.015);     // 5 + 5 cm, the paused 10 cm not applied
  EXPECT_LE(max_step, 0.25 * 0.1 + 1e-6);                 // never faster than the teleop limit
  // The arm followed: within its lag behind a target moving at up to 0.25 m/s (tau 0.08 s: 2 cm) and a tick.
  EXPECT_NEAR(last.tcp[1], last.action_tcp[1], 0.03);
  // The glove's 2000 of 800..3200 is half closed: every hand target half-way through its range.
  const auto& ranges = episode::rohand_default_ranges();
  for (int j = 0; j < 6; ++j)
    EXPECT_NEAR(last.action_hand[j], 0.5 * (ranges[j].open_rad + ranges[j].bent_rad), 0.02) << j;
  EXPECT_GE(rig.hand.target_writes(), 1);
  // Each state is recorded with the camera's image nearest it in time: per frame the skew (state
  // stamp - image stamp) is measured (not NaN) and within half the camera's period (10 Hz playback:
  // 50 ms) plus scheduling, either side; over the episode it varies (camera and loop not in step).
  const auto& skew = ep.annotations().extra["camera_to_state_ms"];
  ASSERT_TRUE(skew.is_object()) << ep.annotations().extra.dump();
  float lo = 1e9f, hi = -1e9f;
  for (int64_t i = 0; i < ep.num_frames(); ++i) {
    const float age = ep.frame(i).image_age_ms[0];
    ASSERT_FALSE(std::isnan(age)) << "frame " << i;
    EXPECT_LE(std::abs(age), 50.0f + 40.0f) << "frame " << i;
    lo = std::min(lo, age), hi = std::max(hi, age);
  }
  EXPECT_GT(hi - lo, 1.0f) << lo << " .. " << hi;
  EXPECT_NEAR(skew["min"].get<double>(), lo, 1e-3);
  EXPECT_NEAR(skew["max"].get<double>(), hi, 1e-3);
  // The camera's rate during the episode: the playback camera streams its recording's 10 Hz.
  const auto& hz = ep.annotations().extra["camera_hz"];
  ASSERT_TRUE(hz.is_array() && hz.size() == 1u) << ep.annotations().extra.dump();
  EXPECT_NEAR(hz[0].get<double>(), 10.0, 2.5);
  auto v = testing::run_dq({"data", "validate", rig.out});
  EXPECT_EQ(v.code, 0) << v.out << v.err;
}

TEST(RigCollect, AnUnpluggedGloveStopsTheArmAndKeepsTheFrames) {
  Rig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--session-seconds", "30", "--out", rig.out});
  });
  try {
    auto c = rig.connect();
    stream(*c, 0.4, [](double) { return 0.0; }, false, false);
    stream(*c, 0.3, [](double) { return 0.0; }, false, true);  // A: start
    stream(*c, 0.8, [](double u) { return 0.03 * u; }, false, false);
    rig.glove.unplug();
    stream(*c, 0.8, [](double) { return 0.03; }, false, false);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "controller: " << e.what();
  }
  dq.join();
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find(rig.glove.port()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("stopped the arm"), std::string::npos) << r.err;
  const auto ds = episode::Dataset::open(rig.out);
  ASSERT_EQ(ds.episodes().size(), 1u);
  const auto ep = ds.episode(0);
  EXPECT_EQ(ep.annotations().outcome, "aborted");
  EXPECT_NE(ep.annotations().notes.find("fault"), std::string::npos);
  EXPECT_GE(ep.num_frames(), 5);
}

// A glove that goes silent with its port still open (hung firmware: no read error, no frames) is
// noticed within 0.5 s: the arm stops, the episode is kept as aborted, one line names the port.
TEST(RigCollect, AGloveThatGoesSilentStopsTheArmAndKeepsTheFrames) {
  Rig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--session-seconds", "30", "--out", rig.out});
  });
  try {
    auto c = rig.connect();
    stream(*c, 0.4, [](double) { return 0.0; }, false, false);
    stream(*c, 0.3, [](double) { return 0.0; }, false, true);  // A: start
    stream(*c, 0.8, [](double u) { return 0.03 * u; }, false, false);
    rig.glove.go_silent();
    stream(*c, 2.0, [](double) { return 0.03; }, false, false);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "controller: " << e.what();
  }
  dq.join();
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find(rig.glove.port()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("went silent"), std::string::npos) << r.err;
  const auto ds = episode::Dataset::open(rig.out);
  ASSERT_EQ(ds.episodes().size(), 1u);
  EXPECT_EQ(ds.episode(0).annotations().outcome, "aborted");
  EXPECT_GE(ds.episode(0).num_frames(), 5);
}

// SIGINT or SIGTERM while recording (as Ctrl-C, or a supervisor stopping the process): as in dq
// deploy, the arm is stopped, the episode is closed (outcome aborted, a note saying why) and
// validates, and dq collect exits 0 with one line saying so — it used to die at once (130 / 143)
// with the episode left open.
void signal_while_recording(int sig) {
  Rig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--session-seconds", "30", "--out", rig.out});
  });
  try {
    auto c = rig.connect();
    stream(*c, 0.4, [](double) { return 0.0; }, false, false);
    stream(*c, 0.3, [](double) { return 0.0; }, false, true);  // A: start
    stream(*c, 0.8, [](double u) { return 0.03 * u; }, false, false);
    EXPECT_EQ(kill(getpid(), sig), 0);
    stream(*c, 1.0, [](double) { return 0.03; }, false, false);  // until the session closes the connection
  } catch (const std::exception& e) {
    ADD_FAILURE() << "controller: " << e.what();
  }
  dq.join();
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("stop requested (SIGINT / SIGTERM): the arm was stopped"), std::string::npos) << r.err;
  const auto ds = episode::Dataset::open(rig.out);
  ASSERT_EQ(ds.episodes().size(), 1u);
  const auto ep = ds.episode(0);
  EXPECT_EQ(ep.annotations().outcome, "aborted");
  EXPECT_NE(ep.annotations().notes.find("signal"), std::string::npos) << ep.annotations().notes;
  EXPECT_GE(ep.num_frames(), 5);
  auto v = testing::run_dq({"data", "validate", rig.out});
  EXPECT_EQ(v.code, 0) << v.out << v.err;
}

TEST(RigCollect, SigintWhileRecordingStopsTheArmAndClosesTheEpisode) { signal_while_recording(SIGINT); }
TEST(RigCollect, SigtermWhileRecordingStopsTheArmAndClosesTheEpisode) { signal_while_recording(SIGTERM); }

// The VR stream stalls and reconnects: the page drops its WebSocket for 0.3 s (under the 0.5 s
// after which the stream counts as lost) while the operator's hand moves 25 cm, then a new
// connection streams from there. The arm holds through the stall (clutch 0) and takes the new
// pose as its reference: the episode goes on and ends 10 cm from its start (5 cm before the
// stall, 5 cm after), not 35.
TEST(RigCollect, AVrStreamThatStallsAndReconnectsHoldsTheArmWithoutAJump) {
  Rig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--episodes", "1", "--session-seconds", "60",
                         "--out", rig.out});
  });
  try {
    {
      auto c = rig.connect();
      stream(*c, 0.4, [](double) { return 0.0; }, false, false);
      stream(*c, 0.3, [](double) { return 0.0; }, false, true);  // A: start
      stream(*c, 0.3, [](double) { return 0.0; }, false, false);
      stream(*c, 1.0, [](double u) { return 0.05 * u; }, false, false);  // y -5 cm
    }  // the connection drops
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    auto c = rig.connect();  // the page reconnects; the hand is 25 cm further
    stream(*c, 1.0, [](double u) { return 0.30 + 0.05 * u; }, false, false);  // y -5 cm more
    stream(*c, 0.5, [](double) { return 0.35; }, false, false);
    stream(*c, 0.3, [](double) { return 0.35; }, false, true);  // A: success
    stream(*c, 1.0, [](double) { return 0.35; }, false, false);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "controller: " << e.what();
  }
  dq.join();
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ep = episode::Dataset::open(rig.out).episode(0);
  EXPECT_EQ(ep.annotations().outcome, "success");
  int held = 0;
  double max_step = 0;
  for (int64_t i = 1; i < ep.num_frames(); ++i) {
    held += ep.frame(i).clutch == 0;
    max_step = std::max(max_step, std::abs(ep.frame(i).action_tcp[1] - ep.frame(i - 1).action_tcp[1]));
  }
  EXPECT_GE(held, 2);  // the stall, at 10 Hz
  EXPECT_NEAR(ep.frame(ep.num_frames() - 1).action_tcp[1] - ep.frame(0).action_tcp[1], -0.10, 0.015);
  EXPECT_LE(max_step, 0.25 * 0.1 + 1e-6);
}

// With a SpaceMouse for the arm (the emulated spacenavd).
struct SpaceMouseRig : GloveRig {
  SpacenavdEmulator daemon;
  explicit SpaceMouseRig(const std::string& keys = "", const std::string& camera_source = "") {
    if (!camera_source.empty()) camera = camera_source;
    write("spacemouse: {driver: spnav, port: " + daemon.socket() + keys + "}");
  }
  // The puck deflected by `axes` for `seconds` (events at 50 Hz, as a touched puck jitters).
  void hold(std::array<int, 6> axes, double seconds) {
    for (int i = 0; i < static_cast<int>(seconds * 50); ++i) {
      daemon.motion(axes, 20);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  void click(int b) {
    daemon.button(b, true);
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    daemon.button(b, false);
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
};

// Right button: start; the puck pushed away from the operator (full deflection) for 1 s: the arm's
// target goes +x at 0.15 m/s; the left button held while the puck stays pushed: clutch 0, the
// target holds; released, pushed 0.5 s more, then let go; right button: success. The episode
// validates and has the target 0.15 * 1.5 m further along +x, none of the paused motion.
TEST(RigCollect, ASpaceMouseMovesTheArmInVelocityModeWithItsPauseButton) {
  SpaceMouseRig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--who", "tester", "--episodes", "1",
                         "--session-seconds", "60", "--out", rig.out});
  });
  EXPECT_TRUE(testing::wait_for([&] { return rig.daemon.connected() && rig.daemon.protocol() == 1; }, 30.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the session's first ticks
  rig.click(1);                          // start
  rig.hold({0, 0, 350, 0, 0, 0}, 1.0);   // +x
  rig.daemon.button(0, true);            // pause, the puck still pushed
  rig.hold({0, 0, 350, 0, 0, 0}, 1.0);
  rig.daemon.button(0, false);
  rig.hold({0, 0, 350, 0, 0, 0}, 0.5);
  rig.hold({0, 0, 0, 0, 0, 0}, 0.3);     // let go
  rig.click(1);                          // success
  dq.join();
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ep = episode::Dataset::open(rig.out).episode(0);
  EXPECT_EQ(ep.annotations().outcome, "success");
  EXPECT_EQ(ep.meta().extra["teleop"]["input"], "spacemouse") << ep.meta().extra.dump();
  ASSERT_GE(ep.num_frames(), 25);
  int paused = 0;
  double max_step = 0, paused_motion = 0;
  for (int64_t i = 1; i < ep.num_frames(); ++i) {
    const double step = std::abs(ep.frame(i).action_tcp[0] - ep.frame(i - 1).action_tcp[0]);
    max_step = std::max(max_step, step);
    if (ep.frame(i).clutch == 0) {
      ++paused;
      paused_motion += step;
      EXPECT_TRUE(ep.frame(i).buttons & 1u) << "frame " << i;  // the left button, recorded
    }
  }
  EXPECT_GE(paused, 6);  // ~1 s at 10 Hz
  EXPECT_LT(paused_motion, 0.016);  // at most the tick the button arrived in
  const double moved = ep.frame(ep.num_frames() - 1).action_tcp[0] - ep.frame(0).action_tcp[0];
  EXPECT_NEAR(moved, 0.15 * 1.5, 0.05);
  EXPECT_LE(max_step, 0.15 * 0.1 + 1e-9);  // full deflection: 0.15 m/s, one 10 Hz tick
  EXPECT_NEAR(ep.frame(ep.num_frames() - 1).action_tcp[1], ep.frame(0).action_tcp[1], 1e-9);  // only x
  auto v = testing::run_dq({"data", "validate", rig.out});
  EXPECT_EQ(v.code, 0) << v.out << v.err;
}

// A recording whose camera global_left streams at 30 Hz (30 frames, a second, looped).
std::string write_30hz_camera(const std::filesystem::path& dir) {
  episode::Meta m = testing::synthetic_meta(1);
  m.cameras[0].name = "global_left";
  episode::Writer w(dir, m);
  for (int i = 0; i < 30; ++i) {
    episode::Frame f = testing::synthetic_frame(i);
    f.t = i / 30.0;
    w.append(f, testing::synthetic_images(i, m));
  }
  w.close(episode::Annotations{});
  return dir.string();
}

// A camera that goes silent (its 1 s recording played once, loop: false) is noticed within its
// limit (three 33 ms periods): the arm stops and the session ends in one line naming the camera.
TEST(RigCollect, ACameraThatGoesSilentStopsTheArm) {
  testing::TempDir cams("rigcollect_cam");
  Rig rig;
  rig.camera = write_30hz_camera(cams / "ep_000000") + ", loop: false";
  rig.write(fmt::format("vr: {{driver: webxr, port: {}}}", rig.port));
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--session-seconds", "30", "--out", rig.out});
  });
  dq.join();  // no controller needed: the session checks the cameras from its first tick
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("camera global_left: its image nearest the state is"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("more than the 100 ms allowed"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("stopped the arm"), std::string::npos) << r.err;
}

// The rig's base_R for an operator facing the robot's +y instead of +x (the puck's z, away from
// the operator, to the base's +y; x, to the right, to +x; y, up, to +z): the same push moves the
// target along +y, and the episode records the matrix. The camera streams at 30 Hz, three times
// the loop's rate: its rate is counted from the frames it delivered (30 Hz, not capped at the
// loop's 10), and each state's image is within half its period (16.7 ms, plus scheduling).
TEST(RigCollect, TheRigsBaseRTurnsTheSpaceMouse) {
  testing::TempDir cams("rigcollect_cam");
  SpaceMouseRig rig(", base_R: [1, 0, 0, 0, 0, 1, 0, 1, 0]", write_30hz_camera(cams / "ep_000000"));
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--episodes", "1", "--session-seconds",
                         "40", "--out", rig.out});
  });
  EXPECT_TRUE(testing::wait_for([&] { return rig.daemon.connected() && rig.daemon.protocol() == 1; }, 30.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  rig.click(1);                          // start
  rig.hold({0, 0, 350, 0, 0, 0}, 1.0);   // pushed away from the operator
  rig.hold({0, 0, 0, 0, 0, 0}, 0.3);
  rig.click(1);                          // success
  dq.join();
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ep = episode::Dataset::open(rig.out).episode(0);
  const auto& first = ep.frame(0).action_tcp;
  const auto& last = ep.frame(ep.num_frames() - 1).action_tcp;
  EXPECT_NEAR(last[1] - first[1], 0.15, 0.05);
  EXPECT_NEAR(last[0], first[0], 1e-9);
  EXPECT_NEAR(last[2], first[2], 1e-9);
  EXPECT_EQ(ep.meta().extra["teleop"]["base_R"], nlohmann::json({1, 0, 0, 0, 0, 1, 0, 1, 0}));
  const auto& hz = ep.annotations().extra["camera_hz"];
  ASSERT_TRUE(hz.is_array() && hz.size() == 1u) << ep.annotations().extra.dump();
  EXPECT_NEAR(hz[0].get<double>(), 30.0, 6.0);
  for (int64_t i = 0; i < ep.num_frames(); ++i)
    EXPECT_LE(std::abs(ep.frame(i).image_age_ms[0]), 1000.0f / 60 + 25.0f) << "frame " << i;
}

// spacenavd goes away mid-episode: the arm stops, the episode is kept as aborted, one line says so.
TEST(RigCollect, ASpaceMouseDaemonThatStopsEndsTheSessionAndKeepsTheFrames) {
  SpaceMouseRig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--session-seconds", "30", "--out", rig.out});
  });
  EXPECT_TRUE(testing::wait_for([&] { return rig.daemon.connected() && rig.daemon.protocol() == 1; }, 30.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  rig.click(1);
  rig.hold({0, 0, 200, 0, 0, 0}, 0.8);
  rig.daemon.stop();
  dq.join();
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("spacenavd closed the connection"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("stopped the arm"), std::string::npos) << r.err;
  const auto ep = episode::Dataset::open(rig.out).episode(0);
  EXPECT_EQ(ep.annotations().outcome, "aborted");
  EXPECT_GE(ep.num_frames(), 5);
}

// The issue's end-to-end run: the served page itself in headless Chromium, its navigator.xr a
// scripted headset (frame k every 20 ms: A pressed for frames 30..44 — start —, the grip moving
// x = 0.001 (k - 50) from frame 50, the squeeze held for frames 100..139, A again for 200..214 —
// end as a success), the emulated glove, ROHand and arm and a playback camera -> dq collect records
// one episode that validates, paused while the script's squeeze was held, with the glove's targets.
const char* kHeadset = R"JS(
(() => {
  let k = 0;
  const buttons = [0, 1, 2, 3, 4, 5].map(() => ({pressed: false, value: 0, touched: false}));
  const src = {handedness: "right", gripSpace: {}, targetRaySpace: {}, gamepad: {buttons, axes: [0, 0, 0, 0]}};
  const x = () => (k < 50 ? 0 : 0.001 * (k - 50));
  const frame = {getPose: () => ({transform: {position: {x: x(), y: 1.2, z: -0.3}, orientation: {x: 0, y: 0, z: 0, w: 1}}})};
  const session = {
    inputSources: [src],
    updateRenderState: () => {},
    requestReferenceSpace: async () => ({}),
    requestAnimationFrame: (cb) => setTimeout(() => {
      k += 1;
      buttons[4].pressed = (k >= 30 && k < 45) || (k >= 200 && k < 215);
      buttons[1].pressed = k >= 100 && k < 140;
      cb(k * 20, frame);
    }, 20),
  };
  Object.defineProperty(navigator, "xr", {value: {requestSession: async () => session}});
  window.XRWebGLLayer = function () {};
})();
)JS";

TEST(RigCollect, TheServedPageInChromiumRecordsAnEpisode) {
  const std::string exe = testing::find_chromium();
  ASSERT_FALSE(exe.empty()) << "chromium is not installed (scripts/install-deps.sh installs Debian's chromium)";
  Rig rig;
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--episodes", "1", "--session-seconds",
                         "60", "--out", rig.out});
  });
  // The browser's part in a lambda: a failed ASSERT returns from it, and dq is still joined below.
  auto drive = [&] {
    // The operator opens the pairing URL dq collect prints once it is up.
    const std::string pairing_url = testing::pairing_url_on_terminal(rig.port);
    ASSERT_FALSE(pairing_url.empty()) << "no pairing URL on dq's terminal";
    testing::Browser browser(exe);
    ASSERT_GT(browser.port, 0);
    const std::string path = testing::first_page_path(browser.port);
    ASSERT_FALSE(path.empty());
    testing::DevTools dt(browser.port, path);
    dt.call("Page.enable");
    dt.call("Page.addScriptToEvaluateOnNewDocument", {{"source", kHeadset}});
    dt.call("Page.navigate", {{"url", pairing_url}});
    ASSERT_TRUE(testing::wait_for(
        [&] {
          const auto v = dt.call("Runtime.evaluate", {{"expression", "document.getElementById('status').textContent"}});
          return v.dump().find("connected") != std::string::npos;
        },
        10.0));
    dt.call("Runtime.evaluate", {{"expression", "document.getElementById('start').click(); 1"}, {"userGesture", true}});
    // The script ends the episode at frame 200 (~4 s); dq collect then returns (--episodes 1).
    testing::wait_for([&] { return std::filesystem::exists(std::filesystem::path(rig.out) / "index.json"); }, 20.0);
  };
  try {
    drive();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "browser: " << e.what();
  }
  dq.join();
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ds = episode::Dataset::open(rig.out);
  ASSERT_EQ(ds.episodes().size(), 1u);
  const auto ep = ds.episode(0);
  EXPECT_EQ(ep.annotations().outcome, "success");
  ASSERT_GE(ep.num_frames(), 20);
  // Paused for the script's 40 frames (0.8 s) of squeeze: about 8 ticks at 10 Hz.
  int paused = 0;
  for (int64_t i = 0; i < ep.num_frames(); ++i) paused += ep.frame(i).clutch == 0 && (ep.frame(i).buttons & 2u);
  EXPECT_GE(paused, 5);
  EXPECT_LE(paused, 11);
  // The arm moved with the grip (XR +x is the robot's -y) — 150 frames of 1 mm less the 40 paused.
  const auto& last = ep.frame(ep.num_frames() - 1);
  EXPECT_NEAR(last.action_tcp[1] - ep.frame(0).action_tcp[1], -0.110, 0.02);
  const auto& ranges = episode::rohand_default_ranges();
  for (int j = 0; j < 6; ++j)
    EXPECT_NEAR(last.action_hand[j], 0.5 * (ranges[j].open_rad + ranges[j].bent_rad), 0.02) << j;
  auto v = testing::run_dq({"data", "validate", rig.out});
  EXPECT_EQ(v.code, 0) << v.out << v.err;
}

}  // namespace
}  // namespace dq::hw
