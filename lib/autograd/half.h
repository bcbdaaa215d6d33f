// dq/autograd: inference-only kernels with half-precision weights.
//
// Batch-1 UNet inference streams every weight once per denoising step and is bound by memory
// bandwidth; storing the weights as IEEE half precision halves those bytes. These are the
// forward of conv1d and linear (same semantics as ops.h's) with such weights: no autograd node
// (call them under NoGrad), products accumulated in float. lib/policy uses them after
// Policy::prepare_inference(); the autograd ops stay the path for training and for builds
// without the instructions (half_supported()).
#pragma once
#include <cstdint>
#include <vector>

#include "tensor/tensor.h"

namespace dq::ag {

struct HalfMatrix {
  // rows x cols in 16-row panels, k-major inside a panel: element (r, k) at
  // [(r / 16) · 16 · cols + 16 · k + r % 16]; rows padded to a multiple of 16 with zeros.
  std::vector<uint16_t> data;
  int64_t rows = 0, cols = 0;
};
// True when the build has the F16C conversions and the AVX2+FMA or AVX-512 arithmetic the
// kernels use.
bool half_supported();
// The kernels pay off for few output columns (batch-1 inference); above this many, the float
// ops are used.
inline constexpr int64_t kHalfMaxColumns = 48;
// w viewed as [size(0), numel / size(0)].
HalfMatrix to_half(const Tensor& w);
// As conv1d (x [N, Cin, L], weight [Cout, Cin, K] stored as [Cout, Cin·K]); bias may be null.
Tensor conv1d_half(const Tensor& x, const HalfMatrix& w, int64_t kernel, const Tensor* bias, int stride, int padding);
// As linear (x [..., in], weight [out, in]); bias may be null.
Tensor linear_half(const Tensor& x, const HalfMatrix& w, const Tensor* bias);

}  // namespace dq::ag
