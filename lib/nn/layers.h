// dq/nn: the standard layers. Initialisation follows PyTorch's defaults.
#pragma once
#include <string>
#include <vector>

#include "nn/module.h"

namespace dq::nn {

// y = x W^T + b; weight [out, in], bias [out]; init U(-1/sqrt(in), 1/sqrt(in)).
class Linear : public Module {
 public:
  Linear(int64_t in, int64_t out, Rng& rng, bool bias = true);
  Var forward(const Var& x) const { return ag::linear(x, weight, bias); }
  Var weight, bias;  // bias undefined without bias
  int64_t in_features, out_features;
};

enum class Activation { kRelu, kGelu, kMish, kSilu, kTanh, kSigmoid, kNone };
Var activate(const Var& x, Activation a);
// "relu", "gelu", "mish", "silu", "tanh", "sigmoid", "none"; throws dq::UsageError otherwise.
Activation parse_activation(const std::string& name);
const char* activation_name(Activation a);

// Linear layers dims[0] -> dims[1] -> ... with `act` between them (not after the last).
// Parameters "layers.<i>.weight/bias".
class MLP : public Module {
 public:
  MLP(const std::vector<int64_t>& dims, Activation act, Rng& rng);
  Var forward(const Var& x) const;
  const std::vector<std::unique_ptr<Linear>>& layers() const { return layers_; }

 private:
  std::vector<std::unique_ptr<Linear>> layers_;
  Activation act_;
};

class LayerNorm : public Module {
 public:
  explicit LayerNorm(int64_t dim, double eps = 1e-5);
  Var forward(const Var& x) const { return ag::layer_norm(x, weight, bias, eps); }
  Var weight, bias;
  double eps;
};

class GroupNorm : public Module {
 public:
  GroupNorm(int groups, int64_t channels, double eps = 1e-5);
  Var forward(const Var& x) const { return ag::group_norm(x, groups, weight, bias, eps); }
  Var weight, bias;
  int groups;
  double eps;
};

// Buffers "running_mean", "running_var"; training() selects batch or running statistics.
class BatchNorm : public Module {
 public:
  explicit BatchNorm(int64_t channels, double momentum = 0.1, double eps = 1e-5);
  Var forward(const Var& x) {
    return ag::batch_norm(x, weight, bias, running_mean, running_var, training(), momentum, eps);
  }
  Var weight, bias;
  Tensor running_mean, running_var;
  double momentum, eps;
};

// weight [out, in, K]; init U(-1/sqrt(in*K), 1/sqrt(in*K)).
class Conv1d : public Module {
 public:
  Conv1d(int64_t in, int64_t out, int kernel, Rng& rng, int stride = 1, int padding = 0, bool bias = true);
  Var forward(const Var& x) const { return ag::conv1d(x, weight, bias, stride, padding); }
  Var weight, bias;
  int stride, padding;
};

// Batch-first multi-head attention with PyTorch's parameter layout: in_proj_weight [3E, E],
// in_proj_bias [3E], out_proj.weight [E, E], out_proj.bias [E].
class MultiheadAttention : public Module {
 public:
  MultiheadAttention(int64_t embed_dim, int heads, Rng& rng);
  // query [B, Lq, E], key/value [B, Lk, E], key_padding_mask [B, Lk] (1 = ignore) -> [B, Lq, E].
  Var forward(const Var& query, const Var& key, const Var& value, const MaskTensor& key_padding_mask = {}) const;
  Var in_proj_weight, in_proj_bias;
  Linear out_proj;
  int64_t embed_dim;
  int heads;
};

}  // namespace dq::nn
