// The control loop executes step t - t0 of the chunk observed at tick t0 at tick t: a source
// whose chunk encodes (t0, h) in its TCP target and a backend that records what it is sent
// check it in sync mode (every replan interval) and in async mode with chunks that arrive
// late (their first d steps are skipped, never shifted).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "deploy/control_loop.h"

namespace dq::deploy {
namespace {

// Chunk of observation tick t0, step h: x = 0.40 + 1e-4 t0, y = -0.10 + 1e-4 h (inside the
// safety box, far below the per-tick limits), identity rotation, hand joint 0 = t0 + h.
class EncodingSource : public ActionSource {
 public:
  explicit EncodingSource(int horizon, int delay_ms = 0) : horizon_(horizon), delay_ms_(delay_ms) {}
  int horizon() const override { return horizon_; }
  int ensemble_dim() const override { return 15; }
  void reserve_observation(const std::vector<episode::CameraInfo>&, ObservationBuffers* b) const override {
    b->max_points = 1;
    b->cloud.coords.assign(3, 0);
    b->cloud.feats.assign(6, 0.0f);
  }
  void build_observation(const std::vector<episode::CameraFrame>&, const std::vector<episode::CameraInfo>&,
                         ObservationBuffers*, StageTimes*) const override {}
  void predict_chunk(const policy::Cloud&, int64_t t0, Rng&, DecodedChunk* out, StageTimes*) override {
    if (delay_ms_) std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms_));
    out->values.assign(static_cast<size_t>(horizon_) * 15, 0.0);
    for (int h = 0; h < horizon_; ++h) {
      double* v = &out->values[static_cast<size_t>(h) * 15];
      v[0] = 0.40 + 1e-4 * static_cast<double>(t0);
      v[1] = -0.10 + 1e-4 * h;
      v[2] = 0.20;
      v[3] = 1, v[7] = 1;  // 6-D identity: first two columns
      v[9] = static_cast<double>(t0 + h);
    }
  }
  void to_command(const double* v, TcpPose* tcp, std::array<double, 6>* hand, int* code) const override {
    tcp->p = {v[0], v[1], v[2]};
    tcp->R.setIdentity();
    for (int j = 0; j < 6; ++j) (*hand)[j] = v[9 + j];
    *code = -1;
  }

 private:
  int horizon_, delay_ms_;
};

// Records, per tick, the last TCP target and the hand command it was sent (nothing = -1).
class RecordingBackend : public hw::Backend {
 public:
  explicit RecordingBackend(double period_ms) : period_(period_ms) {}
  std::string name() const override { return "recording"; }
  episode::Meta describe() const override {
    episode::Meta m;
    m.control_rate_hz = period_ > 0 ? 1000.0 / period_ : 100;  // unpaced: as at 100 Hz (the safety filter's rate)
    return m;
  }
  void capture(std::vector<episode::CameraFrame>&, double* stamp) override { *stamp = 0; }
  hw::RobotState state() override {
    hw::RobotState s;
    s.tcp = {0.40, -0.10, 0.20, 1, 0, 0, 0};
    return s;
  }
  void command(const std::vector<std::array<double, 7>>& path, const std::array<double, 6>& hand) override {
    sent.push_back(path.empty() ? std::array<double, 7>{-1, -1, -1, 0, 0, 0, 0} : path.back());
    hands.push_back(path.empty() ? -1.0 : hand[0]);
  }
  void advance() override {
    if (period_ > 0) std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(period_));
  }
  void safe_stop() override {}
  bool stopped() const override { return false; }
  std::vector<std::array<double, 7>> sent;
  std::vector<double> hands;

 private:
  double period_;
};

// Decodes the commanded tick's (t0, h) and checks t0 + h == t.
void expect_steps_match_ticks(const RecordingBackend& b, int first_commanded_allowed) {
  int checked = 0;
  for (size_t t = 0; t < b.sent.size(); ++t) {
    if (b.sent[t][0] < 0) {
      EXPECT_LE(static_cast<int>(t), first_commanded_allowed) << "no command at tick " << t;
      continue;
    }
    const long t0 = std::lround((b.sent[t][0] - 0.40) / 1e-4);
    const long h = std::lround((b.sent[t][1] + 0.10) / 1e-4);
    EXPECT_EQ(t0 + h, static_cast<long>(t)) << "tick " << t << " executed step " << h << " of the chunk from tick " << t0;
    EXPECT_EQ(std::lround(b.hands[t]), static_cast<long>(t)) << "tick " << t;
    ++checked;
  }
  EXPECT_GT(checked, static_cast<int>(b.sent.size()) / 2);
}

TEST(ChunkTiming, SyncModeExecutesStepTMinusT0) {
  for (int replan : {1, 2, 4, 8}) {
    SCOPED_TRACE(::testing::Message() << "replan " << replan);
    EncodingSource src(8);
    RecordingBackend b(0);
    LoopConfig lc;
    lc.replan_every = replan;
    lc.max_steps = 40;
    auto rep = run_loop(b, src, lc);
    ASSERT_EQ(b.sent.size(), 40u);
    expect_steps_match_ticks(b, 0);
    EXPECT_EQ(rep.replans, 40 / replan);
  }
}

TEST(ChunkTiming, AsyncModeSkipsTheStepsOfLateChunks) {
  // Inference takes ~2.5 periods: each chunk arrives 2-3 ticks after its observation.
  EncodingSource src(16, 25);
  RecordingBackend b(10);
  LoopConfig lc;
  lc.inference = InferenceMode::kAsync;
  lc.replan_every = 4;
  lc.max_steps = 60;
  auto rep = run_loop(b, src, lc);
  ASSERT_EQ(b.sent.size(), 60u);
  EXPECT_GE(rep.delay_ticks.median_ms, 1.0) << "the chunks were not late; the test needs slower inference";
  expect_steps_match_ticks(b, 8);
}

// A pause (LoopConfig::enabled false for ticks 6-10): the arm is sent nothing (holds), the
// policy is not called, and on resume the loop replans at once from that tick's observation —
// no step of a chunk observed before the pause is executed after it.
TEST(ChunkTiming, APauseHoldsTheArmAndTheLoopReplansOnResume) {
  for (bool async : {false, true}) {
    SCOPED_TRACE(async ? "async" : "sync");
    EncodingSource src(8, async ? 15 : 0);
    RecordingBackend b(async ? 10 : 0);
    LoopConfig lc;
    lc.inference = async ? InferenceMode::kAsync : InferenceMode::kSync;
    lc.replan_every = 4;
    lc.max_steps = 30;
    int tick = 0;
    lc.on_tick = [&](int t) { tick = t; };
    lc.enabled = [&] { return tick < 6 || tick > 10; };
    auto rep = run_loop(b, src, lc);
    ASSERT_EQ(b.sent.size(), 30u);
    EXPECT_EQ(rep.pauses, 1);
    EXPECT_EQ(rep.paused_ticks, 5);
    for (int t = 6; t <= 10; ++t) EXPECT_LT(b.sent[t][0], 0) << "tick " << t << " moved the arm during the pause";
    int after = 0;
    for (int t = 11; t < 30; ++t) {
      if (b.sent[t][0] < 0) continue;  // async: the first chunk after the resume is still being computed
      const long t0 = std::lround((b.sent[t][0] - 0.40) / 1e-4);
      const long h = std::lround((b.sent[t][1] + 0.10) / 1e-4);
      EXPECT_GE(t0, 11) << "tick " << t << " executed a chunk observed before the resume";
      EXPECT_EQ(t0 + h, t) << "tick " << t;
      ++after;
    }
    EXPECT_GT(after, 12);
    if (!async) {
      EXPECT_EQ(std::lround((b.sent[11][0] - 0.40) / 1e-4), 11) << "the loop replans at the resume tick";
      EXPECT_EQ(rep.replans, 2 + 5) << "ticks 0, 4, then 11, 15, 19, 23, 27";
    }
  }
}

}  // namespace
}  // namespace dq::deploy
