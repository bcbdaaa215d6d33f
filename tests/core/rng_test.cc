#include "core/rng.h"

#include <gtest/gtest.h>

#include <cmath>

namespace dq {
namespace {

// Reference values of the PCG32 generator (O'Neill, pcg32-demo: seed 42, stream 54).
TEST(Rng, MatchesPcg32Reference) {
  Rng r(42, 54);
  const uint32_t want[6] = {0xa15c02b7, 0x7b47f409, 0xba1d3330, 0x83d2f293, 0xbfa4784b, 0xcbed606e};
  for (uint32_t w : want) EXPECT_EQ(r.next_u32(), w);
}

TEST(Rng, SeedsGiveReproducibleIndependentStreamsAndStateRoundTrips) {
  Rng a(7), b(7), c(8);
  EXPECT_EQ(a.next_u64(), b.next_u64());
  EXPECT_NE(Rng(7).next_u64(), c.next_u64());
  Rng d(123);
  d.normal();
  auto st = d.state();
  double x = d.normal(), y = d.uniform();
  Rng e;
  e.set_state(st);
  EXPECT_EQ(e.normal(), x);
  EXPECT_EQ(e.uniform(), y);
}

TEST(Rng, DistributionsHaveTheRightMoments) {
  Rng r(1);
  const int n = 200000;
  double s = 0, s2 = 0, u = 0;
  int64_t below_hits[5] = {0};
  for (int i = 0; i < n; ++i) {
    double z = r.normal();
    s += z;
    s2 += z * z;
    u += r.uniform();
    below_hits[r.below(5)]++;
  }
  EXPECT_NEAR(s / n, 0.0, 0.01);
  EXPECT_NEAR(s2 / n, 1.0, 0.02);
  EXPECT_NEAR(u / n, 0.5, 0.005);
  for (auto h : below_hits) EXPECT_NEAR(static_cast<double>(h) / n, 0.2, 0.01);
}

}  // namespace
}  // namespace dq
