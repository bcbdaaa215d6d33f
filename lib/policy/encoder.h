// dq/policy: the sparse point-cloud encoder of RISE — MinkowskiEngine-style ResNet14 over
// voxels, then per-cloud tokens with a sparse sinusoidal positional encoding.
//
// Layout (rise-policy/RISE policy/minkowski/resnet.py, ResNet14): conv1 (kernel
// conv1_kernel, stride 1, no bias) → BN(stem_bn_momentum) → ReLU → sum-pool (kernel 2,
// stride 2) → one BasicBlock per stage, each with stride 2 → final 1×1 conv with bias to
// out_channels. BasicBlock: conv3 (stride s) → BN → ReLU → conv3 (submanifold) → BN, plus a
// downsample branch (1×1 conv stride s, no bias → BN) when the stride or width changes;
// sum, ReLU. As in RISE, only the stem BN uses bn_momentum 0.02; the blocks' BNs keep
// MinkowskiEngine's default 0.1 (block_bn_momentum). Total stride = 2^(1 + stages).
// BatchNorm runs over the active sites (sparse_batch_norm, fused with the following ReLU).
//
// Tokens: the coarsest sites of each cloud, in (x, y, z) lexicographic order. A cloud with
// more than max_tokens sites keeps max_tokens of them, evenly spaced in that order (site
// floor(i · n / max_tokens) for i < max_tokens), so the subset is deterministic and covers the
// whole cloud (RISE keeps the first max_tokens in MinkowskiEngine's internal order).
#pragma once
#include <memory>
#include <vector>

#include "nn/layers.h"
#include "policy/sparse.h"

namespace dq::policy {

using ag::Var;

struct EncoderConfig {
  int in_channels = 6;                        // xyz + rgb
  int init_dim = 64;                          // conv1 width (MinkowskiEngine ResNetBase.INIT_DIM)
  std::vector<int> planes = {64, 128, 256, 512};  // one stride-2 BasicBlock stage per entry
  int out_channels = 512;                     // token width (= transformer d_model)
  int conv1_kernel = 3;
  double stem_bn_momentum = 0.02;
  double block_bn_momentum = 0.1;
  int max_tokens = 100;                       // per cloud
  int pos_max = 800;                          // positional encoding positions per axis
  double pos_temperature = 10000;
};

// A 3D sparse convolution: weight [K, Cin, Cout], init U(±1/sqrt(Cin·K)) as MinkowskiEngine.
// stride 1 = submanifold (kernel 1 or 3); stride 2 = strided (kernel 1, 2 or 3).
class SparseConv3d : public nn::Module {
 public:
  SparseConv3d(int64_t in, int64_t out, int kernel, int stride, Rng& rng, bool bias = false);
  SparseTensor forward(const SparseTensor& x, SparseContext& ctx) const;
  Var weight, bias;
  int kernel, stride;
};

class SparseBasicBlock : public nn::Module {
 public:
  SparseBasicBlock(int64_t in, int64_t planes, int stride, double bn_momentum, Rng& rng);
  SparseTensor forward(const SparseTensor& x, SparseContext& ctx);
  SparseConv3d conv1, conv2;
  nn::BatchNorm norm1, norm2;
  std::unique_ptr<SparseConv3d> down_conv;
  std::unique_ptr<nn::BatchNorm> down_norm;
};

class SparseResNet : public nn::Module {
 public:
  SparseResNet(const EncoderConfig& c, Rng& rng);
  SparseTensor forward(const SparseTensor& x, SparseContext& ctx);
  int total_stride() const { return 1 << (1 + static_cast<int>(blocks_.size())); }

 private:
  SparseConv3d conv1_;
  nn::BatchNorm bn1_;
  std::vector<std::unique_ptr<SparseBasicBlock>> blocks_;
  SparseConv3d final_;
};

// RISE's SparsePositionalEncoding: the d channels are split x: d/3, y: d/3, z: the rest;
// per axis, position p = clamp(coord + pos_max/2, 0, pos_max - 1) (coord in finest-voxel
// units) and channel i holds sin(p / τ^(2⌊i/2⌋/n)) for even i, cos(...) for odd i.
class SparsePositionalEncoding {
 public:
  SparsePositionalEncoding(int dim, int max_pos = 800, double temperature = 10000);
  // Writes the d-dim encoding of (x, y, z) into out[0..d).
  void encode(int32_t x, int32_t y, int32_t z, float* out) const;
  int dim() const { return dim_; }

 private:
  int dim_, max_pos_;
  int steps_[3];
  std::vector<float> table_[3];  // [max_pos, steps]
};

// Padded tokens of a batch: features [B, L, D], positional encodings [B, L, D] (constant),
// key-padding mask [B, L] (1 = padding); L = the largest token count in the batch.
struct Tokens {
  Var feats;
  Tensor pos;
  MaskTensor mask;
  std::vector<int64_t> counts;  // tokens per cloud (after the cap)
  std::vector<int64_t> sites;   // coarsest sites per cloud (before the cap)
};

class SparseEncoder : public nn::Module {
 public:
  SparseEncoder(const EncoderConfig& c, Rng& rng);
  // input: sites (batch, x, y, z) at stride 1 with in_channels features; batch indices
  // 0..batch_size-1, every cloud non-empty.
  Tokens forward(const SparseTensor& input, int64_t batch_size);
  const EncoderConfig& config() const { return c_; }
  const SparseResNet& backbone() const { return net_; }

 private:
  EncoderConfig c_;
  SparseResNet net_;
  SparsePositionalEncoding pos_;
};

}  // namespace dq::policy
