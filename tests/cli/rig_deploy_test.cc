// dq deploy --rig on a real-backend rig, end to end against emulated peers: the shipped policy
// sees a recorded episode's cameras (playback), drives the emulated arm and an emulated ROHand on
// a pseudo-terminal, and the rollout is recorded; a hand that stops answering ends the run with the
// arm stopped and one line naming the port; collect on a rig without a VR controller is refused in
// one line; on a terminal Enter enables the arm, Space pauses and resumes it, another key stops it.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <unistd.h>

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

namespace dq::hw {
namespace {

// The emulated arm starts at (0.5, 0, 0.3); the rig's safety box keeps it within 6 cm of there.
std::string rig_text(const std::string& hand_port) {
  const std::string ep = testing::source_path("sample_data/pick_place/ep_000000").string();
  return "backend: real\ncontrol_hz: 10\nsafety: {box_min: [0.44, -0.06, 0.24], box_max: [0.56, 0.06, 0.36]}\n"
         "arm: {driver: emulated}\nhand: {driver: rohand, port: " + hand_port +
         "}\ncameras:\n  - {name: global_left, driver: playback, source: " + ep +
         "}\n  - {name: global_right, driver: playback, source: " + ep + "}\n";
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

}  // namespace
}  // namespace dq::hw
