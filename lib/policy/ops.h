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
