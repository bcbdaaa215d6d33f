// dq eval --rig on a real-backend rig against emulated peers: the operator (stdin, scripted here)
// starts each trial and scores each phase; the trial JSONs and the table are the sim ones; "q"
// stops and the same command resumes with the trials left; a protocol saying backend real without
// a rig is refused. With a VR controller in the rig the trials run hold-to-run: nobody holding the
// trigger, the arm holds for every tick.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "core/fs.h"
#include "hw/rohand_emulator.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

// Runs dq with `answers` as its standard input.
testing::CliResult run_with_input(const std::vector<std::string>& args, const std::string& answers) {
  int fds[2];
  EXPECT_EQ(pipe(fds), 0);
  EXPECT_EQ(write(fds[1], answers.data(), answers.size()), static_cast<ssize_t>(answers.size()));
  close(fds[1]);
  testing::StdinFrom in(fds[0]);
  close(fds[0]);
  return testing::run_dq(args);
}

TEST(RigEval, TheOperatorScoresEachPhaseAndTheProtocolResumes) {
  testing::TempDir tmp("rigeval");
  RoHandEmulator hand;
  const std::string ep = testing::source_path("sample_data/pick_place/ep_000000").string();
  const auto rig = (tmp / "rig.yaml").string();
  std::ofstream(rig) << "backend: real\ncontrol_hz: 20\narm: {driver: emulated}\nhand: {driver: rohand, port: " << hand.port()
                     << "}\ncameras:\n  - {name: global_left, driver: playback, source: " << ep
                     << "}\n  - {name: global_right, driver: playback, source: " << ep << "}\n";
  const auto ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  const auto proto = (tmp / "protocol.yaml").string();
  std::ofstream(proto) << "task: pick_place\ntrials: 3\nseed_start: 0\nphases: [grasp, place]\nmax_steps: 6\npolicies:\n"
                          "  - {name: DQ-RISE, ckpt: " << ckpt << "}\n";
  const auto out = (tmp / "eval").string();
  // Trial 1: grasp yes, place no (an unclear answer is asked again); trial 2: both no; then q.
  auto r = run_with_input({"eval", proto, "--rig", rig, "--out", out}, "\ny\nmaybe\nn\n\nn\nn\nq\n");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(out) / "trials/DQ-RISE/trial_000.json"));
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(out) / "trials/DQ-RISE/trial_001.json"));
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(out) / "trials/DQ-RISE/trial_002.json"));
  EXPECT_NE(r.err.find("phase 'place' reached?"), std::string::npos) << r.err;
  const auto t0 = nlohmann::json::parse(fs::read_file((std::filesystem::path(out) / "trials/DQ-RISE/trial_000.json").string()));
  EXPECT_EQ(t0["extra"]["scored_by"], "operator") << t0.dump();
  // Resume: only the third trial runs; grasp and place yes.
  r = run_with_input({"eval", proto, "--rig", rig, "--out", out}, "\ny\ny\n");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("1 to run"), std::string::npos) << r.err;
  const std::string md = fs::read_file((std::filesystem::path(out) / "results.md").string());
  EXPECT_NE(md.find("67% (2/3"), std::string::npos) << md;  // grasp
  EXPECT_NE(md.find("33% (1/3"), std::string::npos) << md;  // place
  // The input ending before a trial is scored: no trial written, an error.
  std::ofstream(proto) << "task: pick_place\ntrials: 4\nseed_start: 0\nphases: [grasp, place]\nmax_steps: 6\npolicies:\n"
                          "  - {name: DQ-RISE, ckpt: " << ckpt << "}\n";
  r = run_with_input({"eval", proto, "--rig", rig, "--out", out}, "\ny\n");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(out) / "trials/DQ-RISE/trial_003.json"));
  // A protocol for the rig without one.
  std::ofstream(proto) << "task: pick_place\ntrials: 1\nbackend: real\nphases: [grasp]\npolicies:\n  - {name: P, ckpt: " << ckpt << "}\n";
  r = testing::run_dq({"eval", proto, "--out", out});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--rig"), std::string::npos) << r.err;
}

// A calibration that lacks one of the rig's cameras is refused when the devices are first
// connected, before the operator is asked to set any scene.
TEST(RigEval, ACalibrationWithoutTheRigsCameraIsRefusedBeforeAnyTrial) {
  testing::TempDir tmp("rigeval");
  RoHandEmulator hand;
  const std::string ep = testing::source_path("sample_data/pick_place/ep_000000").string();
  const auto cal = tmp / "cal";
  std::filesystem::create_directories(cal);
  const std::string I = "[1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]";
  std::ofstream(cal / "calibration.json")
      << R"({"format": "dq-calibration", "board_mount": "table", "base_T_board": )" << I
      << R"(, "cameras": {"750612070851": {"name": "global_left", "mount": "fixed", "base_T_cam": )" << I
      << R"(, "K": [600, 0, 320, 0, 600, 240, 0, 0, 1]}}})";
  const auto rig = (tmp / "rig.yaml").string();
  std::ofstream(rig) << "backend: real\ncalibration: " << cal.string() << "\ncontrol_hz: 20\narm: {driver: emulated}\n"
                     << "hand: {driver: rohand, port: " << hand.port() << "}\ncameras:\n"
                     << "  - {name: global_left, driver: playback, source: " << ep << "}\n"
                     << "  - {name: global_right, driver: playback, source: " << ep << "}\n";
  const auto ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  const auto proto = (tmp / "protocol.yaml").string();
  std::ofstream(proto) << "task: pick_place\ntrials: 1\nseed_start: 0\nphases: [grasp]\nmax_steps: 4\npolicies:\n"
                          "  - {name: P, ckpt: " << ckpt << "}\n";
  const auto r = run_with_input({"eval", proto, "--rig", rig, "--out", (tmp / "eval").string()}, "\ny\n");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("no extrinsics for the rig's camera 'global_right'"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("set the scene"), std::string::npos) << r.err;
}

// A rig with a VR controller that nobody holds: the trial runs its ticks with the arm held (every
// tick paused), and is scored as usual.
TEST(RigEval, WithAControllerTheTrialsAreHoldToRun) {
  testing::TempDir tmp("rigeval");
  RoHandEmulator hand;
  const std::string ep = testing::source_path("sample_data/pick_place/ep_000000").string();
  const auto rig = (tmp / "rig.yaml").string();
  std::ofstream(rig) << "backend: real\ncontrol_hz: 20\narm: {driver: emulated}\nhand: {driver: rohand, port: " << hand.port()
                     << "}\nvr: {driver: webxr, port: 0}\ncameras:\n  - {name: global_left, driver: playback, source: " << ep
                     << "}\n  - {name: global_right, driver: playback, source: " << ep << "}\n";
  const auto ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  const auto proto = (tmp / "protocol.yaml").string();
  std::ofstream(proto) << "task: pick_place\ntrials: 1\nseed_start: 0\nphases: [grasp]\nmax_steps: 6\npolicies:\n"
                          "  - {name: DQ-RISE, ckpt: " << ckpt << "}\n";
  const auto out = (tmp / "eval").string();
  auto r = run_with_input({"eval", proto, "--rig", rig, "--out", out}, "\nn\n");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("hold-to-run"), std::string::npos) << r.err;
  const auto t0 = nlohmann::json::parse(fs::read_file((std::filesystem::path(out) / "trials/DQ-RISE/trial_000.json").string()));
  EXPECT_EQ(t0["extra"]["paused_ticks"], 6) << t0.dump();
  EXPECT_EQ(t0["extra"]["replans"], 0) << t0.dump();
}

}  // namespace
}  // namespace dq::hw
