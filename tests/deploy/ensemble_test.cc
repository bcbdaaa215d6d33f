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

}  // namespace
}  // namespace dq::deploy
