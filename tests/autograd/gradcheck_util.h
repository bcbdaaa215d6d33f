// Shared helpers for the finite-difference gradient tests.
#pragma once
#include <gtest/gtest.h>

#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "core/error.h"
#include "core/rng.h"

namespace dq::ag::testing {

// Uniform in [lo, hi); values are kept at least `gap` away from zero when gap > 0
// (for ops with a kink at 0: relu, abs, l1).
inline TensorD rand_t(const Shape& s, uint64_t seed, double lo = -1, double hi = 1, double gap = 0) {
  Rng rng(seed);
  TensorD t(s);
  for (int64_t i = 0; i < t.numel(); ++i) {
    double v;
    do v = rng.uniform(lo, hi);
    while (gap > 0 && std::abs(v) < gap);
    t[i] = v;
  }
  return t;
}

#define EXPECT_GRAD_OK(f, inputs, ...)                                                  \
  do {                                                                                  \
    auto _r = ::dq::ag::grad_check(f, inputs, ##__VA_ARGS__);                           \
    EXPECT_TRUE(_r.ok) << "max error " << _r.max_error << " at " << _r.worst;           \
    EXPECT_GT(_r.checked, 0);                                                           \
  } while (0)

}  // namespace dq::ag::testing
