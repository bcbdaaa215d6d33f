// dq/policy: differentiable ops the policy adds on top of the engine (forward and backward
// side by side in internal/, each with a finite-difference test in tests/policy/).
// The sparse-tensor ops (sparse_conv, sparse_sum_pool, sparse_batch_norm) are in sparse.h.
#pragma once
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
