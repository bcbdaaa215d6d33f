// dq/policy: Diffusion Policy's ConditionalUnet1D (real-stanford/diffusion_policy,
// diffusion_policy/model/diffusion/conditional_unet1d.py), the RISE action head.
//
// The noisy action chunk [B, T, A] is treated as A channels over T steps. The global
// condition is the diffusion-step embedding (sinusoidal, step_embed_dim, → Linear(×4) → Mish →
// Linear) concatenated with the observation feature. Every ConditionalResidualBlock1D is
// Conv1dBlock → FiLM (Mish → Linear(cond → 2·out); out = scale · h + bias) → Conv1dBlock, plus
// a 1×1 conv residual when the widths differ. Conv1dBlock = Conv1d(kernel, same padding) →
// GroupNorm(groups) → Mish. Down path: per level two residual blocks, then Conv1d(3, stride 2,
// pad 1) except at the last level; two mid blocks; up path: concatenate the skip, two residual
// blocks, ConvTranspose1d(4, stride 2, pad 1) except at the last level; final Conv1dBlock and a
// 1×1 conv back to A channels. T must be divisible by 2^(levels - 1).
#pragma once
#include <map>
#include <memory>
#include <vector>

#include "nn/layers.h"
#include "policy/ops.h"

namespace dq::policy {

using ag::Var;

struct UnetConfig {
  std::vector<int> down_dims = {256, 512};
  int kernel_size = 5;
  int n_groups = 8;
  int step_embed_dim = 256;
};

// Half-precision copies of weights for inference, keyed by the weight's graph node.
using HalfCache = std::map<const void*, HalfMatrix>;

// PyTorch ConvTranspose1d: weight [in, out, K], init U(±1/sqrt(out·K)).
class ConvTranspose1d : public nn::Module {
 public:
  ConvTranspose1d(int64_t in, int64_t out, int kernel, int stride, int padding, Rng& rng);
  Var forward(const Var& x) const { return ag::conv_transpose1d(x, weight, bias, stride, padding); }
  Var weight, bias;
  int stride, padding;
};

class Conv1dBlock : public nn::Module {
 public:
  Conv1dBlock(int64_t in, int64_t out, int kernel, int groups, Rng& rng);
  Var forward(const Var& x) const;
  nn::Conv1d conv;
  nn::GroupNorm norm;
  const HalfCache* half = nullptr;
};

class ConditionalResidualBlock1D : public nn::Module {
 public:
  ConditionalResidualBlock1D(int64_t in, int64_t out, int64_t cond_dim, int kernel, int groups, Rng& rng);
  // x [B, in, T], cond [B, cond_dim] -> [B, out, T].
  Var forward(const Var& x, const Var& cond) const;
  Conv1dBlock block0, block1;
  nn::Linear cond_encoder;
  std::unique_ptr<nn::Conv1d> residual_conv;
  int64_t out_channels;
  const HalfCache* half = nullptr;
};

// Sinusoidal embedding of diffusion steps t (one per batch row) -> [B, dim]:
// [sin(t·f_0..f_{h-1}), cos(t·f_0..f_{h-1})], f_i = exp(-ln(10000) · i / (h - 1)), h = dim / 2.
Tensor sinusoidal_step_embedding(const std::vector<int>& t, int dim);

class ConditionalUnet1D : public nn::Module {
 public:
  ConditionalUnet1D(int64_t input_dim, int64_t global_cond_dim, const UnetConfig& c, Rng& rng);
  // sample [B, T, input_dim], timesteps (B), global_cond [B, global_cond_dim] -> [B, T, input_dim].
  Var forward(const Var& sample, const std::vector<int>& timesteps, const Var& global_cond) const;
  int64_t input_dim() const { return input_dim_; }
  // Inference: half-precision copies of every conv / linear weight, used when gradient
  // recording is off and a product has few columns (batch-1 sampling). Weights changed
  // after prepare_half() are not seen until it is called again; clear_half() drops them.
  void prepare_half();
  void clear_half();
  bool has_half() const { return !half_.empty(); }

 private:
  struct Level {
    std::unique_ptr<ConditionalResidualBlock1D> res1, res2;
    std::unique_ptr<nn::Conv1d> down;
    std::unique_ptr<ConvTranspose1d> up;
  };
  UnetConfig c_;
  int64_t input_dim_;
  nn::Linear step_l1_, step_l2_;
  std::vector<Level> down_, up_;
  std::unique_ptr<ConditionalResidualBlock1D> mid1_, mid2_;
  std::unique_ptr<Conv1dBlock> final_block_;
  std::unique_ptr<nn::Conv1d> final_conv_;
  HalfCache half_;
  void set_half_pointers(const HalfCache* h);
};

}  // namespace dq::policy
