// Finite-difference gradient tests of the elementwise ops and activations.
#include <gtest/gtest.h>

#include "tests/autograd/gradcheck_util.h"

namespace dq::ag {
namespace {
using testing::rand_t;
using V = std::vector<VarD>;

TEST(Elementwise, AddSameShapeAndBroadcast) {
  EXPECT_GRAD_OK([](const V& v) { return add(v[0], v[1]); }, {rand_t({3, 4}, 1), rand_t({3, 4}, 2)});
  EXPECT_GRAD_OK([](const V& v) { return add(v[0], v[1]); }, {rand_t({2, 3, 4}, 1), rand_t({4}, 2)});
  EXPECT_GRAD_OK([](const V& v) { return add(v[0], v[1]); }, {rand_t({2, 1, 4}, 1), rand_t({3, 1}, 2)});
}

TEST(Elementwise, AddBroadcastValues) {
  VarD a(TensorD::from({2, 1}, {1, 2})), b(TensorD::from({3}, {10, 20, 30}));
  auto c = add(a, b).value();
  ASSERT_EQ(c.shape(), (Shape{2, 3}));
  EXPECT_EQ(c.vec(), (std::vector<double>{11, 21, 31, 12, 22, 32}));
  EXPECT_THROW(add(VarD(TensorD::zeros({2, 3})), VarD(TensorD::zeros({4}))), Error);
}

TEST(Elementwise, Sub) {
  EXPECT_GRAD_OK([](const V& v) { return sub(v[0], v[1]); }, {rand_t({3, 4}, 1), rand_t({1, 4}, 2)});
}

TEST(Elementwise, Mul) {
  EXPECT_GRAD_OK([](const V& v) { return mul(v[0], v[1]); }, {rand_t({3, 4}, 1), rand_t({3, 4}, 2)});
  EXPECT_GRAD_OK([](const V& v) { return mul(v[0], v[1]); }, {rand_t({2, 3, 4}, 3), rand_t({3, 1}, 4)});
}

TEST(Elementwise, Div) {
  EXPECT_GRAD_OK([](const V& v) { return div(v[0], v[1]); }, {rand_t({3, 4}, 1), rand_t({4}, 2, 0.5, 2.0)});
}

TEST(Elementwise, ScalarOps) {
  EXPECT_GRAD_OK([](const V& v) { return add_scalar(v[0], 2.5); }, {rand_t({5}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return mul_scalar(v[0], -1.5); }, {rand_t({5}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return neg(v[0]); }, {rand_t({5}, 1)});
}

TEST(Elementwise, Math) {
  EXPECT_GRAD_OK([](const V& v) { return square(v[0]); }, {rand_t({6}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return sqrt(v[0]); }, {rand_t({6}, 1, 0.2, 2.0)});
  EXPECT_GRAD_OK([](const V& v) { return exp(v[0]); }, {rand_t({6}, 1)});
  EXPECT_GRAD_OK([](const V& v) { return log(v[0]); }, {rand_t({6}, 1, 0.2, 2.0)});
  EXPECT_GRAD_OK([](const V& v) { return abs(v[0]); }, {rand_t({6}, 1, -1, 1, 0.05)});
}

TEST(Activations, Relu) {
  EXPECT_GRAD_OK([](const V& v) { return relu(v[0]); }, {rand_t({4, 5}, 1, -2, 2, 0.05)});
}
TEST(Activations, Gelu) {
  EXPECT_GRAD_OK([](const V& v) { return gelu(v[0]); }, {rand_t({4, 5}, 2, -3, 3)});
  // Reference value: gelu(1) = 0.5 * (1 + erf(1/sqrt 2)) = 0.8413447460685429
  EXPECT_NEAR(gelu(VarD(TensorD::scalar(1.0))).item(), 0.8413447460685429, 1e-12);
}
TEST(Activations, Mish) {
  EXPECT_GRAD_OK([](const V& v) { return mish(v[0]); }, {rand_t({4, 5}, 3, -4, 4)});
  // mish(1) = tanh(log(1 + e)) = 0.8650983882673103
  EXPECT_NEAR(mish(VarD(TensorD::scalar(1.0))).item(), 0.8650983882673103, 1e-12);
  // mish is computed as x·n/(n + 2), n = eˣ(eˣ + 2), the exponential clamped at 20: against
  // the definition x·tanh(log1p(eˣ)) over a wide range, in double and float.
  TensorD xd(Shape{201});
  for (int i = 0; i < 201; ++i) xd[i] = -30.0 + 0.3 * i + 1e-3;
  Tensor xf(Shape{201});
  for (int i = 0; i < 201; ++i) xf[i] = static_cast<float>(xd[i]);
  auto md = mish(VarD(xd)).value();
  auto mf = mish(Var(xf)).value();
  for (int i = 0; i < 201; ++i) {
    double x = xd[i], want = x * std::tanh(std::log1p(std::exp(x)));
    EXPECT_NEAR(md[i], want, 1e-12 * std::max(1.0, std::abs(x))) << x;
    EXPECT_NEAR(mf[i], want, 1e-5 * std::max(1.0, std::abs(x))) << x;
  }
  // The gradient where the clamp is active (identity, derivative 1) and far below zero.
  TensorD big(Shape{4});
  big[0] = 25;
  big[1] = 60;
  big[2] = -60;
  big[3] = -12.5;
  EXPECT_GRAD_OK([](const V& v) { return mish(v[0]); }, {big});
}
TEST(Activations, Silu) {
  EXPECT_GRAD_OK([](const V& v) { return silu(v[0]); }, {rand_t({4, 5}, 4, -4, 4)});
}
TEST(Activations, Sigmoid) {
  EXPECT_GRAD_OK([](const V& v) { return sigmoid(v[0]); }, {rand_t({4, 5}, 5, -4, 4)});
  EXPECT_NEAR(sigmoid(VarD(TensorD::scalar(-800.0))).item(), 0.0, 1e-300);  // no overflow
}
TEST(Activations, Tanh) {
  EXPECT_GRAD_OK([](const V& v) { return tanh(v[0]); }, {rand_t({4, 5}, 6, -2, 2)});
}

TEST(GradientRouting, StopGradient) {
  // d/da (a * sg[a]) = sg[a]: the stopped branch contributes nothing.
  VarD a(TensorD::from({3}, {1, 2, 3}), true);
  auto y = sum(mul(a, stop_gradient(a)));
  y.backward();
  EXPECT_EQ(a.grad().vec(), (std::vector<double>{1, 2, 3}));
  EXPECT_FALSE(stop_gradient(a).requires_grad());
  EXPECT_GRAD_OK([](const V& v) { return mul(v[0], stop_gradient(v[1])); }, {rand_t({4}, 1), rand_t({4}, 2)}, 1e-6,
                 1e-6, 1, {1});
}

TEST(GradientRouting, StraightThrough) {
  // Value is q, gradient reaches x as if the op were the identity.
  VarD x(TensorD::from({2}, {0.3, 0.7}), true);
  VarD q(TensorD::from({2}, {0.0, 1.0}), true);
  auto y = straight_through(x, q);
  EXPECT_EQ(y.value().vec(), (std::vector<double>{0.0, 1.0}));
  sum(mul_scalar(y, 3.0)).backward();
  EXPECT_EQ(x.grad().vec(), (std::vector<double>{3.0, 3.0}));
  EXPECT_FALSE(q.has_grad());
  // Finite differences see q's value only, so check the routing where q tracks x exactly
  // (q = sg[x]): then the straight-through gradient is the true gradient.
  EXPECT_GRAD_OK([](const V& v) { return tanh(mul(straight_through(v[0], stop_gradient(v[0])), v[1])); },
                 {rand_t({5}, 1), rand_t({5}, 2)});
}

}  // namespace
}  // namespace dq::ag
