#include "policy/transformer.h"

#include <cmath>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::policy {

namespace {
// Dropout in training mode, drawn per sample (no streams: none, as in eval mode).
Var drop(const Var& x, double p, SampleStreams* rnd, bool training) {
  return p > 0 && training && rnd ? ag::mul(x, Var(rnd->dropout_mask(x.shape(), p))) : x;
}
Var with_pos(const Var& x, const Var& pos) { return pos.defined() ? ag::add(x, pos) : x; }
}  // namespace

TransformerEncoderLayer::TransformerEncoderLayer(const TransformerConfig& c, Rng& rng)
    : self_attn(c.d_model, c.heads, rng),
      linear1(c.d_model, c.dim_feedforward, rng),
      linear2(c.dim_feedforward, c.d_model, rng),
      norm1(c.d_model),
      norm2(c.d_model),
      dropout(c.dropout) {
  register_module("self_attn", &self_attn);
  register_module("linear1", &linear1);
  register_module("linear2", &linear2);
  register_module("norm1", &norm1);
  register_module("norm2", &norm2);
}

Var TransformerEncoderLayer::forward(const Var& src, const Var& pos, const MaskTensor& mask, SampleStreams* rnd) const {
  Var q = with_pos(src, pos);
  Var a = self_attn.forward(q, q, src, mask);
  Var x = norm1.forward(ag::add(src, drop(a, dropout, rnd, training())));
  Var f = linear2.forward(drop(ag::relu(linear1.forward(x)), dropout, rnd, training()));
  return norm2.forward(ag::add(x, drop(f, dropout, rnd, training())));
}

TransformerDecoderLayer::TransformerDecoderLayer(const TransformerConfig& c, Rng& rng)
    : self_attn(c.d_model, c.heads, rng),
      multihead_attn(c.d_model, c.heads, rng),
      linear1(c.d_model, c.dim_feedforward, rng),
      linear2(c.dim_feedforward, c.d_model, rng),
      norm1(c.d_model),
      norm2(c.d_model),
      norm3(c.d_model),
      dropout(c.dropout) {
  register_module("self_attn", &self_attn);
  register_module("multihead_attn", &multihead_attn);
  register_module("linear1", &linear1);
  register_module("linear2", &linear2);
  register_module("norm1", &norm1);
  register_module("norm2", &norm2);
  register_module("norm3", &norm3);
}

Var TransformerDecoderLayer::forward(const Var& tgt, const Var& memory, const Var& pos, const Var& query_pos,
                                     const MaskTensor& mask, SampleStreams* rnd) const {
  Var q = with_pos(tgt, query_pos);
  Var x = norm1.forward(ag::add(tgt, drop(self_attn.forward(q, q, tgt), dropout, rnd, training())));
  Var c = multihead_attn.forward(with_pos(x, query_pos), with_pos(memory, pos), memory, mask);
  x = norm2.forward(ag::add(x, drop(c, dropout, rnd, training())));
  Var f = linear2.forward(drop(ag::relu(linear1.forward(x)), dropout, rnd, training()));
  return norm3.forward(ag::add(x, drop(f, dropout, rnd, training())));
}

Transformer::Transformer(const TransformerConfig& c, Rng& rng) : c_(c), dec_norm_(c.d_model) {
  if (c.d_model <= 0 || c.heads <= 0 || c.d_model % c.heads || c.encoder_layers < 0 || c.decoder_layers < 1 ||
      c.dim_feedforward <= 0 || c.dropout < 0 || c.dropout >= 1)
    throw Error(fmt::format("Transformer: bad config d_model {} heads {} layers {}+{} ffn {} dropout {}", c.d_model,
                            c.heads, c.encoder_layers, c.decoder_layers, c.dim_feedforward, c.dropout));
  for (int i = 0; i < c.encoder_layers; ++i) {
    enc_.push_back(std::make_unique<TransformerEncoderLayer>(c, rng));
    register_module(fmt::format("encoder.layers.{}", i), enc_.back().get());
  }
  for (int i = 0; i < c.decoder_layers; ++i) {
    dec_.push_back(std::make_unique<TransformerDecoderLayer>(c, rng));
    register_module(fmt::format("decoder.layers.{}", i), dec_.back().get());
  }
  register_module("decoder.norm", &dec_norm_);
  xavier_uniform_all(*this, rng);
}

Var Transformer::forward(const Var& src, const Var& pos, const MaskTensor& mask, const Var& query_embed,
                         SampleStreams* rnd) const {
  if (src.dim() != 3 || src.size(2) != c_.d_model || query_embed.dim() != 2 || query_embed.size(1) != c_.d_model)
    throw Error(fmt::format("Transformer: src {} and query {} for d_model {}", src.shape().str(),
                            query_embed.shape().str(), c_.d_model));
  int64_t B = src.size(0), Q = query_embed.size(0), D = c_.d_model;
  Var memory = src;
  for (auto& l : enc_) memory = l->forward(memory, pos, mask, rnd);
  // Query positional embedding repeated over the batch: [B, Q, D].
  Var qpos = ag::add(ag::reshape(query_embed, Shape{1, Q, D}), Var(Tensor::zeros(Shape{B, Q, D})));
  Var tgt(Tensor::zeros(Shape{B, Q, D}));
  for (auto& l : dec_) tgt = l->forward(tgt, memory, pos, qpos, mask, rnd);
  return dec_norm_.forward(tgt);
}

void xavier_uniform_all(nn::Module& m, Rng& rng) {
  for (auto& [name, p] : m.named_parameters()) {
    const Shape& s = p.shape();
    if (s.dim() < 2) continue;
    int64_t rf = s.prod(2, s.dim());
    double bound = std::sqrt(6.0 / double(s[1] * rf + s[0] * rf));
    p.mutable_value() = nn::uniform_tensor(s, bound, rng);
  }
}

}  // namespace dq::policy
