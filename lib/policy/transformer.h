// dq/policy: the DETR transformer RISE puts between the sparse encoder and the action head.
//
// Post-norm layers (DETR's normalize_before = false), ReLU FFN, dropout after attention and
// in the FFN; positional encodings are added to queries and keys (not values) of every
// attention. Encoder layers use self-attention over the tokens with the key-padding mask;
// decoder layers take a target that starts at zero with the learned query embedding as its
// positional part, do self-attention, cross-attention to the encoder memory (same mask) and
// an FFN; a final LayerNorm follows the decoder. All weight matrices get xavier_uniform as in
// DETR's _reset_parameters. Attention-weight dropout is not applied (the engine's attention
// op has none); dropout on the attention outputs is, drawn per sample from SampleStreams
// (policy/sample_streams.h) in training mode; without streams no dropout is applied.
#pragma once
#include <memory>
#include <vector>

#include "nn/layers.h"
#include "policy/sample_streams.h"

namespace dq::policy {

using ag::Var;

struct TransformerConfig {
  int d_model = 512;
  int heads = 8;
  int encoder_layers = 4;
  int decoder_layers = 1;
  int dim_feedforward = 2048;
  double dropout = 0.1;
};

class TransformerEncoderLayer : public nn::Module {
 public:
  TransformerEncoderLayer(const TransformerConfig& c, Rng& rng);
  Var forward(const Var& src, const Var& pos, const MaskTensor& mask, SampleStreams* rnd) const;
  nn::MultiheadAttention self_attn;
  nn::Linear linear1, linear2;
  nn::LayerNorm norm1, norm2;
  double dropout;
};

class TransformerDecoderLayer : public nn::Module {
 public:
  TransformerDecoderLayer(const TransformerConfig& c, Rng& rng);
  Var forward(const Var& tgt, const Var& memory, const Var& pos, const Var& query_pos, const MaskTensor& mask,
              SampleStreams* rnd) const;
  nn::MultiheadAttention self_attn, multihead_attn;
  nn::Linear linear1, linear2;
  nn::LayerNorm norm1, norm2, norm3;
  double dropout;
};

class Transformer : public nn::Module {
 public:
  Transformer(const TransformerConfig& c, Rng& rng);
  // src, pos [B, L, D], mask [B, L] (1 = padding), query_embed [Q, D] -> decoder output [B, Q, D].
  // rnd: per-sample dropout streams in training mode (nullptr: no dropout).
  Var forward(const Var& src, const Var& pos, const MaskTensor& mask, const Var& query_embed,
              SampleStreams* rnd = nullptr) const;
  const TransformerConfig& config() const { return c_; }

 private:
  TransformerConfig c_;
  std::vector<std::unique_ptr<TransformerEncoderLayer>> enc_;
  std::vector<std::unique_ptr<TransformerDecoderLayer>> dec_;
  nn::LayerNorm dec_norm_;
};

// Overwrites every parameter of m with two or more dims by xavier_uniform
// (bound sqrt(6 / (fan_in + fan_out)), fan_in = size(1)·receptive, fan_out = size(0)·receptive).
void xavier_uniform_all(nn::Module& m, Rng& rng);

}  // namespace dq::policy
