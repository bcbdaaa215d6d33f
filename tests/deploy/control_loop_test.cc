// The control loop on the real backend against emulated peers (the emulated arm, an emulated
// ROHand on a pseudo-terminal, playback cameras): every tick each camera's image age is checked
// against the rig's limit, so a camera that goes silent stops the arm within the limit, in one
// line naming it; the limit is the rig's max_image_age, by default three of the camera's frame
// periods; a camera that keeps streaming never trips it. A control thread that blocks between
// ticks is stopped by the heartbeat; slow sync inference is not (the inference watchdog judges it).
#include "deploy/control_loop.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <string>
#include <thread>

#include <Eigen/Geometry>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "hw/backend.h"
#include "hw/rohand_emulator.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq::deploy {
namespace {

// Holds the arm where it starts (the emulated arm's power-on pose, pointing down) with the hand open.
class HoldSource : public ActionSource {
 public:
  int horizon() const override { return 4; }
  int ensemble_dim() const override { return 15; }
  void reserve_observation(const std::vector<episode::CameraInfo>&, ObservationBuffers* b) const override {
    b->max_points = 1;
    b->cloud.coords.assign(3, 0);
    b->cloud.feats.assign(6, 0.0f);
  }
  void build_observation(const std::vector<episode::CameraFrame>&, const std::vector<episode::CameraInfo>&,
                         ObservationBuffers*, StageTimes*) const override {}
  void predict_chunk(const policy::Cloud&, int64_t, Rng&, DecodedChunk* out, StageTimes*) override {
    out->values.assign(4 * 15, 0.0);
    ++calls;
  }
  void to_command(const double*, TcpPose* tcp, std::array<double, 6>* hand, int* code) const override {
    tcp->p = {0.5, 0.0, 0.3};
    tcp->R = Eigen::Vector3d(1, -1, -1).asDiagonal();  // quaternion (0, 1, 0, 0)
    hand->fill(0.0);
    *code = -1;
  }
  int calls = 0;
};

// A rig at 20 Hz whose one camera plays a 6-frame recording (frames 0.1 s apart) once, or looping.
struct SilentRig {
  testing::TempDir tmp{"loop"};
  std::filesystem::path ep = tmp / "ep_000000";
  hw::RoHandEmulator hand;
  std::string arm_log = (tmp / "arm.jsonl").string();  // every command the emulated arm got
  std::string rig_yaml(bool loop, double max_age) {
    return fmt::format("backend: real\ncontrol_hz: 20\narm: {{driver: emulated, log: {}}}\nhand: {{driver: rohand, port: {}}}\n"
                       "cameras:\n  - {{name: cam0, driver: playback, source: {}, loop: {}{}}}\n",
                       arm_log, hand.port(), ep.string(), loop ? "true" : "false",
                       max_age > 0 ? fmt::format(", max_image_age: {}", max_age) : "");
  }
  SilentRig() { testing::write_synthetic_episode(ep, 6, 1); }
  // The steady-clock times of the emulated arm's stops, from its log.
  std::vector<double> stops() const {
    std::vector<double> t;
    std::ifstream in(arm_log);
    for (std::string line; std::getline(in, line);) {
      const auto j = nlohmann::json::parse(line);
      if (j.contains("stop")) t.push_back(j["t"].get<double>());
    }
    return t;
  }
  std::unique_ptr<hw::Backend> backend(bool loop, double max_age = 0) {
    hw::RealBackendOptions o;
    o.rig = hw::parse_rig(rig_yaml(loop, max_age), (tmp / "rig.yaml").string());
    return hw::make_real_backend(o);
  }
};

struct SilentRun {
  std::string where, what;
  int ticks = 0;
  double seconds = 0;
  bool stopped = false;
};

// Runs the loop (at most 3 s of ticks) until the silent camera stops it.
SilentRun run_until_stopped(hw::Backend& b) {
  HoldSource src;
  LoopConfig lc;
  lc.max_steps = 60;
  SilentRun r;
  lc.on_tick = [&r](int t) { r.ticks = t + 1; };
  const auto t0 = std::chrono::steady_clock::now();
  try {
    run_loop(b, src, lc);
    ADD_FAILURE() << "the loop ran all " << r.ticks << " ticks on a camera that went silent";
  } catch (const Error& e) {
    r.where = e.where();
    r.what = e.what();
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.stopped = b.stopped();
  return r;
}

// The camera's last frame comes ~0.5 s after its first; three frame periods (0.3 s) later the
// loop stops the arm, naming the camera and the image's age — not after its 60 ticks (3 s).
TEST(ControlLoop, ACameraThatGoesSilentStopsTheArm) {
  SilentRig rig;
  auto b = rig.backend(/*loop=*/false);
  std::array<double, episode::kMaxCameras> limits{};
  ASSERT_TRUE(b->image_age_limits(&limits));
  EXPECT_NEAR(limits[0], 0.3, 0.005);  // three of the recording's ~0.1 s periods (measured from its stamps)
  const SilentRun r = run_until_stopped(*b);
  EXPECT_EQ(r.where, "camera cam0");
  EXPECT_NE(r.what.find("ms old"), std::string::npos) << r.what;
  EXPECT_NE(r.what.find(fmt::format("more than the {:.0f} ms allowed", 1e3 * limits[0])), std::string::npos) << r.what;
  EXPECT_NE(r.what.find("the arm was stopped"), std::string::npos) << r.what;
  EXPECT_TRUE(r.stopped);
  EXPECT_LT(r.seconds, 2.5);  // ~0.8 s: 0.5 s of frames and the 0.3 s limit (plus a loaded machine's slack)
  EXPECT_LT(r.ticks, 40);
}

// The rig's max_image_age replaces the default.
TEST(ControlLoop, TheRigsImageAgeLimitIsTheOneChecked) {
  SilentRig rig;
  auto b = rig.backend(/*loop=*/false, /*max_age=*/0.15);
  const SilentRun r = run_until_stopped(*b);
  EXPECT_NE(r.what.find("more than the 150 ms allowed"), std::string::npos) << r.what;
  EXPECT_TRUE(r.stopped);
}

// A camera that keeps streaming (the recording looping) runs the loop to its end.
TEST(ControlLoop, AStreamingCameraRunsToTheEnd) {
  SilentRig rig;
  auto b = rig.backend(/*loop=*/true);
  HoldSource src;
  LoopConfig lc;
  lc.max_steps = 24;  // 1.2 s: past the silent camera's stop
  const LoopReport rep = run_loop(*b, src, lc);
  EXPECT_EQ(rep.steps, 24);
  EXPECT_FALSE(b->stopped());
  EXPECT_GT(src.calls, 0);
}

double steady_now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// The control thread blocked outside inference (here in the tick observer; on a rig, a full
// recorder ring over a stalled disk or a driver call that never returns) for 1.5 s against a 0.4 s
// heartbeat: the heartbeat's thread stops the arm while the thread is still blocked — ~0.4 s into
// the stall, as the arm's own log shows — and the loop ends saying so when it runs again. (Before
// the heartbeat only inference was watched: the arm kept its last target unwatched.)
TEST(ControlLoop, AControlThreadThatBlocksIsStoppedByTheHeartbeat) {
  SilentRig rig;
  auto b = rig.backend(/*loop=*/true);
  HoldSource src;
  LoopConfig lc;
  lc.max_steps = 40;
  lc.heartbeat_s = 0.4;
  double stall_from = 0, stall_to = 0;
  lc.on_tick = [&](int t) {
    if (t != 8) return;
    stall_from = steady_now();
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    stall_to = steady_now();
  };
  const LoopReport rep = run_loop(*b, src, lc);
  EXPECT_EQ(rep.stop, StopReason::kHeartbeat) << rep.stop_reason();
  EXPECT_EQ(rep.steps, 8);
  EXPECT_NE(rep.stop_reason().find("heartbeat: no control tick for"), std::string::npos) << rep.stop_reason();
  EXPECT_GT(rep.stalled_s, 0.4);
  EXPECT_TRUE(b->stopped());
  const auto stops = rig.stops();
  ASSERT_FALSE(stops.empty());
  EXPECT_GT(stops.front(), stall_from + 0.4);
  EXPECT_LT(stops.front(), stall_from + 1.0);  // 0.4 s and the 50 ms check, with a loaded machine's slack
  EXPECT_LT(stops.front(), stall_to);          // while the control thread was still blocked
}

// Sync inference longer than the heartbeat's limit is the inference watchdog's to judge (it allows
// 10 s here): the loop runs to its end; and with the heartbeat off (0) so does a blocked tick.
TEST(ControlLoop, SlowSyncInferenceAndAnOffHeartbeatDoNotStopTheArm) {
  SilentRig rig;
  {
    auto b = rig.backend(/*loop=*/true);
    HoldSource src;
    LoopConfig lc;
    lc.max_steps = 8;
    lc.heartbeat_s = 0.3;
    lc.before_inference = [] { std::this_thread::sleep_for(std::chrono::milliseconds(600)); };
    lc.replan_every = 4;  // two policy calls
    const LoopReport rep = run_loop(*b, src, lc);
    EXPECT_EQ(rep.steps, 8) << rep.stop_reason();
    EXPECT_EQ(src.calls, 2);
    EXPECT_EQ(rep.stop, StopReason::kMaxSteps);
    EXPECT_FALSE(b->stopped());
  }
  {
    auto b = rig.backend(/*loop=*/true);
    HoldSource src;
    LoopConfig lc;
    lc.max_steps = 6;
    lc.heartbeat_s = 0;
    lc.on_tick = [](int t) {
      if (t == 2) std::this_thread::sleep_for(std::chrono::milliseconds(500));
    };
    const LoopReport rep = run_loop(*b, src, lc);
    EXPECT_EQ(rep.steps, 6) << rep.stop_reason();
    EXPECT_FALSE(b->stopped());
  }
}

// A backend without cameras at a given control rate that keeps each tick's last commanded pose.
class RateBackend : public hw::Backend {
 public:
  explicit RateBackend(double hz) : hz_(hz) {}
  std::string name() const override { return "rate"; }
  episode::Meta describe() const override {
    episode::Meta m;
    m.control_rate_hz = hz_;
    return m;
  }
  void capture(std::vector<episode::CameraFrame>&, double* stamp) override { *stamp = 0; }
  hw::RobotState state() override {
    hw::RobotState s;
    s.tcp = {0.3, 0.0, 0.2, 1, 0, 0, 0};
    return s;
  }
  void command(const std::vector<std::array<double, 7>>& path, const std::array<double, 6>&) override {
    if (!path.empty()) last = path.back();
  }
  void advance() override {}
  void safe_stop() override {}
  bool stopped() const override { return false; }
  std::array<double, 7> last{0.3, 0.0, 0.2, 1, 0, 0, 0};

 private:
  double hz_;
};

// A target 0.4 m away and turned by 3 rad about z: after one second of ticks the arm was sent
// 0.2 m and 0.6 rad along — the limits in m/s and rad/s — at 10 Hz and at 100 Hz alike (with
// per-tick limits it went 10 times farther at 100 Hz).
class FarSource : public HoldSource {
 public:
  void to_command(const double*, TcpPose* tcp, std::array<double, 6>* hand, int* code) const override {
    tcp->p = {0.7, 0.0, 0.2};
    tcp->R = Eigen::AngleAxisd(3.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    hand->fill(0.0);
    *code = -1;
  }
};

TEST(ControlLoop, SpeedLimitsHoldAtAnyControlRate) {
  for (double hz : {10.0, 100.0}) {
    RateBackend b(hz);
    FarSource src;
    LoopConfig lc;
    lc.safety.max_speed = 0.2;
    lc.safety.max_angular_speed = 0.6;
    lc.max_steps = static_cast<int>(hz);  // one second
    run_loop(b, src, lc);
    const Eigen::Vector3d moved(b.last[0] - 0.3, b.last[1], b.last[2] - 0.2);
    EXPECT_NEAR(moved.norm(), 0.2, 1e-9) << hz << " Hz";
    const double angle = 2 * std::acos(std::min(1.0, std::abs(b.last[3])));
    EXPECT_NEAR(angle, 0.6, 1e-6) << hz << " Hz";
  }
}

}  // namespace
}  // namespace dq::deploy
