// The autograd engine itself: accumulation, tape release, no-grad mode, determinism,
// buffer reuse.
#include <gtest/gtest.h>

#include "autograd/ops.h"
#include "core/parallel.h"
#include "tests/autograd/gradcheck_util.h"

namespace dq::ag {
namespace {
using testing::rand_t;

TEST(Tape, GradientsAccumulateOverUsesAndCalls) {
  VarD a(TensorD::from({2}, {1, 2}), true);
  auto y = sum(add(mul(a, a), a));  // d/da = 2a + 1
  y.backward();
  EXPECT_EQ(a.grad().vec(), (std::vector<double>{3, 5}));
  sum(a).backward();  // leaves accumulate until zero_grad
  EXPECT_EQ(a.grad().vec(), (std::vector<double>{4, 6}));
  a.zero_grad();
  EXPECT_FALSE(a.has_grad());
}

TEST(Tape, ReleasedAfterBackward) {
  VarD a(rand_t({4, 4}, 1), true);
  auto h = tanh(matmul(a, a));
  auto y = sum(h);
  EXPECT_EQ(h.node()->num_inputs, 1);
  EXPECT_TRUE(static_cast<bool>(h.node()->backward));
  y.backward();
  // Interior nodes drop their edges, closures (saved tensors) and gradients.
  EXPECT_EQ(h.node()->num_inputs, 0);
  EXPECT_FALSE(static_cast<bool>(h.node()->backward));
  EXPECT_FALSE(h.has_grad());
  EXPECT_EQ(y.node()->num_inputs, 0);
  EXPECT_TRUE(a.has_grad());
  // The only remaining holder of a's value is a itself (saved copies were released).
  EXPECT_EQ(a.value().use_count(), 1);
}

TEST(Tape, NoGradRecordsNothing) {
  VarD a(TensorD::from({2}, {1, 2}), true);
  {
    NoGrad ng;
    auto y = mul(a, a);
    EXPECT_FALSE(y.requires_grad());
    EXPECT_THROW(sum(y).backward(), Error);
  }
  EXPECT_TRUE(mul(a, a).requires_grad());
}

TEST(Tape, BackwardNeedsScalarOrSeed) {
  VarD a(TensorD::from({2}, {1, 2}), true);
  EXPECT_THROW(mul(a, a).backward(), Error);
  auto y = mul(a, a);
  y.backward(TensorD::from({2}, {1, 1}));
  EXPECT_EQ(a.grad().vec(), (std::vector<double>{2, 4}));
}

TEST(Tape, DeepChainDoesNotOverflowTheStack) {
  VarD a(TensorD::from({1}, {0.5}), true);
  VarD h = a;
  for (int i = 0; i < 20000; ++i) h = add_scalar(h, 0.0);
  sum(h).backward();
  EXPECT_EQ(a.grad()[0], 1.0);
}

// Same inputs, different thread counts: bit-identical results (static row partitions,
// no shared accumulators).
TEST(Determinism, ThreadCountDoesNotChangeResults) {
  auto run = [](int threads) {
    set_num_threads(threads);
    Rng rng(3);
    Tensor x(Shape{512, 256}), w(Shape{256, 256});
    for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(rng.normal());
    for (int64_t i = 0; i < w.numel(); ++i) w[i] = static_cast<float>(rng.normal() * 0.05);
    Var xv(x, true), wv(w, true);
    auto y = sum(mul(gelu(linear(xv, wv, Var())), layer_norm(xv, Var(), Var())));
    y.backward();
    std::vector<float> out = wv.grad().vec();
    auto gx = xv.grad().vec();
    out.insert(out.end(), gx.begin(), gx.end());
    out.push_back(y.item());
    return out;
  };
  auto a = run(1), b = run(2), c = run(2);
  set_num_threads(0);
  EXPECT_EQ(a, b);
  EXPECT_EQ(b, c);
}

TEST(Memory, SteadyStateReusesBuffers) {
  Var w(Tensor::full({32, 16}, 0.1f), true), b(Tensor::zeros({32}), true);
  Tensor x = Tensor::full({64, 16}, 0.5f);
  auto step = [&] {
    auto y = mean(square(relu(linear(Var(x), w, b))));
    y.backward();
    w.zero_grad();
    b.zero_grad();
  };
  for (int i = 0; i < 3; ++i) step();
  int64_t before = pool_stats().system_allocations;
  for (int i = 0; i < 50; ++i) step();
  EXPECT_EQ(pool_stats().system_allocations, before);
}

}  // namespace
}  // namespace dq::ag
