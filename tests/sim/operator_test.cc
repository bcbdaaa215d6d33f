// The teleop mapping (clutch semantics) and the scripted operator: it succeeds on a few
// seeds, records failures as failures, and varies its hand closure between demos; deliberately
// wrong operators fail the phase they get wrong.
#include "sim/operator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <optional>
#include <set>

#include "core/error.h"
#include "sim/episode_runner.h"
#include "sim/teleop.h"

namespace dq::sim {
namespace {

TEST(Teleop, ClutchHoldsAndResumesWithoutJump) {
  TeleopMapper m;
  Pose cmd;
  cmd.p = {0.4, 0.0, 0.3};
  TeleopInput in;
  in.controller.p = {1.0, 2.0, 3.0};
  in.clutch = true;
  Pose t = m.arm_target(in, cmd);  // engage: no motion yet
  EXPECT_NEAR((t.p - cmd.p).norm(), 0, 1e-12);
  in.controller.p += Eigen::Vector3d(0.05, 0, 0);
  t = m.arm_target(in, cmd);
  EXPECT_NEAR((t.p - Eigen::Vector3d(0.45, 0, 0.3)).norm(), 0, 1e-12);
  cmd = t;
  // Pause: the controller moves, the arm holds.
  in.clutch = false;
  in.controller.p += Eigen::Vector3d(-0.3, 0.2, 0);
  t = m.arm_target(in, cmd);
  EXPECT_NEAR((t.p - cmd.p).norm(), 0, 1e-12);
  // Resume: the current controller pose is the new reference -> no jump.
  in.clutch = true;
  t = m.arm_target(in, cmd);
  EXPECT_NEAR((t.p - cmd.p).norm(), 0, 1e-12);
  in.controller.p += Eigen::Vector3d(0, 0, -0.02);
  in.controller.q = exp_rotation({0, 0, 0.3}) * in.controller.q;
  t = m.arm_target(in, cmd);
  EXPECT_NEAR((t.p - (cmd.p + Eigen::Vector3d(0, 0, -0.02))).norm(), 0, 1e-12);
  EXPECT_NEAR(rotation_error(cmd.q, t.q).z(), 0.3, 1e-9);
}

TEST(Teleop, GloveChannelsMapToHandRanges) {
  TeleopInput in;
  in.glove = {0, 0.5, 1, 1.5, -1, 1};
  auto h = TeleopMapper().hand_target(in);
  const auto& r = hand_joint_ranges();
  EXPECT_DOUBLE_EQ(h[0], r[0].lo);
  EXPECT_DOUBLE_EQ(h[1], 0.5 * (r[1].lo + r[1].hi));
  EXPECT_DOUBLE_EQ(h[3], r[3].hi);  // clamped
  EXPECT_DOUBLE_EQ(h[4], r[4].lo);
  EXPECT_DOUBLE_EQ(h[5], r[5].hi);
}

EpisodeResult run(uint64_t seed, std::vector<episode::Frame>* frames, double limit = 0,
                  const std::string& task = "pick_place", HandStyle hand = HandStyle::kScripted) {
  EpisodeConfig cfg;
  cfg.task = task;
  cfg.hand = hand;
  cfg.seed = seed;
  cfg.render = false;
  cfg.time_limit = limit;
  EpisodeRunner r(cfg);
  return r.run([&](const episode::Frame& f, const std::vector<episode::CameraFrame>&) {
    if (frames) frames->push_back(f);
  });
}

TEST(ScriptedOperator, PickPlaceSucceedsOnSeveralSeeds) {
  int ok = 0;
  for (uint64_t seed : {0, 1, 2}) {
    auto r = run(seed, nullptr);
    EXPECT_EQ(r.phases.size(), 2u);
    if (r.success) {
      ++ok;
      EXPECT_EQ(r.outcome, "success");
      EXPECT_TRUE(r.phases[0].success && r.phases[1].success);
      EXPECT_LT(r.phases[0].frame, r.phases[1].frame);
    }
  }
  EXPECT_EQ(ok, 3);
}

// After frame `after`, the operator paused the arm (clutch released) and engaged it again: the
// clutch regrip between two strokes.
bool paused_then_resumed(const std::vector<episode::Frame>& fr, int64_t after) {
  bool paused = false;
  for (const auto& f : fr) {
    if (f.seq <= after) continue;
    if (f.clutch == 0) paused = true;
    if (paused && f.clutch == 1) return true;
  }
  return false;
}

TEST(ScriptedOperator, OpenJarHooksAndTwistsWithClutchRegrips) {
  for (uint64_t seed : {0, 1}) {
    std::vector<episode::Frame> fr;
    auto r = run(seed, &fr, 0, "open_jar");
    EXPECT_TRUE(r.success) << "seed " << seed << ": " << r.reason;
    EXPECT_TRUE(paused_then_resumed(fr, r.phases[0].frame)) << "seed " << seed;
  }
}

TEST(ScriptedOperator, OpenOvenHooksThenPullsInTwoClutchStrokes) {
  for (uint64_t seed : {0, 1, 2}) {
    std::vector<episode::Frame> fr;
    auto r = run(seed, &fr, 0, "open_oven");
    EXPECT_TRUE(r.success) << "seed " << seed << ": " << r.reason;
    ASSERT_EQ(r.phases.size(), 2u);
    EXPECT_LT(r.phases[0].frame, r.phases[1].frame) << "hook comes before open";
    EXPECT_TRUE(paused_then_resumed(fr, r.phases[0].frame)) << "seed " << seed;
  }
}

// pour: the scripted operator grasps the cup, then pours the grains into the bowl, in that order.
TEST(ScriptedOperator, PourGraspsThenTurnsTheCupOverTheBowl) {
  for (uint64_t seed : {0, 2, 3}) {
    auto r = run(seed, nullptr, 0, "pour");
    ASSERT_EQ(r.phases.size(), 2u);
    EXPECT_TRUE(r.success) << "seed " << seed << ": " << r.reason;
    EXPECT_LT(r.phases[0].frame, r.phases[1].frame) << "grasp comes before pour";
  }
}

// A deliberately wrong operator: the task's scripted operator in EpisodeRunner, except that once
// phase `after` is reached `wrong` rewrites its teleop input (given the input at that moment).
// Returns the number of phases reached (they are reached in order).
int phases_reached_by_wrong_operator(const std::string& task, uint64_t seed, int after,
                                     const std::function<void(TeleopInput&, const TeleopInput& at)>& wrong) {
  EpisodeConfig cfg;
  cfg.task = task;
  cfg.seed = seed;
  cfg.render = false;
  std::optional<TeleopInput> at;
  cfg.rewrite_input = [&](TeleopInput& in, int reached) {
    if (reached <= after) return;
    if (!at) at = in;
    wrong(in, *at);
  };
  EpisodeRunner r(cfg);
  const EpisodeResult res = r.run(nullptr);
  return static_cast<int>(std::count_if(res.phases.begin(), res.phases.end(), [](const episode::Phase& p) { return p.success; }));
}

// pick_place: an operator who opens the hand as soon as the toy is lifted (glove back to an
// open hand) grasps it, and drops it far from the bin.
TEST(WrongOperator, PickPlaceLettingGoAfterTheLiftDoesNotPlace) {
  auto let_go = [](TeleopInput& in, const TeleopInput&) { in.glove = shapes::open(0.6); };
  for (uint64_t seed : {0, 1})
    EXPECT_EQ(phases_reached_by_wrong_operator("pick_place", seed, 0, let_go), 1) << "seed " << seed;
}

// pour: an operator who carries the cup over the bowl but never turns it (the controller's
// orientation held from the grasp on) grasps, and pours nothing; the right one pours.
TEST(WrongOperator, PourWithoutTurningTheCupGraspsButDoesNotPour) {
  auto keep_orientation = [](TeleopInput& in, const TeleopInput& at) { in.controller.q = at.controller.q; };
  for (uint64_t seed : {0, 1}) {
    EXPECT_EQ(phases_reached_by_wrong_operator("pour", seed, 0, keep_orientation), 1) << "seed " << seed;
    EXPECT_EQ(phases_reached_by_wrong_operator("pour", seed, 99, keep_orientation), 2) << "seed " << seed;
  }
}

// open_jar: an operator who twists the wrong way (clockwise: the controller's turn since the hook
// reversed, and its horizontal motion mirrored with it) hooks the lid but never opens it.
TEST(WrongOperator, OpenJarTwistedClockwiseHooksButDoesNotOpen) {
  auto mirror_twist = [](TeleopInput& in, const TeleopInput& at) {
    const Eigen::Quaterniond d = in.controller.q * at.controller.q.conjugate();  // turn since the hook
    const Eigen::Quaterniond mirrored(d.w(), -d.x(), -d.y(), -d.z());
    in.controller.q = (mirrored * at.controller.q).normalized();
    in.controller.p.head<2>() = 2 * at.controller.p.head<2>() - in.controller.p.head<2>();
  };
  for (uint64_t seed : {0, 1}) {
    EXPECT_EQ(phases_reached_by_wrong_operator("open_jar", seed, 0, mirror_twist), 1) << "seed " << seed;
    EXPECT_EQ(phases_reached_by_wrong_operator("open_jar", seed, 99, mirror_twist), 2) << "seed " << seed;
  }
}

TEST(ScriptedOperator, TimeoutIsRecordedAsFailure) {
  auto r = run(0, nullptr, 2.0);  // far too short to finish
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.outcome, "failure");
  EXPECT_FALSE(r.phases[1].success);
}

TEST(ScriptedOperator, HandClosureVariesSmoothlyBetweenDemos) {
  std::vector<double> closure;
  bool any_pause = false;
  for (uint64_t seed : {3, 4, 5, 6}) {
    std::vector<episode::Frame> fr;
    run(seed, &fr, 8.0);
    double mx = 0, max_step = 0;
    for (size_t i = 0; i < fr.size(); ++i) {
      mx = std::max(mx, fr[i].action_hand[1]);
      if (i) max_step = std::max(max_step, std::abs(fr[i].action_hand[1] - fr[i - 1].action_hand[1]));
      any_pause |= fr[i].clutch == 0;
    }
    closure.push_back(mx);
    EXPECT_LT(max_step, 0.6) << "index finger jumped (rad per tick)";
  }
  double lo = *std::min_element(closure.begin(), closure.end());
  double hi = *std::max_element(closure.begin(), closure.end());
  EXPECT_GT(hi - lo, 0.05) << "every demo closed the hand the same way";
  (void)any_pause;
}

// Mean absolute second difference of the commanded hand joints (rad per tick^2): how rough
// the glove stream is.
double roughness(const std::vector<episode::Frame>& fr) {
  double sum = 0;
  int64_t n = 0;
  for (size_t t = 2; t < fr.size(); ++t)
    for (int j = 0; j < kHandDof; ++j, ++n)
      sum += std::abs(fr[t].action_hand[j] - 2 * fr[t - 1].action_hand[j] + fr[t - 2].action_hand[j]);
  return sum / std::max<int64_t>(n, 1);
}

TEST(HumanHand, StillDoesTheTaskWithARougherGloveStream) {
  int ok = 0;
  double rough_scripted = 0, rough_human = 0;
  for (uint64_t seed : {0, 1, 2}) {
    std::vector<episode::Frame> a, b;
    run(seed, &a);
    auto r = run(seed, &b, 0, "pick_place", HandStyle::kHuman);
    ok += r.success;
    rough_scripted += roughness(a);
    rough_human += roughness(b);
    // Same layout, same plan: the first frame (before the hand moved) is the same.
    ASSERT_FALSE(a.empty());
    ASSERT_FALSE(b.empty());
    EXPECT_NEAR(a[0].tcp[0], b[0].tcp[0], 1e-12);
  }
  EXPECT_GE(ok, 2) << "the human hand should still complete most pick_place demos";
  EXPECT_GT(rough_human, 2.5 * rough_scripted) << "human " << rough_human << " vs scripted " << rough_scripted;
}

TEST(HumanHand, GraspsComeInDistinctStylesAndShiftWhileCarrying) {
  int pinch = 0, power = 0;
  for (uint64_t seed = 10; seed < 22; ++seed) {
    EpisodeConfig cfg;
    cfg.seed = seed;
    cfg.render = false;
    cfg.hand = HandStyle::kHuman;
    EpisodeRunner r(cfg);
    const auto style = r.meta().extra["operator_style"];
    const double w = style.at("pinch_weight");
    EXPECT_TRUE(w <= 0.15 || w >= 0.85) << "seed " << seed << ": pinch weight " << w << " between styles";
    (w >= 0.85 ? pinch : power)++;
    const std::vector<double> g = style.at("grasp_glove"), c = style.at("carry_glove");
    double moved = 0;
    for (int i = 0; i < kHandDof; ++i) moved = std::max(moved, std::abs(g[i] - c[i]));
    EXPECT_GT(moved, 0.04) << "seed " << seed << ": no regrasp while carrying";
    EXPECT_EQ(r.meta().operator_name, "human");
  }
  EXPECT_GT(pinch, 0);
  EXPECT_GT(power, 0);
  EXPECT_EQ(parse_hand_style("scripted"), HandStyle::kScripted);
  EXPECT_THROW(parse_hand_style("robot"), UsageError);
}

// toast_bread: three scripted seeds pinch the slice, insert it and press the lever, in that order,
// and the hand takes three distinct poses on the way (pinch, open, the two-finger press).
TEST(ScriptedOperator, ToastBreadInsertsTheSliceThenPressesWithTwoFingers) {
  for (uint64_t seed : {0, 1, 2}) {
    std::vector<episode::Frame> fr;
    auto r = run(seed, &fr, 0, "toast_bread");
    EXPECT_TRUE(r.success) << "seed " << seed << ": " << r.reason;
    ASSERT_EQ(r.phases.size(), 3u);
    EXPECT_LT(r.phases[0].frame, r.phases[1].frame) << "grasp before insert";
    EXPECT_LT(r.phases[1].frame, r.phases[2].frame) << "insert before press";
    ASSERT_GT(r.phases[0].frame, 0);
    ASSERT_GT(r.phases[2].frame, 0);
    // At the grasp all four fingers are bent; at the press index and middle are half bent and ring
    // and little tucked further; between them (the release) every finger is open.
    const auto& grasp = fr[r.phases[0].frame].action_hand;
    const auto& press = fr[r.phases[2].frame].action_hand;
    double open_min = 1e9;
    for (int64_t t = r.phases[1].frame - 15; t <= r.phases[1].frame; ++t) open_min = std::min(open_min, fr[t].action_hand[1]);
    EXPECT_GT(grasp[1], 1.0) << "seed " << seed;
    EXPECT_LT(open_min, 0.3) << "seed " << seed << ": the hand never opened to let go";
    EXPECT_LT(press[1], press[3] - 0.4) << "seed " << seed << ": index not extended relative to ring at the press";
  }
}

// Gestures (the paper's Q4 alternative): the hand's commands are keyed gestures, so a demo's hand
// targets take only the values of the gestures it used, and the task still gets done.
TEST(GestureHand, HandTargetsAreTheGesturesOnly) {
  int ok = 0;
  for (uint64_t seed : {0, 1, 2}) {
    std::vector<episode::Frame> fr;
    auto r = run(seed, &fr, 0, "pick_place", HandStyle::kGesture);
    ok += r.success;
    std::set<std::vector<double>> distinct;
    for (const auto& f : fr) distinct.insert(std::vector<double>(f.action_hand.begin(), f.action_hand.end()));
    EXPECT_GE(distinct.size(), 2u) << "seed " << seed << ": the hand never changed gesture";
    EXPECT_LE(distinct.size(), gestures().size()) << "seed " << seed << ": hand targets between gestures";
  }
  EXPECT_GE(ok, 2) << "gesture demos should still place the toy on most seeds";
  EXPECT_EQ(parse_hand_style("gesture"), HandStyle::kGesture);
  EXPECT_STREQ(hand_style_name(HandStyle::kGesture), "gesture");
  HandShape near_pinch = shapes::pinch();
  near_pinch[3] += 0.05;
  EXPECT_STREQ(gestures()[nearest_gesture(near_pinch)].name, "pinch");
}

}  // namespace
}  // namespace dq::sim
