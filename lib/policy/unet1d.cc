#include "policy/unet1d.h"

#include <cmath>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::policy {

using ag::conv1d_half;
using ag::half_supported;
using ag::HalfMatrix;
using ag::linear_half;
using ag::to_half;

namespace {
const HalfMatrix* find_half(const HalfCache* h, const Var& w) {
  if (!h || ag::grad_enabled()) return nullptr;
  auto it = h->find(w.node());
  return it == h->end() ? nullptr : &it->second;
}
Var conv_op(const nn::Conv1d& c, const Var& x, const HalfCache* h = nullptr) {
  const HalfMatrix* hw = find_half(h, c.weight);
  if (hw && x.size(0) * x.size(2) <= ag::kHalfMaxColumns)
    return Var(conv1d_half(x.value(), *hw, c.weight.size(2), c.bias.defined() ? &c.bias.value() : nullptr, c.stride,
                           c.padding));
  return ag::conv1d(x, c.weight, c.bias, c.stride, c.padding);
}
Var lin(const nn::Linear& l, const Var& x, const HalfCache* h = nullptr) {
  const HalfMatrix* hw = find_half(h, l.weight);
  if (hw && x.numel() / l.in_features <= ag::kHalfMaxColumns)
    return Var(linear_half(x.value(), *hw, l.bias.defined() ? &l.bias.value() : nullptr));
  return ag::linear(x, l.weight, l.bias);
}
}  // namespace

Var Conv1dBlock::forward(const Var& x) const { return ag::mish(norm.forward(conv_op(conv, x, half))); }

ConvTranspose1d::ConvTranspose1d(int64_t in, int64_t out, int kernel, int s, int p, Rng& rng) : stride(s), padding(p) {
  double bound = 1.0 / std::sqrt(double(out * kernel));
  weight = register_parameter("weight", nn::uniform_tensor({in, out, int64_t(kernel)}, bound, rng));
  bias = register_parameter("bias", nn::uniform_tensor({out}, bound, rng));
}

Conv1dBlock::Conv1dBlock(int64_t in, int64_t out, int kernel, int groups, Rng& rng)
    : conv(in, out, kernel, rng, 1, kernel / 2), norm(groups, out) {
  register_module("block.0", &conv);
  register_module("block.1", &norm);
}

ConditionalResidualBlock1D::ConditionalResidualBlock1D(int64_t in, int64_t out, int64_t cond_dim, int kernel,
                                                       int groups, Rng& rng)
    : block0(in, out, kernel, groups, rng),
      block1(out, out, kernel, groups, rng),
      cond_encoder(cond_dim, 2 * out, rng),
      out_channels(out) {
  register_module("blocks.0", &block0);
  register_module("blocks.1", &block1);
  register_module("cond_encoder.1", &cond_encoder);
  if (in != out) {
    residual_conv = std::make_unique<nn::Conv1d>(in, out, 1, rng);
    register_module("residual_conv", residual_conv.get());
  }
}

Var ConditionalResidualBlock1D::film(const Var& cond) const { return lin(cond_encoder, ag::mish(cond), half); }

Var ConditionalResidualBlock1D::forward_film(const Var& x, const Var& e) const {
  int64_t B = x.size(0), C = out_channels;
  if (e.dim() != 2 || e.size(0) != B || e.size(1) != 2 * C)
    throw Error(fmt::format("ConditionalResidualBlock1D: FiLM term {} for {} rows of {} channels", e.shape().str(), B, C));
  Var h = block0.forward(x);
  Var scale = ag::reshape(ag::slice(e, 1, 0, C), Shape{B, C, 1});
  Var bias = ag::reshape(ag::slice(e, 1, C, 2 * C), Shape{B, C, 1});
  h = ag::add(ag::mul(scale, h), bias);
  h = block1.forward(h);
  return ag::add(h, residual_conv ? conv_op(*residual_conv, x, half) : x);
}

Tensor sinusoidal_step_embedding(const std::vector<int>& t, int dim) {
  if (dim < 4 || dim % 2) throw Error(fmt::format("step embedding: dim must be even and >= 4, got {}", dim));
  int h = dim / 2;
  double f = std::log(10000.0) / (h - 1);
  Tensor e(Shape{static_cast<int64_t>(t.size()), dim});
  for (size_t b = 0; b < t.size(); ++b)
    for (int i = 0; i < h; ++i) {
      double v = t[b] * std::exp(-f * i);
      e[b * dim + i] = static_cast<float>(std::sin(v));
      e[b * dim + h + i] = static_cast<float>(std::cos(v));
    }
  return e;
}

ConditionalUnet1D::ConditionalUnet1D(int64_t input_dim, int64_t global_cond_dim, const UnetConfig& c, Rng& rng)
    : c_(c),
      input_dim_(input_dim),
      step_l1_(c.step_embed_dim, 4 * c.step_embed_dim, rng),
      step_l2_(4 * c.step_embed_dim, c.step_embed_dim, rng) {
  if (c.down_dims.empty() || input_dim < 1)
    throw Error(fmt::format("ConditionalUnet1D: need down dims and input_dim >= 1 (got {} dims, input {})",
                            c.down_dims.size(), input_dim));
  for (int d : c.down_dims)
    if (d % c.n_groups) throw Error(fmt::format("ConditionalUnet1D: width {} not divisible by {} groups", d, c.n_groups));
  register_module("diffusion_step_encoder.1", &step_l1_);
  register_module("diffusion_step_encoder.3", &step_l2_);
  int64_t cond = c.step_embed_dim + global_cond_dim;
  int K = c.kernel_size, G = c.n_groups;
  std::vector<int64_t> dims = {input_dim};
  dims.insert(dims.end(), c.down_dims.begin(), c.down_dims.end());
  size_t n = c.down_dims.size();
  for (size_t i = 0; i < n; ++i) {
    Level l;
    l.res1 = std::make_unique<ConditionalResidualBlock1D>(dims[i], dims[i + 1], cond, K, G, rng);
    l.res2 = std::make_unique<ConditionalResidualBlock1D>(dims[i + 1], dims[i + 1], cond, K, G, rng);
    if (i + 1 < n) l.down = std::make_unique<nn::Conv1d>(dims[i + 1], dims[i + 1], 3, rng, 2, 1);
    down_.push_back(std::move(l));
    auto& r = down_.back();
    register_module(fmt::format("down_modules.{}.0", i), r.res1.get());
    register_module(fmt::format("down_modules.{}.1", i), r.res2.get());
    if (r.down) register_module(fmt::format("down_modules.{}.2.conv", i), r.down.get());
  }
  int64_t mid = dims.back();
  mid1_ = std::make_unique<ConditionalResidualBlock1D>(mid, mid, cond, K, G, rng);
  mid2_ = std::make_unique<ConditionalResidualBlock1D>(mid, mid, cond, K, G, rng);
  register_module("mid_modules.0", mid1_.get());
  register_module("mid_modules.1", mid2_.get());
  for (auto& l : down_) blocks_.insert(blocks_.end(), {l.res1.get(), l.res2.get()});
  blocks_.insert(blocks_.end(), {mid1_.get(), mid2_.get()});
  // Up path over reversed(in_out[1:]): (dims[i], dims[i+1]) for i = n-1 .. 1.
  for (size_t j = 0; j + 1 < n; ++j) {
    size_t i = n - 1 - j;
    int64_t din = dims[i], dout = dims[i + 1];
    Level l;
    l.res1 = std::make_unique<ConditionalResidualBlock1D>(2 * dout, din, cond, K, G, rng);
    l.res2 = std::make_unique<ConditionalResidualBlock1D>(din, din, cond, K, G, rng);
    bool last = j + 1 >= n;  // as Diffusion Policy: is_last = ind >= len(in_out) - 1, never true here
    if (!last) l.up = std::make_unique<ConvTranspose1d>(din, din, 4, 2, 1, rng);
    up_.push_back(std::move(l));
    auto& r = up_.back();
    register_module(fmt::format("up_modules.{}.0", j), r.res1.get());
    register_module(fmt::format("up_modules.{}.1", j), r.res2.get());
    if (r.up) register_module(fmt::format("up_modules.{}.2.conv", j), r.up.get());
    blocks_.insert(blocks_.end(), {r.res1.get(), r.res2.get()});
  }
  final_block_ = std::make_unique<Conv1dBlock>(dims[1], dims[1], K, G, rng);
  final_conv_ = std::make_unique<nn::Conv1d>(dims[1], input_dim, 1, rng);
  register_module("final_conv.0", final_block_.get());
  register_module("final_conv.1", final_conv_.get());
}

Var ConditionalUnet1D::step_feature(const std::vector<int>& timesteps) const {
  Var temb(sinusoidal_step_embedding(timesteps, c_.step_embed_dim));
  const HalfCache* hc = half_.empty() ? nullptr : &half_;
  return lin(step_l2_, ag::mish(lin(step_l1_, temb, hc)), hc);
}

Var ConditionalUnet1D::forward(const Var& sample, const std::vector<int>& timesteps, const Var& global_cond) const {
  if (sample.dim() != 3 || static_cast<int64_t>(timesteps.size()) != sample.size(0))
    throw Error(fmt::format("ConditionalUnet1D: sample {} with {} timesteps", sample.shape().str(), timesteps.size()));
  Var g = step_feature(timesteps);
  if (global_cond.defined()) g = ag::concat(std::vector<Var>{g, global_cond}, 1);
  std::vector<Var> films;
  for (const auto* b : blocks_) films.push_back(b->film(g));
  return run(sample, films);
}

ConditionalUnet1D::Sampling ConditionalUnet1D::begin_sampling(const Var& global_cond) const {
  Sampling s{global_cond, {}};
  if (!prepared_ || !global_cond.defined() || film_split_.size() != blocks_.size()) return s;
  ag::NoGrad ng;
  Tensor m = ag::mish(global_cond).value();
  for (size_t k = 0; k < blocks_.size(); ++k) {
    const auto& f = film_split_[k];
    const Var& bias = blocks_[k]->cond_encoder.bias;
    s.obs_film.push_back(half_supported() ? linear_half(m, f.h_obs, bias.defined() ? &bias.value() : nullptr)
                                          : ag::linear(Var(m), Var(f.w_obs), bias).value());
  }
  return s;
}

Var ConditionalUnet1D::forward(const Var& sample, int t, const Sampling& s) const {
  const int64_t B = sample.size(0);
  if (s.obs_film.size() != blocks_.size()) return forward(sample, std::vector<int>(static_cast<size_t>(B), t), s.cond);
  ag::NoGrad ng;
  auto it = step_film_.find(t);
  if (it == step_film_.end()) {
    Tensor m = ag::mish(step_feature({t})).value();  // [1, step_embed_dim]
    std::vector<Tensor> per;
    for (const auto& f : film_split_)
      per.push_back(half_supported() ? linear_half(m, f.h_step, nullptr) : ag::linear(Var(m), Var(f.w_step), Var()).value());
    it = step_film_.emplace(t, std::move(per)).first;
  }
  std::vector<Var> films;
  for (size_t k = 0; k < blocks_.size(); ++k) {
    const Tensor& obs = s.obs_film[k];
    if (obs.size(0) != B) throw Error(fmt::format("ConditionalUnet1D: sampling state for {} rows, sample has {}", obs.size(0), B));
    Tensor e = obs.clone();
    const int64_t n = e.size(1);
    const float* st = it->second[k].data();
    for (int64_t b = 0; b < B; ++b)
      for (int64_t i = 0; i < n; ++i) e[b * n + i] += st[i];
    films.push_back(Var(std::move(e)));
  }
  return run(sample, films);
}

Var ConditionalUnet1D::run(const Var& sample, const std::vector<Var>& films) const {
  if (sample.dim() != 3 || sample.size(2) != input_dim_)
    throw Error(fmt::format("ConditionalUnet1D: sample {} for input dim {}", sample.shape().str(), input_dim_));
  int64_t T = sample.size(1);
  if (T % (int64_t(1) << (c_.down_dims.size() - 1)))
    throw Error(fmt::format("ConditionalUnet1D: horizon {} not divisible by 2^{}", T, c_.down_dims.size() - 1));
  const HalfCache* hc = half_.empty() ? nullptr : &half_;
  size_t k = 0;
  auto block = [&](const ConditionalResidualBlock1D& b, const Var& x) { return b.forward_film(x, films[k++]); };
  Var x = ag::transpose(sample, 1, 2);  // [B, A, T]
  std::vector<Var> skips;
  for (auto& l : down_) {
    x = block(*l.res2, block(*l.res1, x));
    skips.push_back(x);
    if (l.down) x = conv_op(*l.down, x, hc);
  }
  x = block(*mid2_, block(*mid1_, x));
  for (auto& l : up_) {
    x = ag::concat(std::vector<Var>{x, skips.back()}, 1);
    skips.pop_back();
    x = block(*l.res2, block(*l.res1, x));
    if (l.up) x = l.up->forward(x);
  }
  x = conv_op(*final_conv_, final_block_->forward(x), hc);
  return ag::transpose(x, 1, 2);
}

}  // namespace dq::policy

namespace dq::policy {

void ConditionalUnet1D::set_half_pointers(const HalfCache* h) {
  auto blk = [&](ConditionalResidualBlock1D* b) {
    b->half = h;
    b->block0.half = h;
    b->block1.half = h;
  };
  for (auto& l : down_) blk(l.res1.get()), blk(l.res2.get());
  for (auto& l : up_) blk(l.res1.get()), blk(l.res2.get());
  blk(mid1_.get());
  blk(mid2_.get());
  final_block_->half = h;
}

void ConditionalUnet1D::prepare_inference() {
  clear_inference();
  const bool half = half_supported();
  if (half) {
    // Every conv / linear weight (the transposed-conv upsamplers keep the engine's op).
    for (auto& [name, p] : named_parameters()) {
      bool upsampler = name.rfind("up_modules.", 0) == 0 && name.find(".2.conv.") != std::string::npos;
      if (p.dim() >= 2 && !upsampler) half_[p.node()] = to_half(p.value());
    }
    set_half_pointers(&half_);
  }
  // FiLM weights [2·out, step ⊕ obs] split by columns.
  const int64_t S = c_.step_embed_dim;
  for (const auto* b : blocks_) {
    const Tensor& w = b->cond_encoder.weight.value();
    const int64_t rows = w.size(0), cols = w.size(1);
    if (cols <= S) {  // no observation condition: nothing to split
      film_split_.clear();
      break;
    }
    FilmSplit f{Tensor(Shape{rows, S}), Tensor(Shape{rows, cols - S}), {}, {}};
    for (int64_t r = 0; r < rows; ++r) {
      std::copy_n(w.data() + r * cols, S, f.w_step.data() + r * S);
      std::copy_n(w.data() + r * cols + S, cols - S, f.w_obs.data() + r * (cols - S));
    }
    if (half) {
      f.h_step = to_half(f.w_step);
      f.h_obs = to_half(f.w_obs);
    }
    film_split_.push_back(std::move(f));
  }
  prepared_ = true;
}

void ConditionalUnet1D::clear_inference() {
  half_.clear();
  film_split_.clear();
  step_film_.clear();
  prepared_ = false;
  set_half_pointers(nullptr);
}

}  // namespace dq::policy
