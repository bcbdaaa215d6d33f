// dq calibrate capture / solve through the CLI edge: exit codes and one-line errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

using testing::run_dq;

TEST(CalibrateCli, CaptureAndSolveOnTheSimCell) {
  testing::TempDir tmp("calib_cli");
  const std::string cap = (tmp / "cap").string();
  auto r = run_dq({"calibrate", "capture", "--backend", "sim", "--out", cap, "--views", "8", "--seed", "3"});
  ASSERT_EQ(r.code, 0) << r.err;
  r = run_dq({"calibrate", "solve", cap, "--name", "run1"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("run1"), std::string::npos) << r.out;
  const auto cal = std::filesystem::path(cap) / "calibrations" / "run1";
  EXPECT_TRUE(std::filesystem::exists(cal / "calibration.json"));

  // Recordings take the calibration's extrinsics and cite it (the sim cell renders the truth).
  r = run_dq({"collect", "--task", "pick_place", "--episodes", "1", "--seed", "0", "--resolution", "64x48",
              "--out", (tmp / "data").string(), "--calib", cal.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  r = run_dq({"collect", "--task", "pick_place", "--episodes", "1", "--seed", "0", "--resolution", "64x48",
              "--out", (tmp / "truth").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto meta = nlohmann::json::parse(fs::read_file(tmp / "data" / "ep_000000" / "meta.json"));
  const auto truth = nlohmann::json::parse(fs::read_file(tmp / "truth" / "ep_000000" / "meta.json"));
  const auto calj = nlohmann::json::parse(fs::read_file(cal / "calibration.json"));
  EXPECT_EQ(meta["extra"]["calibration"]["sha256"].get<std::string>(), fs::read_file(cal / "calibration.json.sha256").substr(0, 64));
  ASSERT_EQ(meta["cameras"].size(), 2u);
  for (size_t c = 0; c < 2; ++c) {
    const auto& cam = meta["cameras"][c];
    const nlohmann::json* want = nullptr;
    for (const auto& [serial, cc] : calj["cameras"].items())
      if (cc["name"] == cam["name"]) want = &cc;
    ASSERT_NE(want, nullptr) << cam["name"];
    double to_cal = 0, to_truth = 0;
    for (int k = 0; k < 16; ++k) {
      to_cal += std::abs(cam["base_T_cam"][k].get<double>() - (*want)["base_T_cam"][k].get<double>());
      to_truth += std::abs(cam["base_T_cam"][k].get<double>() - truth["cameras"][c]["base_T_cam"][k].get<double>());
    }
    EXPECT_LT(to_cal, 1e-12) << cam["name"];
    EXPECT_GT(to_truth, 1e-7) << cam["name"] << ": the calibration is not exactly the truth";
    EXPECT_LT(to_truth, 0.05) << cam["name"];
  }
  r = run_dq({"collect", "--task", "pick_place", "--episodes", "1", "--no-images", "--out", (tmp / "bad").string(),
              "--calib", (tmp / "nothing").string()});
  EXPECT_EQ(r.code, 1) << r.err;

  // Through the rig file: its calibration, cameras and rate are collect's defaults.
  const auto rig = tmp / "rig.yaml";
  std::ofstream(rig) << "backend: sim\ncalibration: " << cal.string() << "\ncontrol_hz: 15\n"
                     << "sim: {width: 64, height: 48, wrist: false}\n";
  r = run_dq({"collect", "--rig", rig.string(), "--task", "pick_place", "--episodes", "1", "--seed", "0", "--out",
              (tmp / "rigdata").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const auto rmeta = nlohmann::json::parse(fs::read_file(tmp / "rigdata" / "ep_000000" / "meta.json"));
  EXPECT_EQ(rmeta["extra"]["calibration"]["sha256"], meta["extra"]["calibration"]["sha256"]);
  EXPECT_EQ(rmeta["cameras"][0]["base_T_cam"], meta["cameras"][0]["base_T_cam"]);
  EXPECT_EQ(rmeta["cameras"][0]["width"], 64);
  EXPECT_DOUBLE_EQ(rmeta["control_rate_hz"].get<double>(), 15.0);
  r = run_dq({"collect", "--rig", rig.string(), "--backend", "sim", "--task", "pick_place", "--out",
              (tmp / "both").string()});
  EXPECT_EQ(r.code, 2) << r.err;
}

TEST(RigCli, ARealRigWithoutItsDevicesIsRefusedInOneLine) {
  testing::TempDir tmp("rig_cli");
  const auto rig = tmp / "rig.yaml";
  std::ofstream(rig) << "backend: real\narm: {driver: flexiv, serial: Rizon4-1}\n";
  const std::string out = (tmp / "out").string(), ckpt = testing::source_path("sample_data/policies/pick_place_dqrise").string();
  const auto proto = tmp / "protocol.yaml";
  std::ofstream(proto) << "task: pick_place\ntrials: 1\nphases: [grasp]\npolicies:\n  - {name: P, ckpt: " << ckpt << "}\n";
  // deploy, collect and eval drive a real rig (tests/cli/rig_*_test.cc), but not one they lack a
  // driver or a device for: one line naming the rig file, before anything moves.
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"deploy", "--rig", rig.string(), "--ckpt", ckpt},
           {"collect", "--rig", rig.string(), "--task", "pick_place", "--out", out},
           {"eval", "--rig", rig.string(), proto.string(), "--out", out}}) {
    auto r = run_dq(args);
    EXPECT_EQ(r.code, 1) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find(rig.string()), std::string::npos) << args[0] << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args[0] << ": " << r.err;
  }
}

TEST(CalibrateCli, BadInputExitsOneWithOneLine) {
  testing::TempDir tmp("calib_cli");
  const std::string cap = (tmp / "cap").string();
  auto r = run_dq({"calibrate", "capture", "--backend", "sim", "--out", cap, "--views", "2"});
  ASSERT_EQ(r.code, 0) << r.err;
  r = run_dq({"calibrate", "solve", cap});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("dq calibrate solve: error: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("too few views"), std::string::npos) << r.err;
  // The error is one line (the last; progress lines of the detection may precede it).
  const std::string last = r.err.substr(r.err.rfind('\n', r.err.size() - 2) + 1);
  EXPECT_EQ(last.rfind("dq calibrate solve: error: ", 0), 0u) << r.err;
  EXPECT_NE(last.find("too few views: the board was seen in 2 of 2 views"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), ':') > 0 && r.err.find("error") == r.err.rfind("error"), true) << r.err;
  r = run_dq({"calibrate", "solve", (tmp / "nothing").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("no such capture folder"), std::string::npos) << r.err;
}

TEST(CalibrateCli, RealRigIsRefusedClearly) {
  testing::TempDir tmp("calib_cli");
  const auto rig = tmp / "rig.yaml";
  std::ofstream(rig) << "backend: real\ncameras:\n  - {name: global_left, serial: '123'}\n";
  auto r = run_dq({"calibrate", "capture", "--rig", rig.string(), "--out", (tmp / "cap").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("backend 'real'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("works in simulation only"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  r = run_dq({"calibrate", "capture", "--backend", "flexiv", "--out", (tmp / "cap").string()});
  EXPECT_EQ(r.code, 2) << r.err;
  std::ofstream(rig) << "backend: sim\nsim: {width: 320, height: 240, bogus: 1}\n";
  r = run_dq({"calibrate", "capture", "--rig", rig.string(), "--out", (tmp / "cap").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("sim.bogus"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace dq
