// Finite-difference gradient tests of matmul/linear, softmax, losses, normalisation,
// dropout, convolution and attention; plus reference values where a closed form exists.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/gemm.h"
#include "autograd/half.h"
#include "tests/autograd/gradcheck_util.h"

namespace dq::ag {
namespace {
using testing::rand_t;
using V = std::vector<VarD>;

TEST(Linalg, MatmulBatched) {
  EXPECT_GRAD_OK([](const V& v) { return matmul(v[0], v[1]); }, {rand_t({2, 3, 4}, 1), rand_t({2, 4, 5}, 2)});
}
TEST(Linalg, MatmulSharedRight) {
  EXPECT_GRAD_OK([](const V& v) { return matmul(v[0], v[1]); }, {rand_t({2, 3, 4}, 1), rand_t({4, 2}, 2)});
  auto c = matmul(VarD(TensorD::from({2, 2}, {1, 2, 3, 4})), VarD(TensorD::from({2, 1}, {5, 6}))).value();
  EXPECT_EQ(c.vec(), (std::vector<double>{17, 39}));
  EXPECT_THROW(matmul(VarD(TensorD::zeros({2, 3})), VarD(TensorD::zeros({2, 3}))), Error);
}
TEST(Linalg, Linear) {
  EXPECT_GRAD_OK([](const V& v) { return linear(v[0], v[1], v[2]); },
                 {rand_t({2, 3, 4}, 1), rand_t({5, 4}, 2), rand_t({5}, 3)});
  EXPECT_GRAD_OK([](const V& v) { return linear(v[0], v[1], VarD()); }, {rand_t({3, 4}, 1), rand_t({2, 4}, 2)});
}
TEST(Linalg, LinearLargeThreaded) {
  // Large enough for the GEMM to split rows over the pool; checks a few entries exactly.
  TensorD x = rand_t({256, 64}, 1), w = rand_t({128, 64}, 2);
  auto y = linear(VarD(x), VarD(w), VarD()).value();
  for (int64_t i : {0, 77, 255})
    for (int64_t j : {0, 5, 127}) {
      double s = 0;
      for (int k = 0; k < 64; ++k) s += x[i * 64 + k] * w[j * 64 + k];
      EXPECT_NEAR(y[i * 128 + j], s, 1e-12);
    }
}

// linear takes small_gemm for up to kSmallGemmMaxN rows (AVX-512 builds) and Eigen above:
// against the sum written out, and finite-difference checked.
TEST(Linalg, LinearBothKernels) {
  for (int64_t R : std::vector<int64_t>{1, 3, 48, 70}) {
    SCOPED_TRACE(::testing::Message() << "rows " << R);
    TensorD x = rand_t({R, 19}, 4), w = rand_t({13, 19}, 5), b = rand_t({13}, 6);
    auto y = linear(VarD(x), VarD(w), VarD(b)).value();
    for (int64_t i = 0; i < R; ++i)
      for (int64_t j = 0; j < 13; ++j) {
        double s = b[j];
        for (int k = 0; k < 19; ++k) s += x[i * 19 + k] * w[j * 19 + k];
        ASSERT_NEAR(y[i * 13 + j], s, 1e-12);
      }
    EXPECT_GRAD_OK([](const V& v) { return linear(v[0], v[1], v[2]); }, {x, w, b});
  }
}

TEST(Softmax, SoftmaxAndLogSoftmax) {
  EXPECT_GRAD_OK([](const V& v) { return softmax(v[0]); }, {rand_t({3, 5}, 1, -3, 3)});
  EXPECT_GRAD_OK([](const V& v) { return log_softmax(v[0]); }, {rand_t({2, 3, 4}, 2, -3, 3)});
  auto s = softmax(VarD(TensorD::from({1, 3}, {1000, 1000, 1000}))).value();  // stable
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(s[j], 1.0 / 3, 1e-15);
}

TEST(Losses, CrossEntropy) {
  IndexTensor t = IndexTensor::from({4}, {2, 0, 1, 2});
  EXPECT_GRAD_OK([t](const V& v) { return cross_entropy(v[0], t); }, {rand_t({4, 3}, 1, -2, 2)});
  // Uniform logits: loss = log(C).
  EXPECT_NEAR(cross_entropy(VarD(TensorD::zeros({4, 3})), t).item(), std::log(3.0), 1e-14);
  EXPECT_THROW(cross_entropy(VarD(TensorD::zeros({4, 3})), IndexTensor::from({4}, {0, 1, 2, 3})), Error);
}
TEST(Losses, Mse) {
  EXPECT_GRAD_OK([](const V& v) { return mse_loss(v[0], v[1]); }, {rand_t({3, 4}, 1), rand_t({3, 4}, 2)});
  EXPECT_NEAR(mse_loss(VarD(TensorD::from({2}, {1, 2})), VarD(TensorD::from({2}, {0, 0}))).item(), 2.5, 1e-15);
}
TEST(Losses, L1) {
  TensorD a = rand_t({3, 4}, 1), b = rand_t({3, 4}, 2);
  for (int64_t i = 0; i < a.numel(); ++i)
    if (std::abs(a[i] - b[i]) < 0.05) a[i] += 0.1;  // away from the kink
  EXPECT_GRAD_OK([](const V& v) { return l1_loss(v[0], v[1]); }, {a, b});
}

TEST(Norm, LayerNorm) {
  EXPECT_GRAD_OK([](const V& v) { return layer_norm(v[0], v[1], v[2]); },
                 {rand_t({3, 2, 5}, 1), rand_t({5}, 2), rand_t({5}, 3)});
  auto y = layer_norm(VarD(TensorD::from({1, 4}, {1, 2, 3, 4})), VarD(), VarD(), 0.0).value();
  // (x - 2.5) / sqrt(1.25)
  EXPECT_NEAR(y[0], -1.5 / std::sqrt(1.25), 1e-12);
  EXPECT_NEAR(y[3], 1.5 / std::sqrt(1.25), 1e-12);
}
TEST(Norm, GroupNorm) {
  EXPECT_GRAD_OK([](const V& v) { return group_norm(v[0], 2, v[1], v[2]); },
                 {rand_t({2, 4, 3}, 1), rand_t({4}, 2), rand_t({4}, 3)});
  EXPECT_THROW(group_norm(VarD(TensorD::zeros({2, 5, 3})), 2, VarD(), VarD()), Error);
}
TEST(Norm, BatchNormTrain) {
  TensorD rm = TensorD::zeros({3}), rv = TensorD::full({3}, 1.0);
  EXPECT_GRAD_OK(
      [&](const V& v) {
        TensorD m = rm.clone(), s = rv.clone();
        return batch_norm(v[0], v[1], v[2], m, s, true);
      },
      {rand_t({4, 3, 2}, 1), rand_t({3}, 2), rand_t({3}, 3)});
  // Running statistics: momentum 0.1, unbiased variance.
  TensorD x = TensorD::from({4, 1}, {1, 2, 3, 6});
  TensorD m = TensorD::zeros({1}), s = TensorD::full({1}, 1.0);
  batch_norm(VarD(x), VarD(), VarD(), m, s, true, 0.1);
  EXPECT_NEAR(m[0], 0.1 * 3.0, 1e-12);
  EXPECT_NEAR(s[0], 0.9 + 0.1 * (14.0 / 3.0), 1e-12);  // sample var of {1,2,3,6} = 14/3
}
TEST(Norm, BatchNormEval) {
  TensorD rm = rand_t({3}, 7), rv = rand_t({3}, 8, 0.5, 2.0);
  EXPECT_GRAD_OK([&](const V& v) { return batch_norm(v[0], v[1], v[2], rm, rv, false); },
                 {rand_t({4, 3}, 1), rand_t({3}, 2), rand_t({3}, 3)});
}

TEST(Dropout, GradientAndStatistics) {
  // The same seed gives the same mask in every evaluation of f.
  EXPECT_GRAD_OK(
      [](const V& v) {
        Rng rng(42);
        return dropout(v[0], 0.3, rng, true);
      },
      {rand_t({50}, 1)});
  Rng rng(5);
  auto y = dropout(VarD(TensorD::full({20000}, 1.0)), 0.25, rng, true).value();
  double zeros = 0, s = 0;
  for (int64_t i = 0; i < y.numel(); ++i) {
    zeros += y[i] == 0;
    s += y[i];
  }
  EXPECT_NEAR(zeros / y.numel(), 0.25, 0.01);
  EXPECT_NEAR(s / y.numel(), 1.0, 0.02);  // inverted scaling keeps the mean
  auto e = dropout(VarD(TensorD::full({10}, 1.0)), 0.5, rng, false).value();
  EXPECT_EQ(e.vec(), std::vector<double>(10, 1.0));
}

TEST(Conv, Conv1d) {
  for (int stride : {1, 2})
    for (int pad : {0, 2}) {
      SCOPED_TRACE(::testing::Message() << "stride " << stride << " pad " << pad);
      EXPECT_GRAD_OK([=](const V& v) { return conv1d(v[0], v[1], v[2], stride, pad); },
                     {rand_t({2, 3, 7}, 1), rand_t({4, 3, 3}, 2), rand_t({4}, 3)});
    }
  // Reference: [1 2 3 4] * [1 0 -1], padding 1 -> [-2, -2, -2, 3]
  auto y = conv1d(VarD(TensorD::from({1, 1, 4}, {1, 2, 3, 4})), VarD(TensorD::from({1, 1, 3}, {1, 0, -1})), VarD(),
                  1, 1)
               .value();
  EXPECT_EQ(y.vec(), (std::vector<double>{-2, -2, -2, 3}));
}
// The kernels themselves, whichever the ops pick on this build: small_gemm (with strided
// output) and gemm / gemm_serial in every transpose combination against the sums written out.
TEST(Linalg, GemmKernels) {
  TensorD a = rand_t({13, 37}, 1), bt = rand_t({9, 37}, 2), bk = rand_t({37, 9}, 3);
  std::vector<double> c(13 * 9), ct(9 * 13);
  small_gemm<double>(13, 9, 37, a.data(), bt.data(), c.data(), 9, 1);
  small_gemm<double>(13, 9, 37, a.data(), bt.data(), ct.data(), 1, 13);  // C written transposed
  for (int m = 0; m < 13; ++m)
    for (int j = 0; j < 9; ++j) {
      double s = 0;
      for (int k = 0; k < 37; ++k) s += a[m * 37 + k] * bt[j * 37 + k];
      ASSERT_NEAR(c[m * 9 + j], s, 1e-12);
      ASSERT_NEAR(ct[j * 13 + m], s, 1e-12);
    }
  TensorD at = rand_t({37, 13}, 4);  // A stored [K, M]
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      const double* pa = ta ? at.data() : a.data();
      const double* pb = tb ? bt.data() : bk.data();
      std::vector<double> g(13 * 9, 1.0), s(13 * 9, 1.0);
      gemm<double>(ta, tb, 13, 9, 37, pa, pb, g.data(), true);  // accumulate onto ones
      gemm_serial<double>(ta, tb, 13, 9, 37, pa, pb, s.data(), false);
      for (int m = 0; m < 13; ++m)
        for (int j = 0; j < 9; ++j) {
          double want = 0;
          for (int k = 0; k < 37; ++k)
            want += (ta ? at[k * 13 + m] : a[m * 37 + k]) * (tb ? bt[j * 37 + k] : bk[k * 9 + j]);
          ASSERT_NEAR(g[m * 9 + j], want + 1, 1e-12) << ta << tb;
          ASSERT_NEAR(s[m * 9 + j], want, 1e-12) << ta << tb;
        }
    }
}

// conv1d takes small_gemm when N·Lout ≤ kSmallGemmMaxN and blocked Eigen above: both
// against the direct sum y[n, o, t] = b[o] + Σ_c Σ_k w[o, c, k] x[n, c, t·s + k − p], and
// finite-difference checked, in double; and the float path against the double one.
TEST(Conv, Conv1dBothKernels) {
  struct Case { int64_t N, Cin, L, Cout, K; int stride, pad; };
  for (Case c : {Case{1, 5, 20, 10, 5, 1, 2}, Case{2, 3, 9, 7, 3, 2, 1}, Case{8, 6, 20, 9, 5, 1, 2},
                 Case{1, 33, 10, 6, 1, 1, 0}, Case{3, 4, 40, 70, 3, 1, 1}}) {
    SCOPED_TRACE(::testing::Message() << "N " << c.N << " L " << c.L << " Cout " << c.Cout);
    TensorD x = rand_t({c.N, c.Cin, c.L}, 1), w = rand_t({c.Cout, c.Cin, c.K}, 2), b = rand_t({c.Cout}, 3);
    auto y = conv1d(VarD(x), VarD(w), VarD(b), c.stride, c.pad).value();
    const int64_t Lout = (c.L + 2 * c.pad - c.K) / c.stride + 1;
    ASSERT_EQ(y.shape(), (Shape{c.N, c.Cout, Lout}));
    for (int64_t n = 0; n < c.N; ++n)
      for (int64_t o = 0; o < c.Cout; ++o)
        for (int64_t t = 0; t < Lout; ++t) {
          double s = b[o];
          for (int64_t ci = 0; ci < c.Cin; ++ci)
            for (int64_t k = 0; k < c.K; ++k) {
              int64_t pos = t * c.stride + k - c.pad;
              if (pos >= 0 && pos < c.L) s += w[(o * c.Cin + ci) * c.K + k] * x[(n * c.Cin + ci) * c.L + pos];
            }
          ASSERT_NEAR(y[(n * c.Cout + o) * Lout + t], s, 1e-12);
        }
    if (c.Cout <= 10)
      EXPECT_GRAD_OK([&](const V& v) { return conv1d(v[0], v[1], v[2], c.stride, c.pad); }, {x, w, b});
    Tensor xf(x.shape()), wf(w.shape());
    for (int64_t i = 0; i < x.numel(); ++i) xf[i] = static_cast<float>(x[i]);
    for (int64_t i = 0; i < w.numel(); ++i) wf[i] = static_cast<float>(w[i]);
    auto yf = conv1d(Var(xf), Var(wf), Var(), c.stride, c.pad).value();
    auto yd = conv1d(VarD(x), VarD(w), VarD(), c.stride, c.pad).value();
    for (int64_t i = 0; i < yf.numel(); ++i) ASSERT_NEAR(yf[i], yd[i], 1e-4);
  }
}

// The half-precision inference kernels (autograd/half.h) against the float ops.
TEST(Conv, HalfWeightKernelsMatchFloat) {
  if (!half_supported()) GTEST_SKIP() << "build without F16C and AVX2/FMA or AVX-512";
  auto f = [](const TensorD& d) {
    Tensor t(d.shape());
    for (int64_t i = 0; i < d.numel(); ++i) t[i] = static_cast<float>(d[i]);
    return t;
  };
  Tensor x = f(rand_t({1, 37, 20}, 9)), w = f(rand_t({70, 37, 5}, 10)), b = f(rand_t({70}, 11));
  Tensor y = conv1d_half(x, to_half(w), 5, &b, 1, 2);
  Var r = conv1d(Var(x), Var(w), Var(b), 1, 2);
  ASSERT_EQ(y.shape(), r.shape());
  for (int64_t i = 0; i < y.numel(); ++i) ASSERT_NEAR(y[i], r.value()[i], 2e-2) << i;
  Tensor y2 = conv1d_half(x, to_half(w.clone().reshaped(Shape{70, 37 * 5})), 5, nullptr, 2, 1);
  Var r2 = conv1d(Var(x), Var(w), Var(), 2, 1);
  for (int64_t i = 0; i < y2.numel(); ++i) ASSERT_NEAR(y2[i], r2.value()[i], 2e-2) << i;
  Tensor xl = f(rand_t({3, 50}, 12)), wl = f(rand_t({33, 50}, 13)), bl = f(rand_t({33}, 14));
  Tensor yl = linear_half(xl, to_half(wl), &bl);
  Var rl = linear(Var(xl), Var(wl), Var(bl));
  for (int64_t i = 0; i < yl.numel(); ++i) ASSERT_NEAR(yl[i], rl.value()[i], 1e-2) << i;
  EXPECT_THROW(linear_half(xl, to_half(w), nullptr), Error);
}

TEST(Conv, ConvTranspose1d) {
  for (int stride : {1, 2})
    for (int pad : {0, 1}) {
      SCOPED_TRACE(::testing::Message() << "stride " << stride << " pad " << pad);
      EXPECT_GRAD_OK([=](const V& v) { return conv_transpose1d(v[0], v[1], v[2], stride, pad, stride - 1); },
                     {rand_t({2, 3, 4}, 1), rand_t({3, 2, 4}, 2), rand_t({2}, 3)});
    }
  // Reference: x = [1 2], w = [1 1 1], stride 2 -> [1 1 3 2 2]
  auto y = conv_transpose1d(VarD(TensorD::from({1, 1, 2}, {1, 2})), VarD(TensorD::from({1, 1, 3}, {1, 1, 1})),
                            VarD(), 2, 0)
               .value();
  EXPECT_EQ(y.vec(), (std::vector<double>{1, 1, 3, 2, 2}));
}
TEST(Conv, TransposeIsAdjointOfConv) {
  // <conv(x), y> == <x, conv_transpose(y)> for the same weight, stride and padding.
  TensorD x = rand_t({2, 3, 9}, 1), w = rand_t({4, 3, 3}, 2);
  auto cx = conv1d(VarD(x), VarD(w), VarD(), 2, 1).value();
  TensorD y = rand_t(cx.shape(), 3);
  TensorD wt(Shape{4, 3, 3});  // conv_transpose weight is [Cin=4, Cout=3, K]: same memory layout
  for (int64_t i = 0; i < w.numel(); ++i) wt[i] = w[i];
  auto ty = conv_transpose1d(VarD(y), VarD(wt), VarD(), 2, 1, 0).value();
  ASSERT_EQ(ty.shape(), x.shape());
  double l = 0, r = 0;
  for (int64_t i = 0; i < y.numel(); ++i) l += cx[i] * y[i];
  for (int64_t i = 0; i < x.numel(); ++i) r += x[i] * ty[i];
  EXPECT_NEAR(l, r, 1e-10);
}

TEST(Attention, GradientWithKeyPaddingMask) {
  MaskTensor mask = MaskTensor::from({2, 4}, {0, 0, 1, 0, 0, 1, 1, 1});
  EXPECT_GRAD_OK([mask](const V& v) { return attention(v[0], v[1], v[2], mask); },
                 {rand_t({2, 2, 3, 4}, 1), rand_t({2, 2, 4, 4}, 2), rand_t({2, 2, 4, 3}, 3)});
  EXPECT_GRAD_OK([](const V& v) { return attention(v[0], v[1], v[2]); },
                 {rand_t({1, 3, 2, 4}, 4), rand_t({1, 3, 5, 4}, 5), rand_t({1, 3, 5, 2}, 6)});
}
TEST(Attention, MaskedKeysAreIgnored) {
  // Changing a padded key/value must not change the output.
  MaskTensor mask = MaskTensor::from({1, 3}, {0, 1, 0});
  TensorD q = rand_t({1, 1, 2, 4}, 1), k = rand_t({1, 1, 3, 4}, 2), v = rand_t({1, 1, 3, 2}, 3);
  auto o1 = attention(VarD(q), VarD(k), VarD(v), mask).value();
  for (int j = 0; j < 4; ++j) k[4 + j] += 5;
  for (int j = 0; j < 2; ++j) v[2 + j] -= 7;
  auto o2 = attention(VarD(q), VarD(k), VarD(v), mask).value();
  for (int64_t i = 0; i < o1.numel(); ++i) EXPECT_NEAR(o1[i], o2[i], 1e-14);
}

}  // namespace
}  // namespace dq::ag
