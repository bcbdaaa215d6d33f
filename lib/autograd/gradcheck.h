// dq/autograd: finite-difference gradient checking (in double precision).
#pragma once
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "autograd/var.h"

namespace dq::ag {

struct GradCheckResult {
  bool ok = true;
  double max_error = 0;  // max over elements of |analytic - numeric| / max(1, |numeric|)
  std::string worst;     // "input 1 element 7: analytic 0.12 numeric 0.13"
  int64_t checked = 0;
};

// Checks d/dinputs of sum(f(inputs) * R), R a fixed random tensor, against central
// differences with step eps. Inputs listed in `constant` are not checked (no grad).
GradCheckResult grad_check(const std::function<VarD(const std::vector<VarD>&)>& f, const std::vector<TensorD>& inputs,
                           double eps = 1e-6, double tol = 1e-6, uint64_t seed = 1,
                           const std::vector<int>& constant = {});

// The op names (NodeT::op, autograd/op_list.h) of every graph that passed a grad_check in this
// process: the gradient tests compare it with the op table.
const std::set<std::string>& grad_checked_ops();

}  // namespace dq::ag
