// Ensembling modes on constructed chunks, checked against hand-computed values.
#include "deploy/ensemble.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace dq::deploy {
namespace {

// Chunks of horizon 4, dim 1, re-planned every 2 steps: chunk at t0 holds t0*10 + h.
void feed(TemporalEnsemble& e, int64_t t0) {
  double c[4];
  for (int h = 0; h < 4; ++h) c[h] = t0 * 10.0 + h;
  e.add(c, t0);
}

TEST(TemporalEnsemble, ModesOnOverlappingChunks) {
  // Step 3 is covered by the chunk from t0=0 (value 3) and from t0=2 (value 21).
  struct Want {
    EnsembleMode mode;
    double value;
  };
  const double k = 0.01, tau = 0.5;
  double w_old_act = std::exp(-k * 3), w_new_act = std::exp(-k * 1);
  double w_old_hato = std::pow(tau, 3), w_new_hato = std::pow(tau, 1);
  for (Want w : {Want{EnsembleMode::kNew, 21}, Want{EnsembleMode::kOld, 3}, Want{EnsembleMode::kAvg, 12},
                 Want{EnsembleMode::kAct, (3 * w_old_act + 21 * w_new_act) / (w_old_act + w_new_act)},
                 Want{EnsembleMode::kHato, (3 * w_old_hato + 21 * w_new_hato) / (w_old_hato + w_new_hato)}}) {
    TemporalEnsemble e(w.mode, 1, 4, 2, k, tau);
    double out;
    feed(e, 0);
    ASSERT_TRUE(e.get(0, &out));
    EXPECT_EQ(out, 0);  // one candidate: every mode returns it
    ASSERT_TRUE(e.get(1, &out));
    feed(e, 2);
    ASSERT_TRUE(e.get(2, &out));
    ASSERT_TRUE(e.get(3, &out));
    EXPECT_NEAR(out, w.value, 1e-12) << to_string(w.mode);
    ASSERT_TRUE(e.get(4, &out));
    EXPECT_EQ(out, 22);  // only the second chunk covers step 4
    ASSERT_TRUE(e.get(5, &out));
    EXPECT_FALSE(e.get(6, &out));  // nothing covers step 6
  }
}

TEST(TemporalEnsemble, BoundedOverlapDropsOldestAndMultiDim) {
  // Re-plan every step with max_chunks 2: only the two newest chunks count.
  TemporalEnsemble e(EnsembleMode::kOld, 2, 3, 2);
  for (int64_t t0 = 0; t0 < 3; ++t0) {
    double c[6];
    for (int h = 0; h < 3; ++h) {
      c[2 * h] = 100.0 * t0 + h;
      c[2 * h + 1] = -1.0 * t0;
    }
    e.add(c, t0);
  }
  double out[2];
  ASSERT_TRUE(e.get(2, out));
  EXPECT_EQ(out[0], 100 + 1);  // oldest kept is the chunk from t0 = 1 (t0 = 0 was dropped)
  EXPECT_EQ(out[1], -1);
  EXPECT_THROW(parse_ensemble_mode("median"), UsageError);
  EXPECT_EQ(parse_ensemble_mode("hato"), EnsembleMode::kHato);
}

// A chunk delivered late (asynchronous inference): observed at t0 = 4, taken at tick 6, added
// with its first 2 steps dropped. Tick 6 uses its step 2; the dropped steps never replace what
// the previous chunk holds for ticks 4 and 5; its age for act / hato weights counts from t0.
TEST(TemporalEnsemble, LateChunkUsesItsStepForTheCurrentTick) {
  TemporalEnsemble e(EnsembleMode::kNew, 1, 4, 3);
  double c[4], out;
  for (int h = 0; h < 4; ++h) c[h] = h;  // chunk from t0 = 3: ticks 3..6
  e.add(c, 3);
  ASSERT_TRUE(e.get(3, &out));
  ASSERT_TRUE(e.get(4, &out));
  EXPECT_EQ(out, 1);
  for (int h = 0; h < 4; ++h) c[h] = 40 + h;  // chunk from t0 = 4, delivered at tick 6 (d = 2)
  e.add(c, 4, 2);
  ASSERT_TRUE(e.get(6, &out));
  EXPECT_EQ(out, 42);  // its step 2
  ASSERT_TRUE(e.get(7, &out));
  EXPECT_EQ(out, 43);
  EXPECT_FALSE(e.get(8, &out));

  TemporalEnsemble h(EnsembleMode::kHato, 1, 4, 3, 0.01, 0.5);
  for (int k = 0; k < 4; ++k) c[k] = k;  // t0 = 0: ticks 0..3
  h.add(c, 0);
  for (int k = 0; k < 4; ++k) c[k] = 10 + k;  // t0 = 1 delivered at tick 3: only ticks 3, 4
  h.add(c, 1, 2);
  ASSERT_TRUE(h.get(3, &out));
  const double w0 = std::pow(0.5, 3), w1 = std::pow(0.5, 2);  // ages from the observations
  EXPECT_DOUBLE_EQ(out, (3 * w0 + 12 * w1) / (w0 + w1));
  // A skip of the whole horizon adds nothing.
  TemporalEnsemble s(EnsembleMode::kNew, 1, 4, 2);
  s.add(c, 10, 4);
  EXPECT_FALSE(s.get(10, &out));
  EXPECT_FALSE(s.get(13, &out));
}

}  // namespace
}  // namespace dq::deploy
