// Modules: parameter names and shapes (PyTorch's), train/eval behaviour, and that the
// composed MultiheadAttention equals the same computation written out by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "nn/layers.h"

namespace dq::nn {
namespace {

std::vector<std::string> names(const Module& m) {
  std::vector<std::string> n;
  for (auto& [k, v] : m.named_parameters()) n.push_back(k + v.shape().str());
  for (auto& [k, t] : m.named_buffers()) n.push_back(k + t->shape().str());
  return n;
}

TEST(Layers, NamedParameters) {
  Rng rng(1);
  MLP mlp({6, 32, 32, 4}, Activation::kRelu, rng);
  EXPECT_EQ(names(mlp), (std::vector<std::string>{"layers.0.weight[32, 6]", "layers.0.bias[32]",
                                                  "layers.1.weight[32, 32]", "layers.1.bias[32]",
                                                  "layers.2.weight[4, 32]", "layers.2.bias[4]"}));
  EXPECT_EQ(mlp.num_parameters(), 32 * 6 + 32 + 32 * 32 + 32 + 4 * 32 + 4);
  BatchNorm bn(8);
  EXPECT_EQ(names(bn), (std::vector<std::string>{"weight[8]", "bias[8]", "running_mean[8]", "running_var[8]"}));
  MultiheadAttention mha(16, 4, rng);
  EXPECT_EQ(names(mha), (std::vector<std::string>{"in_proj_weight[48, 16]", "in_proj_bias[48]",
                                                  "out_proj.weight[16, 16]", "out_proj.bias[16]"}));
  Conv1d conv(3, 5, 4, rng, 2, 1);
  EXPECT_EQ(names(conv), (std::vector<std::string>{"weight[5, 3, 4]", "bias[5]"}));
  GroupNorm gn(2, 8);
  EXPECT_EQ(names(gn), (std::vector<std::string>{"weight[8]", "bias[8]"}));
  EXPECT_THROW(GroupNorm(3, 8), Error);
}

TEST(Layers, LinearInitBoundsAndDeterminism) {
  Rng a(7), b(7);
  Linear l1(100, 10, a), l2(100, 10, b);
  EXPECT_EQ(l1.weight.value().vec(), l2.weight.value().vec());
  for (float w : l1.weight.value().vec()) EXPECT_LE(std::abs(w), 0.1f);
}

TEST(Layers, BatchNormTrainEval) {
  BatchNorm bn(2, 0.5);
  Tensor x = Tensor::from({3, 2}, {1, 10, 2, 20, 3, 30});
  auto y = bn.forward(Var(x)).value();  // training: batch statistics -> zero mean per channel
  EXPECT_NEAR(y[0] + y[2] + y[4], 0.0, 1e-5);
  EXPECT_NEAR(bn.running_mean[0], 1.0, 1e-6);   // 0.5 * 0 + 0.5 * 2
  EXPECT_NEAR(bn.running_mean[1], 10.0, 1e-5);  // 0.5 * 0 + 0.5 * 20
  bn.eval();
  auto e = bn.forward(Var(x)).value();
  EXPECT_NEAR(e[0], (1 - 1.0) / std::sqrt(bn.running_var[0] + 1e-5), 1e-5);
}

TEST(Layers, MultiheadAttentionMatchesHandComputation) {
  Rng rng(3);
  int64_t E = 4, H = 2, dh = 2, L = 3;
  MultiheadAttention mha(E, H, rng);
  for (auto& [n, v] : mha.named_parameters()) {
    Var p = v;
    for (int64_t i = 0; i < p.numel(); ++i) p.mutable_value()[i] = static_cast<float>(rng.uniform(-0.5, 0.5));
  }
  Tensor x(Shape{1, L, E});
  for (int64_t i = 0; i < x.numel(); ++i) x[i] = static_cast<float>(rng.uniform(-1, 1));
  MaskTensor mask = MaskTensor::from({1, L}, {0, 0, 1});
  auto y = mha.forward(Var(x), Var(x), Var(x), mask).value();
  // By hand.
  const Tensor& W = mha.in_proj_weight.value();
  const Tensor& Bi = mha.in_proj_bias.value();
  auto proj = [&](int which, int64_t t, int64_t j) {
    double s = Bi[which * E + j];
    for (int64_t k = 0; k < E; ++k) s += W[(which * E + j) * E + k] * x[t * E + k];
    return s;
  };
  std::vector<double> ctx(L * E, 0.0);
  for (int64_t h = 0; h < H; ++h)
    for (int64_t i = 0; i < L; ++i) {
      std::vector<double> sc(L);
      double mx = -1e300, z = 0;
      for (int64_t j = 0; j < L; ++j) {
        double s = 0;
        for (int64_t c = 0; c < dh; ++c) s += proj(0, i, h * dh + c) * proj(1, j, h * dh + c);
        sc[j] = s / std::sqrt(double(dh));
        if (j < 2) mx = std::max(mx, sc[j]);
      }
      for (int64_t j = 0; j < 2; ++j) z += std::exp(sc[j] - mx);
      for (int64_t j = 0; j < 2; ++j)
        for (int64_t c = 0; c < dh; ++c) ctx[i * E + h * dh + c] += std::exp(sc[j] - mx) / z * proj(2, j, h * dh + c);
    }
  const Tensor& Wo = mha.out_proj.weight.value();
  const Tensor& bo = mha.out_proj.bias.value();
  for (int64_t i = 0; i < L; ++i)
    for (int64_t j = 0; j < E; ++j) {
      double s = bo[j];
      for (int64_t k = 0; k < E; ++k) s += Wo[j * E + k] * ctx[i * E + k];
      EXPECT_NEAR(y[i * E + j], s, 1e-5) << i << "," << j;
    }
}

TEST(Layers, ActivationNames) {
  for (auto n : {"relu", "gelu", "mish", "silu", "tanh", "sigmoid", "none"})
    EXPECT_STREQ(activation_name(parse_activation(n)), n);
  EXPECT_THROW(parse_activation("swish2"), UsageError);
}

}  // namespace
}  // namespace dq::nn
