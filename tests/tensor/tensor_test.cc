// Tensors: shapes, sharing vs cloning, reshape checks, the buffer pool.
#include <gtest/gtest.h>

#include "core/error.h"
#include "tensor/tensor.h"

namespace dq {
namespace {

TEST(Tensor, ShapeAndSharing) {
  Tensor a = Tensor::from({2, 3}, {1, 2, 3, 4, 5, 6});
  EXPECT_EQ(a.shape().str(), "[2, 3]");
  EXPECT_EQ(a.numel(), 6);
  EXPECT_EQ(a.size(-1), 3);
  Tensor b = a;  // shares
  b[0] = 10;
  EXPECT_EQ(a[0], 10);
  EXPECT_EQ(a.use_count(), 2);
  Tensor c = a.clone();  // copies
  c[1] = 20;
  EXPECT_EQ(a[1], 2);
  Tensor r = a.reshaped({3, -1});
  EXPECT_EQ(r.shape(), (Shape{3, 2}));
  EXPECT_EQ(r[0], 10);
  EXPECT_THROW(a.reshaped({4, 2}), Error);
  EXPECT_THROW(a.reshaped({-1, -1}), Error);
  EXPECT_THROW(Tensor::from({2, 2}, {1, 2, 3}), Error);
  EXPECT_EQ(a.mat()(1, 2), 6);
  EXPECT_EQ(normalize_axis(-1, 3, "x"), 2);
  EXPECT_THROW(normalize_axis(3, 3, "x"), Error);
  EXPECT_THROW((Shape{1, 2, 3, 4, 5, 6, 7}), Error);
}

TEST(Tensor, PoolReusesBuffers) {
  { Tensor warm(Shape{1000}); }
  int64_t before = pool_stats().system_allocations;
  for (int i = 0; i < 100; ++i) {
    Tensor t(Shape{1000});
    t.fill(1.0f);
  }
  EXPECT_EQ(pool_stats().system_allocations, before);
  Tensor big(Shape{1 << 20});
  EXPECT_EQ(pool_stats().system_allocations, before + 1);
  int64_t live = pool_stats().live_blocks;
  { Tensor more(Shape{10}); EXPECT_EQ(pool_stats().live_blocks, live + 1); }
  EXPECT_EQ(pool_stats().live_blocks, live);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(big.data()) % 64, 0u);  // aligned for SIMD
}

}  // namespace
}  // namespace dq
