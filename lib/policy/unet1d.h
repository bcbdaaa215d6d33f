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
#include "autograd/half.h"

namespace dq::policy {

using ag::Var;

struct UnetConfig {
  std::vector<int> down_dims = {256, 512};
  int kernel_size = 5;
  int n_groups = 8;
  int step_embed_dim = 256;
};

// Half-precision copies of weights for inference, keyed by the weight's graph node.
using HalfCache = std::map<const void*, ag::HalfMatrix>;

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
  Var forward(const Var& x, const Var& cond) const { return forward_film(x, film(cond)); }
  // The FiLM term, scale ⊕ bias [B, 2·out], of a condition [B, cond_dim].
  Var film(const Var& cond) const;
  // The block with its FiLM term given.
  Var forward_film(const Var& x, const Var& e) const;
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

  // Sampling many diffusion steps with one condition. FiLM is linear after its Mish:
  // W · mish(step ⊕ obs) + b = W_step · mish(step) + (W_obs · mish(obs) + b), so after
  // prepare_inference() the observation's part is computed once per sampling (begin_sampling)
  // and each step value's part once (cached), leaving only the convolutions per step.
  // Without prepare_inference() forward(sample, t, s) is the plain forward.
  struct Sampling {
    Var cond;                      // [B, global_cond_dim]
    std::vector<Tensor> obs_film;  // per residual block, [B, 2·out] (after prepare_inference)
  };
  Sampling begin_sampling(const Var& global_cond) const;
  // Every row at diffusion step t.
  Var forward(const Var& sample, int t, const Sampling& s) const;

  // Inference: the FiLM split above, and half-precision copies of every conv / linear weight
  // (when the build supports them), used when gradient recording is off and a product has few
  // columns (batch-1 sampling). Weights changed after prepare_inference() are not seen until
  // it is called again; clear_inference() drops the copies. Not for concurrent use.
  void prepare_inference();
  void clear_inference();
  bool prepared() const { return prepared_; }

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
  std::vector<ConditionalResidualBlock1D*> blocks_;  // in the order forward uses them
  HalfCache half_;
  // Per residual block: its FiLM weight split into the step and observation columns.
  struct FilmSplit {
    Tensor w_step, w_obs;
    ag::HalfMatrix h_step, h_obs;
  };
  std::vector<FilmSplit> film_split_;
  mutable std::map<int, std::vector<Tensor>> step_film_;  // t -> per block [1, 2·out]
  bool prepared_ = false;
  void set_half_pointers(const HalfCache* h);
  Var step_feature(const std::vector<int>& timesteps) const;  // [B, step_embed_dim]
  Var run(const Var& sample, const std::vector<Var>& films) const;
};

}  // namespace dq::policy
