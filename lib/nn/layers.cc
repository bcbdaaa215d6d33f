#include "nn/layers.h"

#include <cmath>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::nn {

Linear::Linear(int64_t in, int64_t out, Rng& rng, bool has_bias) : in_features(in), out_features(out) {
  if (in <= 0 || out <= 0) throw Error(fmt::format("Linear: sizes must be positive, got {} -> {}", in, out));
  double bound = 1.0 / std::sqrt(static_cast<double>(in));
  weight = register_parameter("weight", uniform_tensor({out, in}, bound, rng));
  if (has_bias) bias = register_parameter("bias", uniform_tensor({out}, bound, rng));
}

Var activate(const Var& x, Activation a) {
  switch (a) {
    case Activation::kRelu: return ag::relu(x);
    case Activation::kGelu: return ag::gelu(x);
    case Activation::kMish: return ag::mish(x);
    case Activation::kSilu: return ag::silu(x);
    case Activation::kTanh: return ag::tanh(x);
    case Activation::kSigmoid: return ag::sigmoid(x);
    case Activation::kNone: return x;
  }
  return x;
}

Activation parse_activation(const std::string& n) {
  if (n == "relu") return Activation::kRelu;
  if (n == "gelu") return Activation::kGelu;
  if (n == "mish") return Activation::kMish;
  if (n == "silu") return Activation::kSilu;
  if (n == "tanh") return Activation::kTanh;
  if (n == "sigmoid") return Activation::kSigmoid;
  if (n == "none") return Activation::kNone;
  throw UsageError("unknown activation '" + n + "' (relu, gelu, mish, silu, tanh, sigmoid, none)");
}

const char* activation_name(Activation a) {
  switch (a) {
    case Activation::kRelu: return "relu";
    case Activation::kGelu: return "gelu";
    case Activation::kMish: return "mish";
    case Activation::kSilu: return "silu";
    case Activation::kTanh: return "tanh";
    case Activation::kSigmoid: return "sigmoid";
    case Activation::kNone: return "none";
  }
  return "none";
}

MLP::MLP(const std::vector<int64_t>& dims, Activation act, Rng& rng) : act_(act) {
  if (dims.size() < 2) throw Error("MLP: need at least input and output sizes");
  for (size_t i = 0; i + 1 < dims.size(); ++i) {
    layers_.push_back(std::make_unique<Linear>(dims[i], dims[i + 1], rng));
    register_module("layers." + std::to_string(i), layers_.back().get());
  }
}

Var MLP::forward(const Var& x) const {
  Var h = x;
  for (size_t i = 0; i < layers_.size(); ++i) {
    h = layers_[i]->forward(h);
    if (i + 1 < layers_.size()) h = activate(h, act_);
  }
  return h;
}

LayerNorm::LayerNorm(int64_t dim, double e) : eps(e) {
  weight = register_parameter("weight", Tensor::full({dim}, 1.0f));
  bias = register_parameter("bias", Tensor::zeros({dim}));
}

GroupNorm::GroupNorm(int g, int64_t channels, double e) : groups(g), eps(e) {
  if (g <= 0 || channels % g != 0)
    throw Error(fmt::format("GroupNorm: {} channels not divisible into {} groups", channels, g));
  weight = register_parameter("weight", Tensor::full({channels}, 1.0f));
  bias = register_parameter("bias", Tensor::zeros({channels}));
}

BatchNorm::BatchNorm(int64_t channels, double m, double e) : momentum(m), eps(e) {
  weight = register_parameter("weight", Tensor::full({channels}, 1.0f));
  bias = register_parameter("bias", Tensor::zeros({channels}));
  running_mean = Tensor::zeros({channels});
  running_var = Tensor::full({channels}, 1.0f);
  register_buffer("running_mean", &running_mean);
  register_buffer("running_var", &running_var);
}

Conv1d::Conv1d(int64_t in, int64_t out, int kernel, Rng& rng, int s, int p, bool has_bias) : stride(s), padding(p) {
  if (in <= 0 || out <= 0 || kernel <= 0)
    throw Error(fmt::format("Conv1d: sizes must be positive, got {} -> {}, kernel {}", in, out, kernel));
  double bound = 1.0 / std::sqrt(static_cast<double>(in * kernel));
  weight = register_parameter("weight", uniform_tensor({out, in, kernel}, bound, rng));
  if (has_bias) bias = register_parameter("bias", uniform_tensor({out}, bound, rng));
}

MultiheadAttention::MultiheadAttention(int64_t e, int h, Rng& rng) : out_proj(e, e, rng), embed_dim(e), heads(h) {
  if (h <= 0 || e % h != 0) throw Error(fmt::format("MultiheadAttention: embed dim {} not divisible by {} heads", e, h));
  double xavier = std::sqrt(6.0 / static_cast<double>(e + 3 * e));  // xavier_uniform on [3E, E]
  in_proj_weight = register_parameter("in_proj_weight", uniform_tensor({3 * e, e}, xavier, rng));
  in_proj_bias = register_parameter("in_proj_bias", Tensor::zeros({3 * e}));
  out_proj.bias.mutable_value().set_zero();
  register_module("out_proj", &out_proj);
}

Var MultiheadAttention::forward(const Var& query, const Var& key, const Var& value, const MaskTensor& mask) const {
  if (query.dim() != 3 || key.dim() != 3 || value.dim() != 3 || query.size(2) != embed_dim ||
      key.size(2) != embed_dim || value.size(2) != embed_dim || key.size(1) != value.size(1))
    throw Error(fmt::format("MultiheadAttention: query {}, key {}, value {} for embed dim {}", query.shape().str(),
                            key.shape().str(), value.shape().str(), embed_dim));
  int64_t E = embed_dim, B = query.size(0), Lq = query.size(1), Lk = key.size(1), dh = E / heads;
  auto proj = [&](const Var& x, int i, int64_t L) {
    Var w = ag::slice(in_proj_weight, 0, i * E, (i + 1) * E);
    Var b = ag::slice(in_proj_bias, 0, i * E, (i + 1) * E);
    Var y = ag::linear(x, w, b);                                  // [B, L, E]
    return ag::permute(ag::reshape(y, Shape{B, L, heads, dh}), {0, 2, 1, 3});  // [B, H, L, dh]
  };
  Var q = proj(query, 0, Lq), k = proj(key, 1, Lk), v = proj(value, 2, Lk);
  Var o = ag::attention(q, k, v, mask);                             // [B, H, Lq, dh]
  o = ag::reshape(ag::permute(o, {0, 2, 1, 3}), Shape{B, Lq, E});
  return out_proj.forward(o);
}

}  // namespace dq::nn
