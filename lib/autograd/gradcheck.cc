#include "autograd/gradcheck.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <fmt/format.h>

#include "autograd/ops.h"
#include "core/rng.h"

namespace dq::ag {

namespace {
std::set<std::string>& checked_ops() {
  static std::set<std::string> s;
  return s;
}

// The op names of the graph below `root` (before backward releases it).
void graph_ops(const NodeT<double>* root, std::set<std::string>* out) {
  std::vector<const NodeT<double>*> todo = {root}, seen;
  while (!todo.empty()) {
    const NodeT<double>* n = todo.back();
    todo.pop_back();
    if (!n || std::find(seen.begin(), seen.end(), n) != seen.end()) continue;
    seen.push_back(n);
    if (n->num_inputs > 0) out->insert(n->op);
    for (int i = 0; i < n->num_inputs; ++i) todo.push_back(n->input(i));
  }
}
}  // namespace

const std::set<std::string>& grad_checked_ops() { return checked_ops(); }

GradCheckResult grad_check(const std::function<VarD(const std::vector<VarD>&)>& f, const std::vector<TensorD>& inputs,
                           double eps, double tol, uint64_t seed, const std::vector<int>& constant) {
  auto is_const = [&](int i) { return std::find(constant.begin(), constant.end(), i) != constant.end(); };
  std::vector<TensorD> x;
  for (auto& t : inputs) x.push_back(t.clone());
  // Projection tensor R, shaped after one forward pass.
  TensorD R;
  {
    NoGrad ng;
    std::vector<VarD> v;
    for (auto& t : x) v.emplace_back(t, false);
    TensorD out = f(v).value();
    Rng rng(seed);
    R = TensorD(out.shape());
    for (int64_t i = 0; i < R.numel(); ++i) R[i] = rng.uniform(-1.0, 1.0);
  }
  auto loss_value = [&]() {
    NoGrad ng;
    std::vector<VarD> v;
    for (auto& t : x) v.emplace_back(t, false);
    TensorD out = f(v).value();
    double s = 0;
    for (int64_t i = 0; i < out.numel(); ++i) s += out[i] * R[i];
    return s;
  };
  // Analytic.
  std::vector<VarD> v;
  for (size_t i = 0; i < x.size(); ++i) v.emplace_back(x[i].clone(), !is_const(static_cast<int>(i)));
  VarD out = f(v);
  GradCheckResult res;
  if (!out.requires_grad()) {
    res.ok = false;
    res.worst = "output does not require grad";
    return res;
  }
  std::set<std::string> ops;
  graph_ops(out.node(), &ops);
  out.backward(R);
  for (size_t i = 0; i < x.size(); ++i) {
    if (is_const(static_cast<int>(i))) continue;
    for (int64_t j = 0; j < x[i].numel(); ++j) {
      double orig = x[i][j];
      x[i][j] = orig + eps;
      double lp = loss_value();
      x[i][j] = orig - eps;
      double lm = loss_value();
      x[i][j] = orig;
      double num = (lp - lm) / (2 * eps);
      double ana = v[i].has_grad() ? v[i].grad()[j] : 0.0;
      double err = std::abs(ana - num) / std::max(1.0, std::abs(num));
      ++res.checked;
      if (err > res.max_error || std::isnan(err)) {
        res.max_error = std::isnan(err) ? INFINITY : err;
        res.worst = fmt::format("input {} element {}: analytic {:.9g} numeric {:.9g}", i, j, ana, num);
      }
    }
  }
  res.ok = res.max_error <= tol;
  if (res.ok && res.checked > 0) checked_ops().insert(ops.begin(), ops.end());
  return res;
}

}  // namespace dq::ag
