#include "policy/policy.h"

#include <algorithm>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autograd/profile.h"
#include "core/error.h"
#include "core/config_table.h"
#include "core/fs.h"
#include "nn/checkpoint.h"

namespace dq::policy {

using ag::Var;
using json = nlohmann::json;

HandScheme parse_hand_scheme(const std::string& s) {
  if (s == "raw") return HandScheme::kRaw;
  if (s == "separate") return HandScheme::kSeparate;
  if (s == "classify") return HandScheme::kClassify;
  if (s == "code") return HandScheme::kCode;
  throw UsageError("unknown hand scheme '" + s + "' (raw, separate, classify, code)");
}

const char* hand_scheme_name(HandScheme h) {
  switch (h) {
    case HandScheme::kRaw: return "raw";
    case HandScheme::kSeparate: return "separate";
    case HandScheme::kClassify: return "classify";
    case HandScheme::kCode: return "code";
  }
  return "code";
}

// ---- configs ---------------------------------------------------------------------------

PolicyConfig PolicyConfig::rise_default() { return PolicyConfig{}; }

PolicyConfig PolicyConfig::small() {
  PolicyConfig c;
  c.name = "small";
  c.encoder.init_dim = 32;
  c.encoder.planes = {32, 64, 128, 256};
  c.encoder.out_channels = 256;
  c.transformer.d_model = 256;
  c.transformer.encoder_layers = 2;
  c.transformer.dim_feedforward = 1024;
  c.unet.down_dims = {128, 256};
  c.classify_hidden = {256, 256};
  return c;
}

PolicyConfig PolicyConfig::by_name(const std::string& n) {
  if (n == "default") return rise_default();
  if (n == "small") return small();
  throw UsageError("unknown policy config '" + n + "' (default, small)");
}

int PolicyConfig::diffusion_dim() const {
  switch (hand) {
    case HandScheme::kRaw: return arm_dim + hand_dim;
    case HandScheme::kCode: return arm_dim + 1;
    default: return arm_dim;
  }
}

// The field tables (core/config_table.h): each field of the policy's configuration named once, for
// policy.json's writing and reading alike. (The hand scheme is a string; PolicyConfig's own.)
template <class F>
void fields(EncoderConfig& e, F&& f) {
  f("in_channels", e.in_channels);
  f("init_dim", e.init_dim);
  f("planes", e.planes);
  f("out_channels", e.out_channels);
  f("conv1_kernel", e.conv1_kernel);
  f("stem_bn_momentum", e.stem_bn_momentum);
  f("block_bn_momentum", e.block_bn_momentum);
  f("max_tokens", e.max_tokens);
  f("pos_max", e.pos_max);
  f("pos_temperature", e.pos_temperature);
}
template <class F>
void fields(TransformerConfig& t, F&& f) {
  f("d_model", t.d_model);
  f("heads", t.heads);
  f("encoder_layers", t.encoder_layers);
  f("decoder_layers", t.decoder_layers);
  f("dim_feedforward", t.dim_feedforward);
  f("dropout", t.dropout);
}
template <class F>
void fields(UnetConfig& u, F&& f) {
  f("down_dims", u.down_dims);
  f("kernel_size", u.kernel_size);
  f("n_groups", u.n_groups);
  f("step_embed_dim", u.step_embed_dim);
}
template <class F>
void fields(DiffusionConfig& d, F&& f) {
  f("num_train_timesteps", d.num_train_timesteps);
  f("max_beta", d.max_beta);
  f("clip_sample", d.clip_sample);
  f("clip_sample_range", d.clip_sample_range);
  f("set_alpha_to_one", d.set_alpha_to_one);
  f("steps_offset", d.steps_offset);
  f("num_inference_steps", d.num_inference_steps);
  f("prediction_type", d.prediction_type);
}
template <class F>
void fields(PolicyConfig& c, F&& f) {
  f("name", c.name);
  f("encoder", c.encoder);
  f("transformer", c.transformer);
  f("unet", c.unet);
  f("diffusion", c.diffusion);
  f("horizon", c.horizon);
  f("arm_dim", c.arm_dim);
  f("hand_dim", c.hand_dim);
  f("num_codes", c.num_codes);
  f("classify_use_arm", c.classify_use_arm);
  f("classify_hidden", c.classify_hidden);
  f("classify_weight", c.classify_weight);
}

std::string PolicyConfig::to_json() const {
  json j = config_table::to_json(*this);
  j["hand"] = hand_scheme_name(hand);
  return j.dump(2);
}

PolicyConfig PolicyConfig::from_json(const std::string& text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& ex) {
    throw Error(fmt::format("policy config: not valid JSON: {}", ex.what()));
  }
  if (!j.is_object()) throw Error("policy config: expected a JSON object");
  PolicyConfig c;
  if (j.contains("hand")) {
    try {
      c.hand = parse_hand_scheme(j.at("hand").get<std::string>());
    } catch (const UsageError& e) {
      throw Error(std::string("policy config: ") + e.what());
    } catch (const json::exception& e) {
      throw Error(std::string("policy config: field 'hand': ") + e.what());
    }
    j.erase("hand");
  }
  config_table::from_json(j, c, "policy config");
  c.validate();
  return c;
}

void PolicyConfig::validate() const {
  auto bad = [](const std::string& what) { throw Error("policy config: " + what); };
  if (encoder.out_channels != transformer.d_model)
    bad(fmt::format("encoder.out_channels {} must equal transformer.d_model {}", encoder.out_channels,
                    transformer.d_model));
  if (encoder.in_channels < 1) bad(fmt::format("encoder.in_channels {} < 1", encoder.in_channels));
  if (encoder.init_dim < 1) bad(fmt::format("encoder.init_dim {} < 1", encoder.init_dim));
  for (int p : encoder.planes)
    if (p < 1) bad(fmt::format("encoder.planes has {}", p));
  if (horizon < 1) bad(fmt::format("horizon {} < 1", horizon));
  if (diffusion.prediction_type != "epsilon" && diffusion.prediction_type != "sample")
    bad(fmt::format("diffusion.prediction_type '{}' must be epsilon or sample", diffusion.prediction_type));
  if (horizon % (1 << (std::max<size_t>(unet.down_dims.size(), 1) - 1)))
    bad(fmt::format("horizon {} not divisible by 2^{} (unet.down_dims)", horizon, unet.down_dims.size() - 1));
  if (arm_dim < 1) bad(fmt::format("arm_dim {} < 1", arm_dim));
  if ((hand == HandScheme::kRaw || hand == HandScheme::kSeparate) && hand_dim < 1)
    bad(fmt::format("hand_dim {} < 1", hand_dim));
  if (hand == HandScheme::kClassify && num_codes < 2) bad(fmt::format("num_codes {} < 2", num_codes));
  if (unet.kernel_size < 1 || unet.kernel_size % 2 == 0) bad(fmt::format("unet.kernel_size {} must be odd", unet.kernel_size));
}

// ---- diffusion head --------------------------------------------------------------------

DiffusionHead::DiffusionHead(int64_t action_dim, int64_t cond_dim, const PolicyConfig& c, Rng& rng)
    : model_(action_dim, cond_dim, c.unet, rng), sched_(c.diffusion), dim_(action_dim) {
  register_module("model", &model_);
}

Var DiffusionHead::loss(const Var& cond, const Tensor& actions, SampleStreams& rnd) const {
  const int64_t B = actions.size(0), per = actions.numel() / std::max<int64_t>(B, 1);
  if (rnd.size() != B) throw Error(fmt::format("policy: {} sample streams for a batch of {}", rnd.size(), B));
  Tensor noise(actions.shape());
  std::vector<int> t(B);
  const uint64_t call = rnd.begin_call();
  for (int64_t b = 0; b < B; ++b) {
    Rng r = rnd.stream(b, call);
    float* n = noise.data() + b * per;
    for (int64_t i = 0; i < per; ++i) n[i] = static_cast<float>(r.normal());
    t[b] = static_cast<int>(r.below(sched_.config().num_train_timesteps));
  }
  Tensor noisy = sched_.add_noise(actions, noise, t);
  Var pred = model_.forward(Var(noisy), t, cond);
  return ag::mse_loss(pred, Var(sched_.config().predicts_sample() ? actions : noise));
}

Tensor DiffusionHead::sample(const Var& cond, int64_t horizon, Rng& rng) const {
  ag::NoGrad ng;
  int64_t B = cond.size(0);
  const int n = inference_steps();
  Tensor x = NoiseScheduler::randn(Shape{B, horizon, dim_}, rng);
  const auto sampling = model_.begin_sampling(cond);
  for (int t : sched_.timesteps(n)) {
    Tensor out = model_.forward(Var(x), t, sampling).value();
    x = sched_.ddim_step_output(out, t, x, n);
  }
  return x;
}

void DiffusionHead::set_inference_steps(int n) {
  const int T = sched_.config().num_train_timesteps;
  if (n < 0 || n > T) throw UsageError(fmt::format("inference steps must be in [1, {}], got {}", T, n));
  steps_ = n;
}

// ---- policy ----------------------------------------------------------------------------

namespace {
const PolicyConfig& validated(const PolicyConfig& c) {
  c.validate();
  return c;
}
}  // namespace

Policy::Policy(const PolicyConfig& c, Rng& rng)
    : c_(validated(c)), encoder_(c.encoder, rng), transformer_(c.transformer, rng) {
  register_module("sparse_encoder", &encoder_);
  register_module("transformer", &transformer_);
  // nn.Embedding default init: N(0, 1).
  Tensor q(Shape{1, c.transformer.d_model});
  for (int64_t i = 0; i < q.numel(); ++i) q[i] = static_cast<float>(rng.normal());
  readout_embed_ = register_parameter("readout_embed.weight", q);
  const int64_t d = c.transformer.d_model;
  head_ = std::make_unique<DiffusionHead>(c.diffusion_dim(), d, c, rng);
  register_module("action_decoder", head_.get());
  if (c.hand == HandScheme::kSeparate) {
    hand_head_ = std::make_unique<DiffusionHead>(c.hand_dim, d, c, rng);
    register_module("hand_decoder", hand_head_.get());
  }
  if (c.hand == HandScheme::kClassify) {
    std::vector<int64_t> dims = {d + (c.classify_use_arm ? int64_t(c.horizon) * c.arm_dim : 0)};
    for (int h : c.classify_hidden) dims.push_back(h);
    dims.push_back(int64_t(c.horizon) * c.num_codes);
    classifier_ = std::make_unique<nn::MLP>(dims, nn::Activation::kRelu, rng);
    register_module("hand_classifier", classifier_.get());
  }
}

Var Policy::readout(const std::vector<Cloud>& clouds, SampleStreams* rnd, int64_t* tokens, int64_t* dropped) {
  const int64_t B = static_cast<int64_t>(clouds.size());
  const int C = c_.encoder.in_channels;
  if (B == 0) throw Error("policy: empty batch");
  int64_t n = 0;
  for (int64_t b = 0; b < B; ++b) {
    const Cloud& cl = clouds[b];
    if (cl.coords.size() % 3 || cl.feats.size() != cl.coords.size() / 3 * C)
      throw Error(fmt::format("policy: cloud {} has {} coordinates and {} features (need 3 and {} per site)", b,
                              cl.coords.size(), cl.feats.size(), C));
    if (cl.size() == 0) throw Error(fmt::format("policy: cloud {} is empty", b));
    n += cl.size();
  }
  std::vector<int32_t> coords;
  coords.reserve(4 * n);
  Tensor feats(Shape{n, C});
  float* pf = feats.data();
  for (int64_t b = 0; b < B; ++b) {
    const Cloud& cl = clouds[b];
    for (int64_t i = 0; i < cl.size(); ++i)
      coords.insert(coords.end(), {int32_t(b), cl.coords[3 * i], cl.coords[3 * i + 1], cl.coords[3 * i + 2]});
    pf = std::copy(cl.feats.begin(), cl.feats.end(), pf);
  }
  Tokens t;
  {
    ag::ProfileStage st("forward: sparse encoder (kernel maps included)");
    SparseTensor in{std::make_shared<CoordSet>(std::move(coords), 1), Var(feats)};
    t = encoder_.forward(in, B);
  }
  if (tokens) *tokens = std::accumulate(t.counts.begin(), t.counts.end(), int64_t(0));
  if (dropped) {
    *dropped = 0;
    for (int64_t b = 0; b < B; ++b) *dropped += t.sites[b] - t.counts[b];
  }
  ag::ProfileStage st("forward: transformer");
  Var hs = transformer_.forward(t.feats, Var(t.pos), t.mask, readout_embed_, rnd);  // [B, 1, d]
  return ag::reshape(hs, Shape{B, c_.transformer.d_model});
}

bool Policy::prepare_inference() {
  head_->prepare_inference();
  if (hand_head_) hand_head_->prepare_inference();
  return ag::half_supported();
}

void Policy::set_inference_steps(int n) {
  head_->set_inference_steps(n);
  if (hand_head_) hand_head_->set_inference_steps(n);
}

void Policy::clear_inference_cache() {
  head_->clear_inference();
  if (hand_head_) hand_head_->clear_inference();
}

LossTerms Policy::compute_loss(const Batch& batch, Rng& rng) {
  clear_inference_cache();
  const int64_t B = batch.size(), H = c_.horizon;
  auto check = [&](const Tensor& t, int64_t dim, const char* what) {
    if (!t.defined() || t.shape() != Shape{B, H, dim})
      throw Error(fmt::format("policy: batch.{} must be [{}, {}, {}], got {}", what, B, H, dim,
                              t.defined() ? t.shape().str() : "undefined"));
  };
  check(batch.arm, c_.arm_dim, "arm");
  std::vector<uint64_t> seeds = batch.seeds;
  if (seeds.empty())
    for (int64_t b = 0; b < B; ++b) seeds.push_back(rng.next_u64());
  if (static_cast<int64_t>(seeds.size()) != B)
    throw Error(fmt::format("policy: batch.seeds has {} seeds for {} samples", seeds.size(), B));
  SampleStreams rnd(std::move(seeds));
  LossTerms l;
  Var r = readout(batch.clouds, &rnd, &l.tokens, &l.dropped_sites);
  switch (c_.hand) {
    case HandScheme::kRaw:
    case HandScheme::kCode: {
      int64_t hd = c_.hand == HandScheme::kRaw ? c_.hand_dim : 1;
      check(batch.hand, hd, "hand");
      Tensor a = ag::concat(std::vector<Var>{Var(batch.arm), Var(batch.hand)}, 2).value();
      l.total = head_->loss(r, a, rnd);
      l.arm = l.total.item();
      break;
    }
    case HandScheme::kSeparate: {
      check(batch.hand, c_.hand_dim, "hand");
      Var la = head_->loss(r, batch.arm, rnd), lh = hand_head_->loss(r, batch.hand, rnd);
      l.arm = la.item();
      l.hand = lh.item();
      l.total = ag::add(la, lh);
      break;
    }
    case HandScheme::kClassify: {
      if (!batch.hand_class.defined() || batch.hand_class.shape() != Shape{B, H})
        throw Error(fmt::format("policy: batch.hand_class must be [{}, {}] code indices", B, H));
      for (int64_t i = 0; i < batch.hand_class.numel(); ++i)
        if (batch.hand_class[i] < 0 || batch.hand_class[i] >= c_.num_codes)
          throw Error(fmt::format("policy: hand code {} outside [0, {})", batch.hand_class[i], c_.num_codes));
      Var la = head_->loss(r, batch.arm, rnd);
      Var in = c_.classify_use_arm
                   ? ag::concat(std::vector<Var>{r, Var(batch.arm.reshaped(Shape{B, H * c_.arm_dim}))}, 1)
                   : r;
      Var logits = ag::reshape(classifier_->forward(in), Shape{B * H, c_.num_codes});
      Var ce = ag::cross_entropy(logits, batch.hand_class.reshaped(Shape{B * H}));
      l.arm = la.item();
      l.hand = ce.item();
      l.total = ag::add(la, ag::mul_scalar(ce, c_.classify_weight));
      break;
    }
  }
  return l;
}

Prediction Policy::predict(const std::vector<Cloud>& clouds, Rng& rng) {
  ag::NoGrad ng;
  const int64_t B = static_cast<int64_t>(clouds.size()), H = c_.horizon, A = c_.arm_dim;
  Var r = readout(clouds);
  Prediction p;
  Tensor s = head_->sample(r, H, rng);
  switch (c_.hand) {
    case HandScheme::kRaw:
    case HandScheme::kCode: {
      int64_t hd = s.size(2) - A;
      Var sv(s);
      p.arm = ag::slice(sv, 2, 0, A).value();
      p.hand = ag::slice(sv, 2, A, A + hd).value();
      break;
    }
    case HandScheme::kSeparate:
      p.arm = s;
      p.hand = hand_head_->sample(r, H, rng);
      break;
    case HandScheme::kClassify: {
      p.arm = s;
      Var in = c_.classify_use_arm ? ag::concat(std::vector<Var>{r, Var(s.reshaped(Shape{B, H * A}))}, 1) : r;
      Var prob = ag::softmax(ag::reshape(classifier_->forward(in), Shape{B, H, c_.num_codes}));
      p.hand = prob.value();
      p.hand_class = IndexTensor(Shape{B, H});
      for (int64_t i = 0; i < B * H; ++i) {
        const float* q = p.hand.data() + i * c_.num_codes;
        p.hand_class[i] = std::max_element(q, q + c_.num_codes) - q;
      }
      break;
    }
  }
  return p;
}

std::string config_path_for(const std::string& weights_path) {
  return std::filesystem::path(weights_path).replace_extension(".json").string();
}

void Policy::save(const std::string& path) const {
  std::string cfg = c_.to_json();
  nn::save_safetensors(*this, path, {{"dq_policy_config", cfg}});
  fs::atomic_write(config_path_for(path), cfg + "\n");
}

std::unique_ptr<Policy> Policy::load(const std::string& path) {
  std::string cp = config_path_for(path);
  if (!std::filesystem::exists(cp)) throw Error(cp, "policy config missing (written next to the weights by save)");
  PolicyConfig c;
  try {
    c = PolicyConfig::from_json(fs::read_file(cp));
  } catch (const Error& e) {
    throw Error(cp, e.what());
  }
  Rng rng(0);
  auto p = std::make_unique<Policy>(c, rng);
  auto meta = nn::load_safetensors(*p, path);
  auto it = meta.find("dq_policy_config");
  if (it != meta.end() && PolicyConfig::from_json(it->second).to_json() != c.to_json())
    throw Error(path, fmt::format("weights were saved with a different config than {}", cp));
  return p;
}

}  // namespace dq::policy
