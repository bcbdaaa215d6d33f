// dq/autograd: differentiable ops. Each op is defined once for float and double (the
// double instantiation is what the finite-difference gradient tests run on).
//
// Conventions follow PyTorch where it has one: linear weights are [out, in]; conv1d
// input [N, C, L] and weight [Cout, Cin, K]; conv_transpose1d weight [Cin, Cout, K];
// attention tensors [B, H, L, d] with a key-padding mask [B, Lk] (1 = padding, ignored).
// Elementwise binary ops broadcast with NumPy rules. Inputs are checked and bad shapes
// throw dq::Error naming the op and the shapes.
//
// Each op has one implementation, which picks its kernel by size: linear and conv1d take
// autograd/gemm.h's packing-free small_gemm for few output columns (batch-1 inference, FiLM
// layers) on AVX-512 builds, where it beats Eigen, and Eigen's GEMM otherwise; mish is one
// vectorised exponential. The kernels differ only in summation order (float rounding).
// Inference with half-precision weights has its forward-only kernels in autograd/half.h.
#pragma once
#include <vector>

#include "autograd/var.h"
#include "core/rng.h"

namespace dq::ag {

// ---- elementwise, with broadcasting --------------------------------------------------
template <class T> VarT<T> add(const VarT<T>& a, const VarT<T>& b);
template <class T> VarT<T> sub(const VarT<T>& a, const VarT<T>& b);
template <class T> VarT<T> mul(const VarT<T>& a, const VarT<T>& b);
template <class T> VarT<T> div(const VarT<T>& a, const VarT<T>& b);
template <class T> VarT<T> add_scalar(const VarT<T>& a, double s);
template <class T> VarT<T> mul_scalar(const VarT<T>& a, double s);
template <class T> VarT<T> neg(const VarT<T>& a);
template <class T> VarT<T> square(const VarT<T>& a);
template <class T> VarT<T> sqrt(const VarT<T>& a);
template <class T> VarT<T> exp(const VarT<T>& a);
template <class T> VarT<T> log(const VarT<T>& a);
template <class T> VarT<T> abs(const VarT<T>& a);

// ---- activations ----------------------------------------------------------------------
template <class T> VarT<T> relu(const VarT<T>& a);
template <class T> VarT<T> gelu(const VarT<T>& a);  // exact (erf) form
template <class T> VarT<T> mish(const VarT<T>& a);
template <class T> VarT<T> silu(const VarT<T>& a);
template <class T> VarT<T> sigmoid(const VarT<T>& a);
template <class T> VarT<T> tanh(const VarT<T>& a);
// Along the last dim.
template <class T> VarT<T> softmax(const VarT<T>& a);
template <class T> VarT<T> log_softmax(const VarT<T>& a);

// ---- losses (mean over elements / rows) -----------------------------------------------
// logits [N, C], target N class indices in [0, C).
template <class T> VarT<T> cross_entropy(const VarT<T>& logits, const IndexTensor& target);
template <class T> VarT<T> mse_loss(const VarT<T>& a, const VarT<T>& b);
template <class T> VarT<T> l1_loss(const VarT<T>& a, const VarT<T>& b);

// ---- linear algebra -------------------------------------------------------------------
// a [..., M, K] @ b [..., K, N]; b may also be [K, N] (shared by every batch).
template <class T> VarT<T> matmul(const VarT<T>& a, const VarT<T>& b);
// x [..., in] W[out, in]^T + b[out]; b may be undefined (no bias).
template <class T> VarT<T> linear(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b);

// ---- normalisation --------------------------------------------------------------------
// Over the last dim; w, b [D] (either may be undefined).
template <class T> VarT<T> layer_norm(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, double eps = 1e-5);
// x [N, C, ...], C divisible by groups; w, b [C].
template <class T>
VarT<T> group_norm(const VarT<T>& x, int groups, const VarT<T>& w, const VarT<T>& b, double eps = 1e-5);
// x [N, C] or [N, C, L]; statistics over N (and L) per channel. training: batch statistics,
// and running_mean/var (biased->unbiased variance) updated with `momentum`
// (PyTorch's convention: new = (1 - momentum) * old + momentum * batch). eval: running stats.
template <class T>
VarT<T> batch_norm(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, TensorT<T>& running_mean,
                   TensorT<T>& running_var, bool training, double momentum = 0.1, double eps = 1e-5);

// Inverted dropout: zeroes with probability p and scales the rest by 1/(1-p) when training.
template <class T> VarT<T> dropout(const VarT<T>& x, double p, Rng& rng, bool training);

// weight [V, D], indices of any shape S -> [S..., D].
template <class T> VarT<T> embedding(const VarT<T>& weight, const IndexTensor& indices);

// ---- shape ----------------------------------------------------------------------------
template <class T> VarT<T> reshape(const VarT<T>& x, const Shape& shape);
template <class T> VarT<T> concat(const std::vector<VarT<T>>& xs, int axis);
// Elements [start, end) along axis (negative values count from the end).
template <class T> VarT<T> slice(const VarT<T>& x, int axis, int64_t start, int64_t end);
template <class T> VarT<T> transpose(const VarT<T>& x, int a0, int a1);
template <class T> VarT<T> permute(const VarT<T>& x, const std::vector<int>& perm);
// Index-select along axis: out[..., i, ...] = x[..., index[i], ...].
template <class T> VarT<T> gather(const VarT<T>& x, int axis, const IndexTensor& index);
// The adjoint of gather: out (size dim_size along axis) zero, then out[.., index[i], ..] += src[.., i, ..].
template <class T> VarT<T> scatter_add(const VarT<T>& src, int axis, const IndexTensor& index, int64_t dim_size);

// ---- convolution ----------------------------------------------------------------------
template <class T>
VarT<T> conv1d(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, int stride = 1, int padding = 0);
// Lout = (L - 1) * stride - 2 * padding + K + output_padding.
template <class T>
VarT<T> conv_transpose1d(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, int stride = 1, int padding = 0,
                         int output_padding = 0);

// ---- attention ------------------------------------------------------------------------
// softmax(q k^T / sqrt(d) + mask) v; q [B, H, Lq, d], k [B, H, Lk, d], v [B, H, Lk, dv].
// key_padding_mask: empty, or [B, Lk] with 1 where the key is padding. A query whose keys
// are all padding gets a zero output.
template <class T>
VarT<T> attention(const VarT<T>& q, const VarT<T>& k, const VarT<T>& v, const MaskTensor& key_padding_mask = {});

// ---- gradient routing -----------------------------------------------------------------
template <class T> VarT<T> stop_gradient(const VarT<T>& x);
// Value of q, gradient passed to x unchanged (x + sg[q - x]).
template <class T> VarT<T> straight_through(const VarT<T>& x, const VarT<T>& q);

// ---- reductions -----------------------------------------------------------------------
template <class T> VarT<T> sum(const VarT<T>& x);
template <class T> VarT<T> sum(const VarT<T>& x, int axis, bool keepdim = false);
template <class T> VarT<T> mean(const VarT<T>& x);
template <class T> VarT<T> mean(const VarT<T>& x, int axis, bool keepdim = false);
// Gradient goes to the first maximum.
template <class T> VarT<T> max(const VarT<T>& x);
template <class T> VarT<T> max(const VarT<T>& x, int axis, bool keepdim = false);

// ---- operators ------------------------------------------------------------------------
template <class T> VarT<T> operator+(const VarT<T>& a, const VarT<T>& b) { return add(a, b); }
template <class T> VarT<T> operator-(const VarT<T>& a, const VarT<T>& b) { return sub(a, b); }
template <class T> VarT<T> operator*(const VarT<T>& a, const VarT<T>& b) { return mul(a, b); }
template <class T> VarT<T> operator/(const VarT<T>& a, const VarT<T>& b) { return div(a, b); }
template <class T> VarT<T> operator-(const VarT<T>& a) { return neg(a); }
template <class T> VarT<T> operator+(const VarT<T>& a, double s) { return add_scalar(a, s); }
template <class T> VarT<T> operator-(const VarT<T>& a, double s) { return add_scalar(a, -s); }
template <class T> VarT<T> operator*(const VarT<T>& a, double s) { return mul_scalar(a, s); }
template <class T> VarT<T> operator*(double s, const VarT<T>& a) { return mul_scalar(a, s); }

}  // namespace dq::ag
