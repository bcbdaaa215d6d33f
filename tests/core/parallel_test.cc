#include "core/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <stdexcept>
#include <thread>
#include <vector>

namespace dq {
namespace {

TEST(ParallelFor, CoversEveryIndexOnceWithContiguousRanges) {
  for (int threads : {1, 2, 3, 8}) {
    set_num_threads(threads);
    for (int64_t n : {0, 1, 7, 1000}) {
      std::vector<int> hits(static_cast<size_t>(n), 0);
      std::atomic<int> calls{0};
      parallel_for(n, 1, [&](int64_t b, int64_t e) {
        ASSERT_LT(b, e);
        for (int64_t i = b; i < e; ++i) hits[static_cast<size_t>(i)]++;
        calls++;
      });
      for (int h : hits) EXPECT_EQ(h, 1);
      EXPECT_EQ(calls.load(), parallel_ranges(n, 1));
      EXPECT_LE(calls.load(), threads);
    }
  }
  set_num_threads(0);
}

TEST(ParallelFor, GrainLimitsRangesAndNestedCallsRunInline) {
  set_num_threads(4);
  EXPECT_EQ(parallel_ranges(10, 8), 2);
  EXPECT_EQ(parallel_ranges(10, 100), 1);
  std::atomic<int> inner_calls{0};
  parallel_for(4, 1, [&](int64_t, int64_t) {
    parallel_for(100, 1, [&](int64_t b, int64_t e) {
      EXPECT_EQ(b, 0);
      EXPECT_EQ(e, 100);  // inline: one range
      inner_calls++;
    });
  });
  EXPECT_EQ(inner_calls.load(), parallel_ranges(4, 1));
  set_num_threads(0);
}

TEST(ParallelFor, RethrowsAndStaysUsable) {
  set_num_threads(2);
  EXPECT_THROW(parallel_for(10, 1, [](int64_t b, int64_t) {
                 if (b == 0) throw std::runtime_error("boom");
               }),
               std::runtime_error);
  int64_t sum = 0;
  std::vector<int64_t> part(2, 0);
  parallel_for(100, 1, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) part[b == 0 ? 0 : 1] += i;
  });
  sum = part[0] + part[1];
  EXPECT_EQ(sum, 4950);
  set_num_threads(0);
}

// Two threads calling parallel_for at once (the control loop's recorder and its inference
// thread): each call covers its range exactly once; one may run inline, none waits for the other.
TEST(ParallelFor, ConcurrentCallersFromTwoThreads) {
  set_num_threads(3);
  auto work = [](int seed) {
    for (int rep = 0; rep < 200; ++rep) {
      std::vector<int> hit(1000, 0);
      parallel_for(1000, 10, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) hit[i] += 1 + seed;
      });
      for (int v : hit)
        if (v != 1 + seed) return false;
    }
    return true;
  };
  bool ok_a = false, ok_b = false;
  std::thread a([&] { ok_a = work(0); });
  std::thread b([&] { ok_b = work(1); });
  a.join();
  b.join();
  EXPECT_TRUE(ok_a);
  EXPECT_TRUE(ok_b);
  set_num_threads(0);
}

}  // namespace
}  // namespace dq
