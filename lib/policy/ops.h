// dq/policy: differentiable ops the policy adds on top of the engine (forward and backward
// side by side in internal/, each with a finite-difference test in tests/policy/).
// The sparse-tensor ops (sparse_conv, sparse_sum_pool, sparse_batch_norm) are in sparse.h.
#pragma once
#include <cstdint>
#include <vector>

#include "autograd/var.h"

namespace dq::policy {

// Mish, x · tanh(softplus(x)), computed as x · n / (n + 2) with n = eˣ(eˣ + 2) (one
// exponential, vectorised); same values as ag::mish to float rounding.
template <class T>
ag::VarT<T> fast_mish(const ag::VarT<T>& x);

}  // namespace dq::policy

namespace dq::policy {

// Same semantics as ag::conv1d (x [N, Cin, L], w [Cout, Cin, K], optional bias [Cout]); the
// forward product uses a packing-free kernel when N · Lout is small (batch-1 inference of the
// UNet), otherwise Eigen; backward uses Eigen GEMMs.
template <class T>
ag::VarT<T> conv1d(const ag::VarT<T>& x, const ag::VarT<T>& w, const ag::VarT<T>& b, int stride, int padding);

// Same semantics as ag::linear (x [..., in], w [out, in], optional b [out]); the forward
// product uses the packing-free kernel when there are few rows (FiLM and step-embedding
// layers), otherwise Eigen.
template <class T>
ag::VarT<T> linear(const ag::VarT<T>& x, const ag::VarT<T>& w, const ag::VarT<T>& b);

}  // namespace dq::policy

namespace dq::policy {

// ---- inference-only half-precision weights ------------------------------------------------
// Batch-1 UNet inference streams every weight once per denoising step and is bound by
// memory bandwidth; storing the weights as IEEE half precision halves those bytes. These are
// forward-only kernels (no autograd node; call under ag::NoGrad), used by Policy::predict
// after Policy::prepare_inference(). Products accumulate in float.
struct HalfMatrix {
  // rows x cols in 16-row panels, k-major inside a panel: element (r, k) at
  // [(r / 16) · 16 · cols + 16 · k + r % 16]; rows padded to a multiple of 16 with zeros.
  std::vector<uint16_t> data;
  int64_t rows = 0, cols = 0;
};
// True when the build has the F16C / AVX-512 conversions the kernels use.
bool half_supported();
// w viewed as [size(0), numel / size(0)].
HalfMatrix to_half(const Tensor& w);
// As conv1d (x [N, Cin, L], weight [Cout, Cin, K] stored as [Cout, Cin·K]); bias may be null.
Tensor conv1d_half(const Tensor& x, const HalfMatrix& w, int64_t kernel, const Tensor* bias, int stride, int padding);
// As linear (x [..., in], weight [out, in]); bias may be null.
Tensor linear_half(const Tensor& x, const HalfMatrix& w, const Tensor* bias);

}  // namespace dq::policy
