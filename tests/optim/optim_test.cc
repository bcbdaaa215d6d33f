// Optimisers against hand-computed updates; clipping, schedules and EMA.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/ops.h"
#include "optim/optim.h"

namespace dq::optim {
namespace {

// Gradient of 0.5 * ||w||^2 is w.
void quad_grad(Var& w) {
  auto l = ag::mul_scalar(ag::sum(ag::square(w)), 0.5);
  l.backward();
}

TEST(Optim, SgdMomentum) {
  Var w(Tensor::from({2}, {1.0f, -2.0f}), true);
  SGD opt({w}, 0.1, 0.9);
  quad_grad(w);
  opt.step();  // buf = g = w0; w1 = w0 - 0.1 w0 = 0.9 w0
  EXPECT_FLOAT_EQ(w.value()[0], 0.9f);
  opt.zero_grad();
  quad_grad(w);
  opt.step();  // buf = 0.9 * 1 + 0.9 = 1.8; w2 = 0.9 - 0.18 = 0.72
  EXPECT_NEAR(w.value()[0], 0.72f, 1e-6);
  EXPECT_NEAR(w.value()[1], -1.44f, 1e-6);
}

TEST(Optim, AdamFirstStepsByHand) {
  Var w(Tensor::from({1}, {2.0f}), true);
  Adam opt({w}, 0.01);
  quad_grad(w);  // g = 2
  opt.step();    // m = 0.2, v = 0.004; mhat = 2, vhat = 4 -> step = 0.01 * 2 / (2 + 1e-8)
  EXPECT_NEAR(w.value()[0], 2.0 - 0.01, 1e-6);
  opt.zero_grad();
  quad_grad(w);  // g = 1.99
  opt.step();
  double g1 = 2, g2 = 1.99;
  double m = 0.9 * (0.1 * g1) + 0.1 * g2, v = 0.999 * (0.001 * g1 * g1) + 0.001 * g2 * g2;
  double mh = m / (1 - 0.81), vh = v / (1 - 0.999 * 0.999);
  EXPECT_NEAR(w.value()[0], 1.99 - 0.01 * mh / (std::sqrt(vh) + 1e-8), 1e-6);
}

TEST(Optim, AdamWDecouplesWeightDecay) {
  Var w(Tensor::from({1}, {1.0f}), true);
  AdamW opt({w}, 0.1, 0.9, 0.999, 1e-8, 0.5);
  w.mutable_grad() = Tensor::from({1}, {0.0f});  // no gradient signal: only the decay acts
  opt.step();
  EXPECT_NEAR(w.value()[0], 1.0 * (1 - 0.1 * 0.5), 1e-7);
  Var u(Tensor::from({1}, {1.0f}), true);
  Adam l2({u}, 0.1, 0.9, 0.999, 1e-8, 0.5);  // L2: the decay enters the gradient -> full Adam step
  u.mutable_grad() = Tensor::from({1}, {0.0f});
  l2.step();
  EXPECT_NEAR(u.value()[0], 1.0 - 0.1, 1e-6);
}

TEST(Optim, ClipGradNorm) {
  Var a(Tensor::zeros({2}), true), b(Tensor::zeros({1}), true);
  a.mutable_grad() = Tensor::from({2}, {3.0f, 0.0f});
  b.mutable_grad() = Tensor::from({1}, {4.0f});
  EXPECT_NEAR(clip_grad_norm({a, b}, 1.0), 5.0, 1e-6);
  EXPECT_NEAR(a.grad()[0], 0.6f, 1e-5);
  EXPECT_NEAR(b.grad()[0], 0.8f, 1e-5);
  EXPECT_NEAR(clip_grad_norm({a, b}, 10.0), 1.0, 1e-5);  // below the limit: unchanged
  EXPECT_NEAR(a.grad()[0], 0.6f, 1e-5);
}

TEST(Optim, Schedules) {
  auto c = LrSchedule::constant(0.1);
  EXPECT_EQ(c.at(0), 0.1);
  EXPECT_EQ(c.at(1000), 0.1);
  auto s = LrSchedule::cosine(1.0, 10, 110);
  EXPECT_NEAR(s.at(0), 0.1, 1e-12);   // warm-up: (step + 1) / warmup
  EXPECT_NEAR(s.at(9), 1.0, 1e-12);
  EXPECT_NEAR(s.at(10), 1.0, 1e-12);  // cosine starts at the peak
  EXPECT_NEAR(s.at(60), 0.5, 1e-12);  // half way
  EXPECT_NEAR(s.at(110), 0.0, 1e-12);
  EXPECT_NEAR(s.at(500), 0.0, 1e-12);
}

TEST(Optim, Ema) {
  Var w(Tensor::from({1}, {0.0f}), true);
  Ema ema({w}, 0.5);
  w.mutable_value()[0] = 1.0f;
  ema.update();  // decay min(0.5, 1/10) = 0.1 -> 0.9
  EXPECT_NEAR(ema.shadow()[0][0], 0.9f, 1e-6);
  ema.update();  // decay min(0.5, 2/11) -> 0.9 * 2/11 + 9/11
  EXPECT_NEAR(ema.shadow()[0][0], 0.9 * 2.0 / 11 + 9.0 / 11, 1e-6);
  Var out(Tensor::zeros({1}), true);
  ema.copy_to({out});
  EXPECT_NEAR(out.value()[0], ema.shadow()[0][0], 0);
}

TEST(Optim, TrainsARegression) {
  // y = 3x - 1 recovered by a linear layer with Adam.
  Var w(Tensor::from({1, 1}, {0.0f}), true), b(Tensor::from({1}, {0.0f}), true);
  Adam opt({w, b}, 0.05);
  Tensor x(Shape{16, 1}), y(Shape{16, 1});
  for (int i = 0; i < 16; ++i) {
    x[i] = i / 8.0f - 1;
    y[i] = 3 * x[i] - 1;
  }
  for (int it = 0; it < 500; ++it) {
    opt.zero_grad();
    ag::mse_loss(ag::linear(Var(x), w, b), Var(y)).backward();
    opt.step();
  }
  EXPECT_NEAR(w.value()[0], 3.0f, 1e-2);
  EXPECT_NEAR(b.value()[0], -1.0f, 1e-2);
}

}  // namespace
}  // namespace dq::optim
