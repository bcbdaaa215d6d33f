// The policy end to end on a very small config: every hand scheme overfits a handful of
// synthetic samples (the loss on fixed noise/timesteps falls by a large factor, and DDIM samples
// reproduce the targets; every code right for classify), predictions have the documented shapes, save/load round-trips exactly, and bad inputs are refused.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <set>

#include "core/error.h"
#include "optim/optim.h"
#include "policy/policy.h"

namespace dq::policy {
namespace {

PolicyConfig tiny(HandScheme h) {
  PolicyConfig c;
  c.name = "tiny";
  c.encoder.init_dim = 8;
  c.encoder.planes = {8, 16};
  c.encoder.out_channels = 32;
  c.encoder.max_tokens = 16;
  c.transformer.d_model = 32;
  c.transformer.heads = 2;
  c.transformer.encoder_layers = 1;
  c.transformer.dim_feedforward = 64;
  c.transformer.dropout = 0;
  // One UNet level: Diffusion Policy's UNet never uses the full-resolution skip, so with
  // two levels a net this small must pass the signal through the stride-2 path and learns
  // slowly (a plain architectural fact, checked separately); the two-level path is covered
  // by the layer tests.
  c.unet.down_dims = {64};
  c.unet.n_groups = 4;
  c.unet.step_embed_dim = 16;
  c.diffusion.num_inference_steps = 10;
  // x0 prediction: a net this small samples its targets precisely after a few hundred steps
  // (with epsilon prediction it needs thousands; tests/deploy/policy_runner_test.cc).
  c.diffusion.prediction_type = "sample";
  c.horizon = 8;
  c.num_codes = 4;
  c.classify_hidden = {32};
  c.hand = h;
  return c;
}

// A small scene: a table patch and one box whose position depends on `seed`.
Cloud scene(uint64_t seed) {
  Rng rng(seed);
  Cloud c;
  std::set<std::array<int32_t, 3>> s;
  for (int x = -10; x < 10; ++x)
    for (int y = -10; y < 10; ++y) s.insert({x, y, 0});
  int bx = static_cast<int>(rng.below(12)) - 6, by = static_cast<int>(rng.below(12)) - 6;
  for (int x = 0; x < 4; ++x)
    for (int y = 0; y < 4; ++y)
      for (int z = 1; z < 5; ++z) s.insert({bx + x, by + y, z});
  for (auto& p : s) {
    c.coords.insert(c.coords.end(), p.begin(), p.end());
    float g = static_cast<float>(p[2] > 0 ? 1.0 : -0.5);
    c.feats.insert(c.feats.end(), {p[0] * 0.05f, p[1] * 0.05f, p[2] * 0.05f, g, -g, 0.2f});
  }
  return c;
}

Batch make_batch(const PolicyConfig& c, int B) {
  Batch b;
  Rng rng(77);
  const int64_t H = c.horizon;
  b.arm = Tensor(Shape{B, H, c.arm_dim});
  for (int i = 0; i < B; ++i) {
    b.clouds.push_back(scene(100 + i));
    for (int64_t t = 0; t < H; ++t)
      for (int d = 0; d < c.arm_dim; ++d)
        b.arm[(i * H + t) * c.arm_dim + d] = static_cast<float>(0.8 * std::sin(0.3 * t + d + 1.7 * i));
  }
  if (c.hand == HandScheme::kRaw || c.hand == HandScheme::kSeparate) {
    b.hand = Tensor(Shape{B, H, c.hand_dim});
    for (int64_t i = 0; i < b.hand.numel(); ++i) b.hand[i] = static_cast<float>(rng.uniform(-0.9, 0.9));
  } else if (c.hand == HandScheme::kCode) {
    b.hand = Tensor(Shape{B, H, 1});
    for (int i = 0; i < B; ++i)
      for (int64_t t = 0; t < H; ++t) b.hand[i * H + t] = i % 2 ? 0.6f : -0.6f;
  } else {
    b.hand_class = IndexTensor(Shape{B, H});
    for (int i = 0; i < B; ++i)
      for (int64_t t = 0; t < H; ++t) b.hand_class[i * H + t] = (i + (t >= H / 2)) % c.num_codes;
  }
  return b;
}

// Mean loss over a fixed set of noise draws (same rng seed each time).
double fixed_loss(Policy& p, const Batch& b, double* hand = nullptr) {
  ag::NoGrad ng;
  double s = 0, h = 0;
  for (int k = 0; k < 4; ++k) {
    Rng r(1000 + k);
    LossTerms l = p.compute_loss(b, r);
    s += l.total.item();
    h += l.hand;
  }
  if (hand) *hand = h / 4;
  return s / 4;
}

void overfit(HandScheme h) {
  PolicyConfig c = tiny(h);
  Rng init(233);
  Policy p(c, init);
  Batch b = make_batch(c, 4);
  p.eval();
  double before = fixed_loss(p, b);
  p.train();
  optim::AdamW opt(p.parameters(), 1e-3, 0.95, 0.999, 1e-8, 1e-6);
  Rng rng(5);
  for (int step = 0; step < 600; ++step) {
    opt.zero_grad();
    LossTerms l = p.compute_loss(b, rng);
    ASSERT_TRUE(std::isfinite(l.total.item()));
    l.total.backward();
    opt.step();
  }
  p.eval();
  double hand_after = 0;
  double after = fixed_loss(p, b, &hand_after);
  EXPECT_LT(after, before / 5) << hand_scheme_name(h) << ": loss " << before << " -> " << after;
  Rng pr(9);
  Prediction pred = p.predict(b.clouds, pr);
  const int64_t B = 4, H = c.horizon;
  EXPECT_EQ(pred.arm.shape(), (Shape{B, H, c.arm_dim}));
  // The sampled chunks reproduce the training targets (DDIM from noise, eval mode).
  double worst = 0;
  for (int64_t i = 0; i < pred.arm.numel(); ++i) worst = std::max(worst, double(std::abs(pred.arm[i] - b.arm[i])));
  EXPECT_LT(worst, 0.1) << hand_scheme_name(h) << ": sampled arm chunk differs from its target by " << worst;
  switch (h) {
    case HandScheme::kRaw:
    case HandScheme::kSeparate: EXPECT_EQ(pred.hand.shape(), (Shape{B, H, c.hand_dim})); break;
    case HandScheme::kCode: EXPECT_EQ(pred.hand.shape(), (Shape{B, H, 1})); break;
    case HandScheme::kClassify: {
      EXPECT_EQ(pred.hand.shape(), (Shape{B, H, c.num_codes}));
      ASSERT_EQ(pred.hand_class.shape(), (Shape{B, H}));
      // The classifier sees the sampled arm chunk, now precise: every code right (it was loosened
      // to 1/2 when epsilon prediction left the sampled chunks imprecise after 600 steps).
      int right = 0;
      for (int64_t i = 0; i < B * H; ++i) right += pred.hand_class[i] == b.hand_class[i];
      EXPECT_EQ(right, B * H) << "classify: " << right << " of " << B * H << " codes right";
      EXPECT_LT(hand_after, 0.2) << "classify: cross-entropy " << hand_after;
      break;
    }
  }
}

TEST(PolicyOverfit, Raw) { overfit(HandScheme::kRaw); }
TEST(PolicyOverfit, Separate) { overfit(HandScheme::kSeparate); }
TEST(PolicyOverfit, Classify) { overfit(HandScheme::kClassify); }
TEST(PolicyOverfit, Code) { overfit(HandScheme::kCode); }

// Diffusion noise and timesteps come from each sample's seed: a batch's loss is the mean of its
// samples' losses alone (eval mode, so batch norm does not couple them), whatever the batch.
TEST(PolicyTest, LossRandomnessIsPerSample) {
  for (HandScheme h : {HandScheme::kCode, HandScheme::kSeparate}) {
    PolicyConfig c = tiny(h);
    Rng init(3);
    Policy p(c, init);
    p.eval();
    ag::NoGrad ng;
    Batch b = make_batch(c, 2);
    b.seeds = {11, 22};
    Rng unused(0);
    double both = p.compute_loss(b, unused).total.item();
    double single[2];
    for (int i = 0; i < 2; ++i) {
      Batch one;
      one.clouds = {b.clouds[i]};
      const int64_t H = c.horizon;
      one.arm = Tensor::from(Shape{1, H, c.arm_dim}, std::vector<float>(b.arm.data() + i * H * c.arm_dim,
                                                                         b.arm.data() + (i + 1) * H * c.arm_dim));
      const int64_t hd = b.hand.size(2);
      one.hand = Tensor::from(Shape{1, H, hd}, std::vector<float>(b.hand.data() + i * H * hd, b.hand.data() + (i + 1) * H * hd));
      one.seeds = {b.seeds[i]};
      single[i] = p.compute_loss(one, unused).total.item();
    }
    EXPECT_NEAR(both, (single[0] + single[1]) / 2, 1e-5 * both) << hand_scheme_name(h);
    b.seeds = {11, 23};
    EXPECT_NE(p.compute_loss(b, unused).total.item(), both);
    b.seeds = {11};
    EXPECT_THROW(p.compute_loss(b, unused), Error);
  }
}

TEST(PolicyTest, ClassifyWithoutArmConditioning) {
  PolicyConfig c = tiny(HandScheme::kClassify);
  c.classify_use_arm = false;
  Rng init(1);
  Policy p(c, init);
  auto names = p.named_parameters();
  bool found = false;
  for (auto& [n, v] : names)
    if (n == "hand_classifier.layers.0.weight") {
      found = true;
      EXPECT_EQ(v.shape(), (Shape{32, 32}));  // readout only
    }
  EXPECT_TRUE(found);
  Batch b = make_batch(c, 2);
  Rng r(2);
  LossTerms l = p.compute_loss(b, r);
  EXPECT_GT(l.hand, 0);
  PolicyConfig c2 = tiny(HandScheme::kClassify);
  Rng init2(1);
  Policy p2(c2, init2);
  for (auto& [n, v] : p2.named_parameters())
    if (n == "hand_classifier.layers.0.weight") EXPECT_EQ(v.shape(), (Shape{32, 32 + 8 * 9}));
}

TEST(PolicyTest, ConfigsAndJsonRoundTrip) {
  PolicyConfig d = PolicyConfig::rise_default();
  EXPECT_EQ(d.encoder.planes, (std::vector<int>{64, 128, 256, 512}));
  EXPECT_EQ(d.transformer.d_model, 512);
  EXPECT_EQ(d.transformer.heads, 8);
  EXPECT_EQ(d.transformer.encoder_layers, 4);
  EXPECT_EQ(d.transformer.dim_feedforward, 2048);
  EXPECT_EQ(d.unet.down_dims, (std::vector<int>{256, 512}));
  EXPECT_EQ(d.diffusion.num_inference_steps, 20);
  EXPECT_EQ(d.horizon, 20);
  EXPECT_EQ(d.hand, HandScheme::kCode);
  EXPECT_EQ(d.diffusion_dim(), 10);
  PolicyConfig s = PolicyConfig::by_name("small");
  EXPECT_EQ(s.encoder.planes, (std::vector<int>{32, 64, 128, 256}));
  EXPECT_EQ(s.transformer.d_model, 256);
  EXPECT_EQ(s.transformer.encoder_layers, 2);
  EXPECT_EQ(s.unet.down_dims, (std::vector<int>{128, 256}));
  EXPECT_THROW(PolicyConfig::by_name("huge"), UsageError);
  PolicyConfig t = tiny(HandScheme::kSeparate);
  t.classify_use_arm = false;
  t.diffusion.num_inference_steps = 7;
  PolicyConfig u = PolicyConfig::from_json(t.to_json());
  EXPECT_EQ(u.to_json(), t.to_json());
  EXPECT_EQ(u.hand, HandScheme::kSeparate);
  EXPECT_THROW(PolicyConfig::from_json("{\"horizon\": 20, \"bogus\": 1}"), Error);
  EXPECT_THROW(PolicyConfig::from_json("{\"encoder\": {\"planez\": [1]}}"), Error);
  EXPECT_THROW(PolicyConfig::from_json("{\"hand\": \"fingers\"}"), Error);
  EXPECT_THROW(PolicyConfig::from_json("{\"horizon\": \"x\"}"), Error);
  EXPECT_THROW(PolicyConfig::from_json("not json"), Error);
  PolicyConfig bad = tiny(HandScheme::kCode);
  bad.encoder.out_channels = 16;
  Rng r(1);
  EXPECT_THROW(Policy(bad, r), Error);
}

TEST(PolicyTest, SaveLoadRoundTrip) {
  auto dir = std::filesystem::temp_directory_path() / ("dq_policy_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::string path = (dir / "policy.safetensors").string();
  PolicyConfig c = tiny(HandScheme::kClassify);
  Rng init(3);
  Policy p(c, init);
  // Train one step so batch-norm buffers move off their initial values.
  Batch b = make_batch(c, 2);
  Rng r(4);
  p.compute_loss(b, r).total.backward();
  p.eval();
  p.save(path);
  EXPECT_TRUE(std::filesystem::exists(dir / "policy.json"));
  auto q = Policy::load(path);
  q->eval();
  EXPECT_EQ(q->config().to_json(), c.to_json());
  Rng r1(8), r2(8);
  Prediction a = p.predict(b.clouds, r1), bb = q->predict(b.clouds, r2);
  EXPECT_EQ(a.arm.vec(), bb.arm.vec());
  EXPECT_EQ(a.hand.vec(), bb.hand.vec());
  // A config that does not match the weights is refused.
  PolicyConfig other = c;
  other.unet.down_dims = {16, 32};

  {
    std::FILE* f = std::fopen((dir / "policy.json").c_str(), "w");
    std::string js = other.to_json();
    std::fwrite(js.data(), 1, js.size(), f);
    std::fclose(f);
  }
  EXPECT_THROW(Policy::load(path), Error);
  std::filesystem::remove(dir / "policy.json");
  EXPECT_THROW(Policy::load(path), Error);
  std::filesystem::remove_all(dir);
}

TEST(PolicyTest, HalfPrecisionInferenceMatchesFloat) {
  PolicyConfig c = tiny(HandScheme::kSeparate);
  Rng init(21);
  Policy p(c, init);
  p.eval();
  Batch b = make_batch(c, 1);
  Rng r1(8), r2(8), r3(8);
  Prediction f = p.predict(b.clouds, r1);
  if (!p.prepare_inference()) GTEST_SKIP() << "build without F16C and AVX2/FMA or AVX-512";
  Prediction h = p.predict(b.clouds, r2);
  double worst = 0;
  for (int64_t i = 0; i < f.arm.numel(); ++i) worst = std::max(worst, double(std::abs(f.arm[i] - h.arm[i])));
  for (int64_t i = 0; i < f.hand.numel(); ++i) worst = std::max(worst, double(std::abs(f.hand[i] - h.hand[i])));
  EXPECT_LT(worst, 2e-2);
  EXPECT_GT(worst, 0.0);  // the half path was really taken
  // compute_loss drops the half copies: predictions are the float ones again (eval mode,
  // so batch-norm statistics do not move).
  Rng rl(1);
  p.compute_loss(make_batch(c, 2), rl);
  Prediction g = p.predict(b.clouds, r3);
  EXPECT_EQ(g.arm.vec(), f.arm.vec());
}

TEST(PolicyTest, BadBatches) {
  PolicyConfig c = tiny(HandScheme::kCode);
  Rng init(1);
  Policy p(c, init);
  Rng r(1);
  Batch b = make_batch(c, 2);
  Batch wrong = b;
  wrong.hand = Tensor::zeros(Shape{2, c.horizon, 6});
  EXPECT_THROW(p.compute_loss(wrong, r), Error);
  wrong = b;
  wrong.arm = Tensor::zeros(Shape{2, 4, 9});
  EXPECT_THROW(p.compute_loss(wrong, r), Error);
  wrong = b;
  wrong.clouds[1].feats.pop_back();
  EXPECT_THROW(p.compute_loss(wrong, r), Error);
  wrong = b;
  wrong.clouds[1] = Cloud{};
  EXPECT_THROW(p.compute_loss(wrong, r), Error);
  EXPECT_THROW(p.predict({}, r), Error);
  PolicyConfig cc = tiny(HandScheme::kClassify);
  Rng i2(1);
  Policy pc(cc, i2);
  Batch bc = make_batch(cc, 2);
  bc.hand_class[0] = 9;
  EXPECT_THROW(pc.compute_loss(bc, r), Error);
}

}  // namespace
}  // namespace dq::policy
