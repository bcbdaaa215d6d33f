#include "policy/encoder.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::policy {

namespace {
// BatchNorm (+ ReLU) over the sites with the module's parameters and running statistics.
Var bn(nn::BatchNorm& m, const Var& x, bool relu) {
  return sparse_batch_norm(x, m.weight, m.bias, m.running_mean, m.running_var, m.training(), m.momentum, m.eps, relu);
}
}  // namespace

SparseConv3d::SparseConv3d(int64_t in, int64_t out, int k, int s, Rng& rng, bool with_bias) : kernel(k), stride(s) {
  if (k < 1 || k > 3 || (s != 1 && s != 2) || (s == 1 && k == 2))
    throw Error(fmt::format("SparseConv3d: unsupported kernel {} stride {}", k, s));
  int64_t vol = int64_t(k) * k * k;
  double bound = 1.0 / std::sqrt(double(in * vol));
  weight = register_parameter("kernel", nn::uniform_tensor({vol, in, out}, bound, rng));
  if (with_bias) bias = register_parameter("bias", nn::uniform_tensor({out}, bound, rng));
}

SparseTensor SparseConv3d::forward(const SparseTensor& x, SparseContext& ctx) const {
  CoordSetPtr out_c = stride == 2 ? ctx.downsample(x.coords) : x.coords;
  Var y;
  if (kernel == 1 && stride == 1) {
    y = ag::matmul(x.feats, ag::reshape(weight, Shape{weight.size(1), weight.size(2)}));
  } else {
    y = sparse_conv(x.feats, weight, ctx.kernel_map(x.coords, out_c, kernel));
  }
  if (bias.defined()) y = ag::add(y, bias);
  return {out_c, y};
}

SparseBasicBlock::SparseBasicBlock(int64_t in, int64_t planes, int stride, double m, Rng& rng)
    : conv1(in, planes, 3, stride, rng), conv2(planes, planes, 3, 1, rng), norm1(planes, m), norm2(planes, m) {
  register_module("conv1", &conv1);
  register_module("norm1", &norm1);
  register_module("conv2", &conv2);
  register_module("norm2", &norm2);
  if (stride != 1 || in != planes) {
    down_conv = std::make_unique<SparseConv3d>(in, planes, 1, stride, rng);
    down_norm = std::make_unique<nn::BatchNorm>(planes, m);
    register_module("downsample.0", down_conv.get());
    register_module("downsample.1", down_norm.get());
  }
}

SparseTensor SparseBasicBlock::forward(const SparseTensor& x, SparseContext& ctx) {
  SparseTensor h = conv1.forward(x, ctx);
  h.feats = bn(norm1, h.feats, true);
  h = conv2.forward(h, ctx);
  h.feats = bn(norm2, h.feats, false);
  Var res = x.feats;
  if (down_conv) {
    SparseTensor d = down_conv->forward(x, ctx);
    if (d.coords != h.coords) throw Error("SparseBasicBlock: downsample branch produced different sites");
    res = bn(*down_norm, d.feats, false);
  }
  h.feats = ag::relu(ag::add(h.feats, res));
  return h;
}

SparseResNet::SparseResNet(const EncoderConfig& c, Rng& rng)
    : conv1_(c.in_channels, c.init_dim, c.conv1_kernel, 1, rng),
      bn1_(c.init_dim, c.stem_bn_momentum),
      final_(c.planes.empty() ? c.init_dim : c.planes.back(), c.out_channels, 1, 1, rng, true) {
  if (c.conv1_kernel != 1 && c.conv1_kernel != 3)
    throw Error(fmt::format("SparseResNet: conv1 kernel must be 1 or 3, got {}", c.conv1_kernel));
  register_module("conv1", &conv1_);
  register_module("bn1", &bn1_);
  int64_t inplanes = c.init_dim;
  for (size_t i = 0; i < c.planes.size(); ++i) {
    blocks_.push_back(std::make_unique<SparseBasicBlock>(inplanes, c.planes[i], 2, c.block_bn_momentum, rng));
    register_module(fmt::format("layer{}.0", i + 1), blocks_.back().get());
    inplanes = c.planes[i];
  }
  register_module("final", &final_);
}

SparseTensor SparseResNet::forward(const SparseTensor& x, SparseContext& ctx) {
  SparseTensor h = conv1_.forward(x, ctx);
  h.feats = bn(bn1_, h.feats, true);
  CoordSetPtr pooled = ctx.downsample(h.coords);
  h = {pooled, sparse_sum_pool(h.feats, ctx.kernel_map(h.coords, pooled, 2))};
  for (auto& b : blocks_) h = b->forward(h, ctx);
  return final_.forward(h, ctx);
}

SparsePositionalEncoding::SparsePositionalEncoding(int dim, int max_pos, double temperature)
    : dim_(dim), max_pos_(max_pos) {
  if (dim < 6 || max_pos < 1)
    throw Error(fmt::format("SparsePositionalEncoding: need dim >= 6 and max_pos >= 1, got {} and {}", dim, max_pos));
  steps_[0] = steps_[1] = dim / 3;
  steps_[2] = dim - 2 * (dim / 3);
  for (int a = 0; a < 3; ++a) {
    int n = steps_[a];
    table_[a].resize(size_t(max_pos) * n);
    for (int p = 0; p < max_pos; ++p)
      for (int i = 0; i < n; ++i) {
        double v = p / std::pow(temperature, 2.0 * (i / 2) / n);
        table_[a][size_t(p) * n + i] = static_cast<float>(i % 2 == 0 ? std::sin(v) : std::cos(v));
      }
  }
}

void SparsePositionalEncoding::encode(int32_t x, int32_t y, int32_t z, float* out) const {
  int32_t c[3] = {x, y, z};
  for (int a = 0; a < 3; ++a) {
    int p = std::clamp(c[a] + max_pos_ / 2, 0, max_pos_ - 1);
    std::copy_n(table_[a].data() + size_t(p) * steps_[a], steps_[a], out);
    out += steps_[a];
  }
}

SparseEncoder::SparseEncoder(const EncoderConfig& c, Rng& rng)
    : c_(c), net_(c, rng), pos_(c.out_channels, c.pos_max, c.pos_temperature) {
  if (c.max_tokens < 1) throw Error(fmt::format("SparseEncoder: max_tokens must be >= 1, got {}", c.max_tokens));
  register_module("cloud_encoder", &net_);
}

Tokens SparseEncoder::forward(const SparseTensor& input, int64_t B) {
  if (input.coords->stride() != 1) throw Error("SparseEncoder: input must be at tensor stride 1");
  if (input.feats.dim() != 2 || input.feats.size(0) != input.coords->size() || input.feats.size(1) != c_.in_channels)
    throw Error(fmt::format("SparseEncoder: features {} for {} sites and {} input channels", input.feats.shape().str(),
                            input.coords->size(), c_.in_channels));
  std::vector<int64_t> in_counts = input.coords->batch_counts();
  in_counts.resize(std::max<size_t>(in_counts.size(), B), 0);
  if (static_cast<int64_t>(in_counts.size()) > B)
    throw Error(fmt::format("SparseEncoder: batch index {} for a batch of {}", in_counts.size() - 1, B));
  for (int64_t b = 0; b < B; ++b)
    if (in_counts[b] == 0) throw Error(fmt::format("SparseEncoder: cloud {} of the batch is empty", b));
  SparseContext ctx;
  SparseTensor out = net_.forward(input, ctx);
  const CoordSet& cs = *out.coords;
  const int64_t D = c_.out_channels;
  // Sites come sorted by (batch, x, y, z) from the strided layers.
  Tokens t;
  t.sites = cs.batch_counts();
  t.sites.resize(B, 0);
  std::vector<int64_t> first(B + 1, 0);
  for (int64_t b = 0; b < B; ++b) first[b + 1] = first[b] + t.sites[b];
  int64_t L = 0;
  t.counts.resize(B);
  for (int64_t b = 0; b < B; ++b) L = std::max(L, t.counts[b] = std::min<int64_t>(t.sites[b], c_.max_tokens));
  IndexTensor rows(Shape{std::accumulate(t.counts.begin(), t.counts.end(), int64_t(0))});
  IndexTensor slots(rows.shape());
  t.pos = Tensor::zeros(Shape{B, L, D});
  t.mask = MaskTensor::full(Shape{B, L}, 1);
  int64_t j = 0;
  for (int64_t b = 0; b < B; ++b) {
    int64_t n = t.sites[b], m = t.counts[b];
    for (int64_t i = 0; i < m; ++i, ++j) {
      int64_t r = first[b] + (n > m ? i * n / m : i);
      rows[j] = r;
      slots[j] = b * L + i;
      const int32_t* p = cs.coord(r);
      pos_.encode(p[1], p[2], p[3], t.pos.data() + (b * L + i) * D);
      t.mask[b * L + i] = 0;
    }
  }
  Var sel = ag::gather(out.feats, 0, rows);
  t.feats = ag::reshape(ag::scatter_add(sel, 0, slots, B * L), Shape{B, L, D});
  return t;
}

}  // namespace dq::policy
