// One trial of a protocol through deploy/trial_runner.h on the tiny run (sim cell, 64x48): the
// plan takes the policy's training resolution and the trained DDIM steps, a bad step count is
// refused naming the option; the trial's result lists the protocol's phases in order with the
// run's deploy settings and the ticks run; with video and recording on it writes the trial's video
// and plot under out/videos/<policy>/ and a recorded episode that validates, and the same trial run
// again (same placement, same sampling seed) gives the same result.
#include "deploy/trial_runner.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"
#include "tests/deploy/tiny_run.h"
#include "tests/testing/testing.h"

namespace dq::deploy {
namespace {

namespace stdfs = std::filesystem;

TEST(TrialRunner, ATrialRunsRecordsAndFilmsAndIsRepeatable) {
  testing::TempDir dir("dq-trial");
  std::string err;
  ASSERT_TRUE(testing::make_tiny_run(dir.path(), &err)) << err;
  const std::string run = (dir / "run").string();
  const Protocol p = parse_protocol(
      "task: pick_place\ntrials: 2\nseed_start: 100000\nphases: [grasp, place]\nmax_steps: 12\npolicies:\n  - {name: tiny, ckpt: " +
          run + "}\n",
      "p.yaml");
  const auto plans = plan_trials(p, "p.yaml", 0, 0, -1, /*video=*/true);
  ASSERT_EQ(plans.size(), 1u);
  EXPECT_EQ(plans[0].res.width, 64);
  EXPECT_EQ(plans[0].res.height, 48);
  EXPECT_TRUE(plans[0].res.trained);
  EXPECT_EQ(plans[0].steps_used, 4);  // the tiny run's trained DDIM steps
  EXPECT_GT(plans[0].num_codes, 0);
  EXPECT_THROW(plan_trials(p, "p.yaml", 0, 0, 5000, false), UsageError);

  TrialSetup s;
  s.protocol_path = "p.yaml";
  s.out = (dir / "eval").string();
  s.record = (dir / "rec").string();
  s.video = true;
  s.video_codec = exports::VideoCodec::png;  // no encoder needed
  const TrialResult r = run_trial(s, p, p.policies[0], plans[0], 1, /*warn_cameras=*/false);
  EXPECT_EQ(r.policy, "tiny");
  EXPECT_EQ(r.trial, 1);
  EXPECT_EQ(r.seed, 100001u);
  ASSERT_EQ(r.phases.size(), 2u);
  EXPECT_EQ(r.phases[0].first, "grasp");
  EXPECT_EQ(r.phases[1].first, "place");
  EXPECT_GT(r.steps, 0);
  EXPECT_LE(r.steps, 12);
  EXPECT_EQ(r.extra["inference_steps"], 4);
  EXPECT_TRUE(r.extra.contains("ensemble") && r.extra.contains("replan_every"));
  ASSERT_TRUE(r.extra.contains("video") && r.extra.contains("plot") && r.extra.contains("episode"));
  EXPECT_TRUE(stdfs::exists(dir / "eval" / r.extra["video"].get<std::string>()));
  EXPECT_TRUE(stdfs::exists(dir / "eval" / r.extra["plot"].get<std::string>()));
  EXPECT_EQ(r.extra["plot"], "videos/tiny/trial_001_plot.png");
  const auto ep = episode::Episode::open(r.extra["episode"].get<std::string>());
  EXPECT_EQ(ep.num_frames(), r.steps);
  EXPECT_EQ(ep.meta().extra["eval"]["seed"], 100001);
  const auto v = episode::validate(ep.dir());
  EXPECT_TRUE(v.clean()) << ep.dir() << ": " << (v.problems.empty() ? "" : v.problems[0].what);

  TrialSetup plain;
  plain.protocol_path = "p.yaml";
  plain.out = (dir / "eval2").string();
  const TrialResult again = run_trial(plain, p, p.policies[0], plans[0], 1, false);
  EXPECT_EQ(again.steps, r.steps);
  EXPECT_EQ(again.phases, r.phases);
  EXPECT_EQ(again.extra["stop_reason"], r.extra["stop_reason"]);
  EXPECT_FALSE(again.extra.contains("video"));
}

}  // namespace
}  // namespace dq::deploy
