// The policy's layers: positional and step encodings against their formulas, the sparse
// encoder's tokens (stride, cap rule, batch independence), transformer padding invariance,
// UNet shapes, and finite-difference gradients (float, central differences) through the
// composed layers: sparse BasicBlock, encoder, transformer layers, FiLM residual block, UNet.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <set>

#include "core/error.h"
#include "autograd/gradcheck.h"
#include "policy/encoder.h"
#include "policy/transformer.h"
#include "policy/unet1d.h"

namespace dq::policy {
namespace {

Tensor rand_t(const Shape& s, Rng& rng, double a = 1) {
  Tensor t(s);
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<float>(rng.uniform(-a, a));
  return t;
}

// Finite-difference check of d(sum(f() * R))/dp for `per_param` random entries of every
// parameter of m (float, step eps). Returns the worst relative error.
double fd_check(nn::Module& m, const std::function<Var()>& f, int per_param = 6, double eps = 1e-2,
                uint64_t seed = 3) {
  Rng rng(seed);
  Var y0 = f();
  Tensor R = rand_t(y0.shape(), rng);
  auto loss = [&]() {
    ag::NoGrad ng;
    Var y = f();
    double s = 0;
    for (int64_t i = 0; i < y.numel(); ++i) s += double(y.value()[i]) * R[i];
    return s;
  };
  m.zero_grad();
  Var l = ag::sum(ag::mul(f(), Var(R)));
  l.backward();
  double worst = 0;
  for (auto& [name, p] : m.named_parameters()) {
    EXPECT_TRUE(p.has_grad()) << name << " got no gradient";
    if (!p.has_grad()) continue;
    for (int k = 0; k < per_param; ++k) {
      int64_t i = static_cast<int64_t>(rng.below(p.numel()));
      float old = p.value()[i];
      p.mutable_value()[i] = old + float(eps);
      double lp = loss();
      p.mutable_value()[i] = old - float(eps);
      double lm = loss();
      p.mutable_value()[i] = old;
      double num = (lp - lm) / (2 * eps), ana = p.grad()[i];
      double err = std::abs(num - ana) / std::max(1.0, std::abs(num));
      if (err > worst) worst = err;
      EXPECT_LT(err, 2e-2) << name << "[" << i << "]: analytic " << ana << " numeric " << num;
    }
  }
  return worst;
}

TEST(PositionalEncoding, MatchesFormula) {
  SparsePositionalEncoding pe(12, 800, 10000);
  std::vector<float> out(12);
  pe.encode(-3, 17, 900, out.data());  // z clamps to 799
  int n = 4;
  double p[3] = {-3 + 400, 17 + 400, 799};
  for (int a = 0; a < 3; ++a)
    for (int i = 0; i < n; ++i) {
      double v = p[a] / std::pow(10000.0, 2.0 * (i / 2) / n);
      EXPECT_NEAR(out[a * n + i], i % 2 ? std::cos(v) : std::sin(v), 1e-6);
    }
  // d not divisible by 3: z gets the remainder.
  SparsePositionalEncoding pe2(512);
  std::vector<float> o2(512);
  pe2.encode(0, 0, 0, o2.data());
  EXPECT_FLOAT_EQ(o2[0], std::sin(400.0f));
  EXPECT_NEAR(o2[341], std::cos(400.0 / std::pow(10000.0, 2.0 * 0 / 172)), 1e-6);
}

TEST(StepEmbedding, MatchesFormula) {
  Tensor e = sinusoidal_step_embedding({0, 37}, 8);
  ASSERT_EQ(e.shape(), (Shape{2, 8}));
  for (int i = 0; i < 4; ++i) {
    double f = std::exp(-std::log(10000.0) * i / 3);
    EXPECT_NEAR(e[i], 0, 1e-7);
    EXPECT_NEAR(e[4 + i], 1, 1e-7);
    EXPECT_NEAR(e[8 + i], std::sin(37 * f), 1e-6);
    EXPECT_NEAR(e[12 + i], std::cos(37 * f), 1e-6);
  }
}

// A cloud of `n` distinct random voxels inside a box of side `side` around `c`.
std::vector<int32_t> box_cloud(int n, int side, int32_t c, uint64_t seed) {
  Rng rng(seed);
  std::set<std::array<int32_t, 3>> s;
  while (static_cast<int>(s.size()) < n) {
    std::array<int32_t, 3> p;
    for (auto& v : p) v = c + static_cast<int32_t>(rng.below(side)) - side / 2;
    s.insert(p);
  }
  std::vector<int32_t> out;
  for (auto& p : s) out.insert(out.end(), p.begin(), p.end());
  return out;
}

EncoderConfig tiny_encoder() {
  EncoderConfig c;
  c.init_dim = 4;
  c.planes = {8, 8};
  c.out_channels = 12;
  c.max_tokens = 1000;
  return c;
}

SparseTensor batch_of(const std::vector<std::vector<int32_t>>& clouds, int C, Rng& rng) {
  std::vector<int32_t> c;
  for (size_t b = 0; b < clouds.size(); ++b)
    for (size_t i = 0; i < clouds[b].size(); i += 3)
      c.insert(c.end(), {int32_t(b), clouds[b][i], clouds[b][i + 1], clouds[b][i + 2]});
  auto cs = std::make_shared<CoordSet>(std::move(c), 1);
  return {cs, Var(rand_t(Shape{cs->size(), C}, rng))};
}

TEST(SparseEncoder, TokensStrideAndCap) {
  Rng rng(1);
  EncoderConfig c = tiny_encoder();
  SparseEncoder enc(c, rng);
  EXPECT_EQ(enc.backbone().total_stride(), 8);
  auto a = box_cloud(400, 40, 0, 2), b = box_cloud(50, 10, 5, 3);
  SparseTensor in = batch_of({a, b}, 6, rng);
  Tokens t = enc.forward(in, 2);
  // Expected token count: distinct floor(c / 8) cells.
  auto cells = [](const std::vector<int32_t>& v) {
    std::set<std::array<int32_t, 3>> s;
    for (size_t i = 0; i < v.size(); i += 3)
      s.insert({int32_t(std::floor(v[i] / 8.0)), int32_t(std::floor(v[i + 1] / 8.0)), int32_t(std::floor(v[i + 2] / 8.0))});
    return static_cast<int64_t>(s.size());
  };
  EXPECT_EQ(t.sites[0], cells(a));
  EXPECT_EQ(t.sites[1], cells(b));
  EXPECT_EQ(t.counts, t.sites);
  int64_t L = std::max(t.counts[0], t.counts[1]);
  EXPECT_EQ(t.feats.shape(), (Shape{2, L, 12}));
  for (int64_t i = 0; i < L; ++i) {
    EXPECT_EQ(t.mask[i], i < t.counts[0] ? 0 : 1);
    EXPECT_EQ(t.mask[L + i], i < t.counts[1] ? 0 : 1);
  }
  // Padded slots are zero.
  for (int64_t i = t.counts[1]; i < L; ++i)
    for (int d = 0; d < 12; ++d) EXPECT_EQ(t.feats.value()[(L + i) * 12 + d], 0.0f);

  // With a cap, the kept tokens are the evenly spaced subset of the sorted sites.
  EncoderConfig c2 = c;
  c2.max_tokens = 7;
  Rng r2(1);
  SparseEncoder capped(c2, r2);
  Tokens t2 = capped.forward(in, 2);
  ASSERT_EQ(t2.counts[0], 7);
  for (int i = 0; i < 7; ++i) {
    int64_t src = i * t.sites[0] / 7;
    for (int d = 0; d < 12; ++d)
      EXPECT_FLOAT_EQ(t2.feats.value()[i * 12 + d], t.feats.value()[src * 12 + d]) << i << " " << d;
    for (int d = 0; d < 12; ++d) EXPECT_FLOAT_EQ(t2.pos[i * 12 + d], t.pos[src * 12 + d]);
  }
  EXPECT_THROW(enc.forward(in, 3), Error);  // cloud 2 empty
}

TEST(SparseEncoder, EvalModeCloudsAreIndependentInABatch) {
  Rng rng(4);
  SparseEncoder enc(tiny_encoder(), rng);
  enc.eval();
  auto a = box_cloud(300, 30, 0, 5), b = box_cloud(200, 24, 40, 6);
  Rng f1(9);
  SparseTensor both = batch_of({a, b}, 6, f1);
  Tokens tb = enc.forward(both, 2);
  // Cloud b alone with the same features.
  std::vector<int32_t> cb;
  int64_t na = static_cast<int64_t>(a.size() / 3);
  for (size_t i = 0; i < b.size(); i += 3) cb.insert(cb.end(), {0, b[i], b[i + 1], b[i + 2]});
  Tensor fb(Shape{int64_t(b.size() / 3), 6});
  std::copy_n(both.feats.value().data() + na * 6, fb.numel(), fb.data());
  Tokens ts = enc.forward({std::make_shared<CoordSet>(cb, 1), Var(fb)}, 1);
  ASSERT_EQ(ts.counts[0], tb.counts[1]);
  int64_t L = tb.feats.size(1);
  for (int64_t i = 0; i < ts.counts[0] * 12; ++i) EXPECT_NEAR(ts.feats.value()[i], tb.feats.value()[L * 12 + i], 1e-5);
}

TEST(SparseEncoder, FiniteDifferenceGradients) {
  Rng rng(7);
  EncoderConfig c = tiny_encoder();
  c.planes = {6};
  c.out_channels = 6;
  SparseEncoder enc(c, rng);
  SparseTensor in = batch_of({box_cloud(60, 8, 0, 8), box_cloud(40, 6, 3, 9)}, 6, rng);
  fd_check(enc, [&]() { return enc.forward(in, 2).feats; }, 4, 5e-3);
}

TEST(SparseEncoder, BasicBlockFiniteDifferenceGradients) {
  Rng rng(8);
  SparseBasicBlock blk(3, 5, 2, 0.1, rng);
  SparseTensor in = batch_of({box_cloud(50, 8, 0, 10)}, 3, rng);
  fd_check(blk, [&]() {
    SparseContext ctx;
    return blk.forward(in, ctx).feats;
  }, 6, 5e-3);
}

TransformerConfig tiny_tf() {
  TransformerConfig c;
  c.d_model = 16;
  c.heads = 2;
  c.encoder_layers = 2;
  c.decoder_layers = 1;
  c.dim_feedforward = 24;
  c.dropout = 0.1;
  return c;
}

TEST(TransformerTest, PaddingDoesNotChangeTheReadout) {
  Rng rng(11);
  Transformer tf(tiny_tf(), rng);
  tf.eval();
  Var q(rand_t(Shape{1, 16}, rng));
  Tensor src = rand_t(Shape{1, 5, 16}, rng), pos = rand_t(Shape{1, 5, 16}, rng);
  Var a = tf.forward(Var(src), Var(pos), MaskTensor::zeros(Shape{1, 5}), q);
  // The same 5 tokens plus 3 padded ones holding garbage.
  Tensor src2 = rand_t(Shape{1, 8, 16}, rng, 5), pos2 = rand_t(Shape{1, 8, 16}, rng, 5);
  std::copy_n(src.data(), 80, src2.data());
  std::copy_n(pos.data(), 80, pos2.data());
  MaskTensor m = MaskTensor::zeros(Shape{1, 8});
  for (int i = 5; i < 8; ++i) m[i] = 1;
  Var b = tf.forward(Var(src2), Var(pos2), m, q);
  ASSERT_EQ(a.shape(), (Shape{1, 1, 16}));
  for (int i = 0; i < 16; ++i) EXPECT_NEAR(a.value()[i], b.value()[i], 1e-5);
  // Dropout is active in training mode.
  tf.train();
  SampleStreams streams({7});
  Var c = tf.forward(Var(src), Var(pos), MaskTensor::zeros(Shape{1, 5}), q, &streams);
  double diff = 0;
  for (int i = 0; i < 16; ++i) diff += std::abs(c.value()[i] - a.value()[i]);
  EXPECT_GT(diff, 1e-4);
}

// Dropout is drawn per sample: a sample's readout in training mode does not depend on the other
// samples of its batch or on the padding they force on it (what data parallelism relies on).
TEST(TransformerTest, DropoutIsPerSample) {
  Rng rng(14);
  Transformer tf(tiny_tf(), rng);
  tf.train();
  Var q(rand_t(Shape{1, 16}, rng));
  Tensor s0 = rand_t(Shape{1, 5, 16}, rng), p0 = rand_t(Shape{1, 5, 16}, rng);
  Tensor s1 = rand_t(Shape{1, 3, 16}, rng), p1 = rand_t(Shape{1, 3, 16}, rng);
  Tensor src(Shape{2, 5, 16}), pos(Shape{2, 5, 16});
  std::copy_n(s0.data(), 80, src.data());
  std::copy_n(p0.data(), 80, pos.data());
  std::copy_n(s1.data(), 48, src.data() + 80);
  std::copy_n(p1.data(), 48, pos.data() + 80);
  MaskTensor m = MaskTensor::zeros(Shape{2, 5});
  m[8] = m[9] = 1;
  SampleStreams both({101, 202}), first({101}), second({202});
  Var y = tf.forward(Var(src), Var(pos), m, q, &both);
  Var y0 = tf.forward(Var(s0), Var(p0), MaskTensor::zeros(Shape{1, 5}), q, &first);
  Var y1 = tf.forward(Var(s1), Var(p1), MaskTensor::zeros(Shape{1, 3}), q, &second);
  for (int i = 0; i < 16; ++i) {
    EXPECT_NEAR(y.value()[i], y0.value()[i], 1e-5);
    EXPECT_NEAR(y.value()[16 + i], y1.value()[i], 1e-5);
  }
  // ... and a different seed draws a different mask.
  SampleStreams other({303});
  Var y2 = tf.forward(Var(s0), Var(p0), MaskTensor::zeros(Shape{1, 5}), q, &other);
  double diff = 0;
  for (int i = 0; i < 16; ++i) diff += std::abs(y2.value()[i] - y0.value()[i]);
  EXPECT_GT(diff, 1e-4);
}

TEST(TransformerTest, FiniteDifferenceGradients) {
  Rng rng(12);
  TransformerConfig c = tiny_tf();
  c.dropout = 0;
  Transformer tf(c, rng);
  // At initialisation the decoder's first self-attention sees a zero target and zero biases,
  // so norm1 normalises an all-zero row (gradient ~ 1/sqrt(eps)); move the biases and norm
  // parameters off their initial values so finite differences are meaningful.
  for (auto& [n, p] : tf.named_parameters())
    if (p.dim() == 1)
      for (int64_t i = 0; i < p.numel(); ++i) p.mutable_value()[i] += static_cast<float>(rng.uniform(-0.5, 0.5));
  Var q(rand_t(Shape{1, 16}, rng));
  Tensor src = rand_t(Shape{2, 4, 16}, rng), pos = rand_t(Shape{2, 4, 16}, rng);
  MaskTensor m = MaskTensor::zeros(Shape{2, 4});
  m[7] = 1;
  fd_check(tf, [&]() { return tf.forward(Var(src), Var(pos), m, q); }, 3, 3e-3);
}

TEST(Unet1D, ShapesAndParameterNames) {
  Rng rng(13);
  UnetConfig c;
  c.down_dims = {16, 32};
  c.n_groups = 4;
  c.step_embed_dim = 8;
  ConditionalUnet1D u(10, 12, c, rng);
  Var y = u.forward(Var(rand_t(Shape{3, 20, 10}, rng)), {0, 50, 99}, Var(rand_t(Shape{3, 12}, rng)));
  EXPECT_EQ(y.shape(), (Shape{3, 20, 10}));
  std::set<std::string> names;
  for (auto& [n, p] : u.named_parameters()) names.insert(n + p.shape().str());
  EXPECT_TRUE(names.count("down_modules.0.0.blocks.0.block.0.weight[16, 10, 5]"));
  EXPECT_TRUE(names.count("down_modules.0.0.cond_encoder.1.weight[32, 20]"));  // FiLM: 2 x 16 from 8 + 12
  EXPECT_TRUE(names.count("down_modules.0.0.residual_conv.weight[16, 10, 1]"));
  EXPECT_TRUE(names.count("down_modules.0.2.conv.weight[16, 16, 3]"));
  EXPECT_TRUE(names.count("up_modules.0.0.blocks.0.block.0.weight[16, 64, 5]"));
  EXPECT_TRUE(names.count("up_modules.0.2.conv.weight[16, 16, 4]"));
  EXPECT_TRUE(names.count("final_conv.1.weight[10, 16, 1]"));
  EXPECT_FALSE(names.count("down_modules.1.2.conv.weight[32, 32, 3]"));  // last level: no downsample
  EXPECT_THROW(u.forward(Var(rand_t(Shape{1, 7, 10}, rng)), {0}, Var(rand_t(Shape{1, 12}, rng))), Error);
}

// The sampling path (FiLM split into step and observation parts, step parts cached, half
// weights where supported) gives the plain forward's output, for several steps and repeats.
TEST(Unet1D, SamplingPathMatchesForward) {
  Rng rng(16);
  UnetConfig c;
  c.down_dims = {16, 32};
  c.n_groups = 4;
  c.step_embed_dim = 8;
  ConditionalUnet1D u(10, 12, c, rng);
  ag::NoGrad ng;
  Tensor x = rand_t(Shape{2, 8, 10}, rng), g = rand_t(Shape{2, 12}, rng);
  std::vector<Tensor> plain;
  for (int t : {99, 50, 0}) plain.push_back(u.forward(Var(x), {t, t}, Var(g)).value());
  u.prepare_inference();
  ASSERT_TRUE(u.prepared());
  auto s = u.begin_sampling(Var(g));
  ASSERT_EQ(s.obs_film.size(), 8u);  // residual blocks: 2 per down level, 2 mid, 2 per up level
  for (int rep = 0; rep < 2; ++rep) {
    int k = 0;
    for (int t : {99, 50, 0}) {
      Tensor y = u.forward(Var(x), t, s).value();
      double worst = 0, scale = 0;
      for (int64_t i = 0; i < y.numel(); ++i) {
        worst = std::max(worst, double(std::abs(y[i] - plain[k][i])));
        scale = std::max(scale, double(std::abs(plain[k][i])));
      }
      EXPECT_LT(worst, 2e-3 * scale) << "t " << t << " repeat " << rep;
      ++k;
    }
  }
  u.clear_inference();
  EXPECT_FALSE(u.prepared());
  Tensor y = u.forward(Var(x), 50, u.begin_sampling(Var(g))).value();
  EXPECT_EQ(y.vec(), plain[1].vec());  // unprepared: exactly the plain forward
}

TEST(Unet1D, FilmConditioningChangesTheOutput) {
  Rng rng(14);
  ConditionalResidualBlock1D blk(4, 8, 6, 5, 4, rng);
  Tensor x = rand_t(Shape{1, 4, 8}, rng);
  Var a = blk.forward(Var(x), Var(rand_t(Shape{1, 6}, rng)));
  Var b = blk.forward(Var(x), Var(rand_t(Shape{1, 6}, rng)));
  double d = 0;
  for (int64_t i = 0; i < a.numel(); ++i) d += std::abs(a.value()[i] - b.value()[i]);
  EXPECT_GT(d, 1e-3);
}

TEST(Unet1D, FiniteDifferenceGradients) {
  Rng rng(15);
  ConditionalResidualBlock1D blk(4, 8, 6, 5, 4, rng);
  Tensor x = rand_t(Shape{2, 4, 8}, rng), cond = rand_t(Shape{2, 6}, rng);
  fd_check(blk, [&]() { return blk.forward(Var(x), Var(cond)); }, 6, 3e-3);
  UnetConfig c;
  c.down_dims = {8, 16};
  c.n_groups = 4;
  c.step_embed_dim = 8;
  ConditionalUnet1D u(3, 5, c, rng);
  Tensor s = rand_t(Shape{2, 8, 3}, rng), g = rand_t(Shape{2, 5}, rng);
  fd_check(u, [&]() { return u.forward(Var(s), {3, 70}, Var(g)); }, 2, 3e-3);
}

}  // namespace
}  // namespace dq::policy
