// dq deploy --rig on a real-backend rig, end to end against emulated peers: the shipped policy
// sees a recorded episode's cameras (playback), drives the emulated arm and an emulated ROHand on
// a pseudo-terminal, and the rollout is recorded; a hand that stops answering ends the run with the
// arm stopped and one line naming the port; collect on a rig without a VR controller is refused in
// one line; on a terminal Enter enables the arm, Space pauses and resumes it, another key stops it.
// With the rig's VR controller the arm runs only while the controller's trigger is held (a scripted
// controller: paired with the code dq prints, the page's origin), and a controller stream that stops ends the run.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "core/fs.h"

#include "data_formats/episode.h"
#include "hw/rohand_emulator.h"
#include "tests/testing/testing.h"
#include "tests/testing/xr_client.h"

namespace dq::hw {
namespace {

// The emulated arm starts at (0.5, 0, 0.3); the rig's safety box keeps it within 6 cm of there.
std::string rig_text(const std::string& hand_port, int vr_port = 0) {
  const std::string ep = testing::source_path("sample_data/pick_place/ep_000000").string();
  return "backend: real\ncontrol_hz: 10\nsafety: {box_min: [0.44, -0.06, 0.24], box_max: [0.56, 0.06, 0.36]}\n"
         "arm: {driver: emulated}\nhand: {driver: rohand, port: " + hand_port +
         "}\ncameras:\n  - {name: global_left, driver: playback, source: " + ep +
         "}\n  - {name: global_right, driver: playback, source: " + ep + "}\n" +
         (vr_port > 0 ? fmt::format("vr: {{driver: webxr, port: {}}}\n", vr_port) : "");
}

TEST(RigDeploy, TheShippedPolicyDrivesTheEmulatedRig) {
  testing::TempDir tmp("rigdeploy");
  testing::StdinFrom no_terminal;  // no enable key without a terminal
  RoHandEmulator hand;
  const auto rig = (tmp / "rig.yaml").string();
  std::ofstream(rig) << rig_text(hand.port());
  const auto ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  auto r = testing::run_dq({"deploy", "--rig", rig, "--ckpt", ckpt, "--steps", "12", "--inference", "sync",
                            "--task", "pick_place", "--record", (tmp / "rollouts").string(), "--out", (tmp / "out").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto ds = episode::Dataset::open(tmp / "rollouts");
  ASSERT_EQ(ds.episodes().size(), 1u);
  const auto ep = ds.episode(0);
  EXPECT_EQ(ep.meta().source, "real");
  EXPECT_EQ(ep.meta().extra["rig"]["devices"]["arm"]["driver"], "emulated");
  ASSERT_GE(ep.num_frames(), 10);
  // The arm followed the policy: the measured TCP moved, toward the commanded targets.
  const auto& f0 = ep.frame(0);
  const auto& fl = ep.frame(ep.num_frames() - 1);
  double moved = 0;
  for (int k = 0; k < 3; ++k) moved += (fl.tcp[k] - f0.tcp[k]) * (fl.tcp[k] - f0.tcp[k]);
  EXPECT_GT(std::sqrt(moved), 0.005) << "the emulated arm did not move";
  for (int64_t i = 0; i < ep.num_frames(); ++i) {  // every command inside the rig's safety box
    const auto& a = ep.frame(i).action_tcp;
    EXPECT_TRUE(a[0] >= 0.44 && a[0] <= 0.56 && a[1] >= -0.06 && a[1] <= 0.06 && a[2] >= 0.24 && a[2] <= 0.36)
        << "frame " << i << ": " << a[0] << " " << a[1] << " " << a[2];
  }
  EXPECT_GE(hand.target_writes(), 1);  // the hand got targets
  EXPECT_TRUE(std::filesystem::exists(tmp / "out" / "deploy_report.json"));
  for (int64_t i = 0; i < ep.num_frames(); ++i)  // both cameras' image ages measured at every state read
    for (int c = 0; c < 2; ++c) {
      const float age = ep.frame(i).image_age_ms[c];
      EXPECT_TRUE(age >= 0.0f && age < 250.0f) << "frame " << i << " camera " << c << ": " << age;
    }
}

TEST(RigDeploy, AHandFaultStopsTheRunAndCollectWithoutAControllerIsRefused) {
  testing::TempDir tmp("rigdeploy");
  testing::StdinFrom no_terminal;
  RoHandEmulator hand;
  const auto rig = (tmp / "rig.yaml").string();
  std::ofstream(rig) << rig_text(hand.port());
  const auto ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  hand.set_stuck(1, true);  // writes answer EC04 (motor stuck), as the hand does
  auto r = testing::run_dq({"deploy", "--rig", rig, "--ckpt", ckpt, "--steps", "12", "--inference", "sync"});
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find(hand.port()), std::string::npos) << r.err;
  r = testing::run_dq({"collect", "--rig", rig, "--task", "pick_place", "--episodes", "1", "--out", (tmp / "data").string()});
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("rig.yaml"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

// dq deploy --rig on the emulated rig with a pseudo-terminal on stdin and an operator typing `keys`
// (each after its delay, in ms): the run, its deploy_report.json and the wall time.
struct KeyedRun {
  testing::CliResult r{};
  nlohmann::json report;
  double wall_s = 0;
};
void deploy_typing(const std::vector<std::pair<int, char>>& keys, KeyedRun* run) {
  testing::TempDir tmp("rigdeploy");
  RoHandEmulator hand;
  const auto rig = (tmp / "rig.yaml").string();
  std::ofstream(rig) << rig_text(hand.port());
  const auto ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  const int slave = open(ptsname(master), O_RDWR | O_NOCTTY);
  ASSERT_GE(slave, 0);
  std::optional<testing::StdinFrom> terminal(std::in_place, slave);
  const auto t0 = std::chrono::steady_clock::now();
  std::thread op([&] {
    for (const auto& [delay_ms, key] : keys) {
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      EXPECT_EQ(write(master, &key, 1), 1);
    }
  });
  run->r = testing::run_dq({"deploy", "--rig", rig, "--ckpt", ckpt, "--steps", "200", "--out", (tmp / "out").string()});
  op.join();
  run->wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  terminal.reset();
  close(slave);
  close(master);
  ASSERT_EQ(run->r.code, 0) << run->r.err;
  run->report = nlohmann::json::parse(fs::read_file((tmp / "out" / "deploy_report.json").string()));
}

// With a terminal on stdin (a pseudo-terminal here), the arm waits for Enter and any key stops it.
TEST(RigDeploy, EnterEnablesTheArmAndAKeyStopsIt) {
  KeyedRun k;
  deploy_typing({{700, '\n'}, {1500, 'x'}}, &k);  // the arm waits meanwhile; stopped ~1.5 s after the start
  if (HasFatalFailure()) return;
  const auto& rep = k.report;
  EXPECT_NE(k.r.err.find("press Enter to enable"), std::string::npos) << k.r.err;
  EXPECT_NE(rep.value("stop_reason", "").find("stop requested"), std::string::npos) << rep.dump();
  EXPECT_LT(rep.value("steps", 0), 40) << rep.dump();  // not at 200 ticks
  EXPECT_GT(rep.value("steps", 0), 5) << rep.dump();
  EXPECT_LT(k.wall_s, 10.0);
}

// Space pauses the running arm (it holds, the policy waits) and resumes it; the report counts the
// pause and its ticks.
TEST(RigDeploy, SpacePausesAndResumesTheArm) {
  KeyedRun k;
  deploy_typing({{500, '\n'}, {800, ' '}, {1000, ' '}, {800, 'x'}}, &k);  // enable, pause 1 s, resume, stop
  if (HasFatalFailure()) return;
  const auto& rep = k.report;
  EXPECT_NE(k.r.err.find("paused: the arm holds"), std::string::npos) << k.r.err;
  EXPECT_NE(k.r.err.find("resumed"), std::string::npos) << k.r.err;
  EXPECT_EQ(rep.value("pauses", 0), 1) << rep.dump();
  EXPECT_GE(rep.value("paused_ticks", 0), 5) << rep.dump();  // ~10 at 10 Hz for 1 s
  EXPECT_LE(rep.value("paused_ticks", 0), 20) << rep.dump();
  EXPECT_GT(rep.value("steps", 0), rep.value("paused_ticks", 0)) << rep.dump();
  EXPECT_NE(rep.value("stop_reason", "").find("stop requested"), std::string::npos) << rep.dump();
}

// The emulated rig with a VR controller on a free port, no terminal on stdin, the shipped policy.
struct ControllerRig {
  testing::TempDir tmp{"rigdeploy"};
  testing::StdinFrom no_terminal;
  RoHandEmulator hand;
  int port = testing::free_port();
  std::string rig = (tmp / "rig.yaml").string();
  std::string ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  ControllerRig() { std::ofstream(rig) << rig_text(hand.port(), port); }
};

// A controller frame with the trigger (xr-standard button 0) held or not.
std::string trigger_frame(bool held) {
  return fmt::format(R"({{"v": 1, "t": 0, "pose": [0, 1.2, -0.3, 0, 0, 0, 1], "buttons": [{{"pressed": {}, "value": {}}}, )"
                     R"({{"pressed": false, "value": 0}}]}})",
                     held ? "true" : "false", held ? 1 : 0);
}

// The operator holds the trigger, lets go for about a second, and holds it again: the arm runs only
// while it is held — the recorded rollout has the held ticks at clutch 1 and a run of ~10 released
// ticks at clutch 0 between them, at which the arm is sent nowhere; the report counts the pauses.
TEST(RigDeploy, TheArmRunsOnlyWhileTheControllersTriggerIsHeld) {
  ControllerRig cr;
  std::atomic<bool> done{false};
  std::thread op([&] {
    auto c = testing::connect_as_page(cr.port);
    // Held 1.5 s, released 1 s, then held until the run ends (50 Hz frames).
    for (int i = 0; !done.load(); ++i) {
      try {
        c->send(trigger_frame(!(i >= 75 && i < 125)));
      } catch (const std::exception&) {
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  auto r = testing::run_dq({"deploy", "--rig", cr.rig, "--ckpt", cr.ckpt, "--steps", "45", "--inference", "sync", "--task",
                            "pick_place", "--record", (cr.tmp / "rollouts").string(), "--out", (cr.tmp / "out").string()});
  done = true;
  op.join();
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("hold-to-run"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("trigger released: the arm holds"), std::string::npos) << r.err;
  const auto rep = nlohmann::json::parse(fs::read_file((cr.tmp / "out" / "deploy_report.json").string()));
  const auto ep = episode::Dataset::open(cr.tmp / "rollouts").episode(0);
  ASSERT_EQ(ep.num_frames(), 45);
  // The clutch per tick as runs: [held ..., released ~10 ticks, held ...], possibly after a first
  // released run while the controller connects.
  std::vector<std::pair<int, int>> runs;  // (clutch, ticks)
  for (int64_t i = 0; i < ep.num_frames(); ++i) {
    const int c = ep.frame(i).clutch;
    if (runs.empty() || runs.back().first != c) runs.push_back({c, 0});
    ++runs.back().second;
  }
  if (!runs.empty() && runs.front().first == 0) runs.erase(runs.begin());  // waiting for the controller
  ASSERT_EQ(runs.size(), 3u) << rep.dump();
  EXPECT_EQ(runs[0].first, 1);
  EXPECT_EQ(runs[1].first, 0);
  EXPECT_GE(runs[1].second, 6);  // 1 s at 10 Hz
  EXPECT_LE(runs[1].second, 14);
  EXPECT_EQ(runs[2].first, 1);
  EXPECT_GE(rep.value("pauses", 0), 1) << rep.dump();
  EXPECT_GE(rep.value("paused_ticks", 0), runs[1].second) << rep.dump();
  for (int64_t i = 0; i < ep.num_frames(); ++i) {  // released: no target but the measured pose
    if (ep.frame(i).clutch == 0) {
      EXPECT_EQ(ep.frame(i).action_tcp, ep.frame(i).tcp) << "frame " << i;
    }
  }
  double moved = 0;  // held: the policy drove the arm
  for (int k = 0; k < 3; ++k) moved = std::max(moved, std::abs(ep.frame(ep.num_frames() - 1).tcp[k] - ep.frame(0).tcp[k]));
  EXPECT_GT(moved, 0.003);
}

// The controller stops sending (the page closed, the headset off): the run ends within a second
// or so, non-zero, with one line saying the stream was lost and the arm was stopped.
TEST(RigDeploy, ALostControllerStreamStopsTheRun) {
  ControllerRig cr;
  std::thread op([&] {
    auto c = testing::connect_as_page(cr.port);
    for (int i = 0; i < 50; ++i) {  // held for 1 s, then the connection closes
      c->send(trigger_frame(true));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  const auto t0 = std::chrono::steady_clock::now();
  auto r = testing::run_dq({"deploy", "--rig", cr.rig, "--ckpt", cr.ckpt, "--steps", "300", "--inference", "sync"});
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  op.join();
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("the controller stream was lost"), std::string::npos) << r.err;
  EXPECT_LT(wall, 15.0);  // not the 30 s of 300 ticks
}

}  // namespace
}  // namespace dq::hw
