// The offline replay evaluation (deploy/replay.h) on a tiny trained run: every frame of the
// episode is compared once (chunks every `replan` frames, their first `replan` steps), the code is
// scored against the episode's own re-indexed labels (same quantizer), the sums are finite, and
// the same episode replayed again gives the same numbers (each episode starts from the seed).
#include "deploy/replay.h"

#include <gtest/gtest.h>

#include <cmath>

#include "data_formats/episode.h"
#include "tests/deploy/tiny_run.h"
#include "tests/testing/testing.h"

namespace dq::deploy {
namespace {

TEST(Replay, EveryFrameIsComparedOnceAndTheResultIsSeeded) {
  testing::TempDir dir("dq-replay");
  std::string err;
  ASSERT_TRUE(testing::make_tiny_run(dir.path(), &err)) << err;
  PolicyRunner runner((dir / "run").string());
  const auto ds = episode::Dataset::open(dir / "data");
  const auto ep = ds.episode(0);
  const int replan = 3;
  int chunks = 0;
  const ReplayStats a = replay_episode(ep, replan, 7, runner, [&] { ++chunks; });
  EXPECT_EQ(a.n, ep.num_frames());
  EXPECT_EQ(chunks, (ep.num_frames() + replan - 1) / replan);
  EXPECT_EQ(a.n_code, ep.num_frames());  // labelled by the run's own quantizer
  EXPECT_EQ(a.other_labels, 0);
  EXPECT_EQ(a.n_hand, ep.num_frames());  // the executed code's hand state against the recorded hand action
  EXPECT_EQ(a.n_grip, 0);
  EXPECT_TRUE(std::isfinite(a.pos) && std::isfinite(a.rot));
  EXPECT_GT(a.pos_mm(), 0);
  EXPECT_GE(a.code_acc(), 0.0);
  EXPECT_LE(a.code_acc(), 1.0);
  const ReplayStats b = replay_episode(ep, replan, 7, runner);
  EXPECT_EQ(a.pos, b.pos);
  EXPECT_EQ(a.rot, b.rot);
  EXPECT_EQ(a.code_ok, b.code_ok);
  nlohmann::json j;
  a.fill(j);
  EXPECT_EQ(j["actions_compared"], a.n);
  EXPECT_DOUBLE_EQ(j["tcp_position_error_mm"].get<double>(), a.pos_mm());
  EXPECT_EQ(j["hand_code_steps"], a.n_code);
  EXPECT_DOUBLE_EQ(j["hand_joint_error_rad"].get<double>(), a.hand_rad());
  EXPECT_FALSE(j.contains("gripper_error_mm"));
}

}  // namespace
}  // namespace dq::deploy
