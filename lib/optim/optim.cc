#include "optim/optim.h"

#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "core/error.h"
#include "core/parallel.h"

namespace dq::optim {

Optimizer::Optimizer(std::vector<Var> params, double lr) : params_(std::move(params)), lr_(lr) {
  for (size_t i = 0; i < params_.size(); ++i)
    if (!params_[i].defined() || !params_[i].requires_grad())
      throw Error(fmt::format("optimizer: parameter {} does not require grad", i));
  if (!(lr >= 0)) throw Error(fmt::format("optimizer: learning rate {} must be >= 0", lr));
}

void Optimizer::zero_grad() {
  for (auto& p : params_) p.zero_grad();
}

SGD::SGD(std::vector<Var> params, double lr, double momentum, double wd, bool nesterov)
    : Optimizer(std::move(params), lr), momentum_(momentum), wd_(wd), nesterov_(nesterov) {
  buf_.resize(params_.size());
}

void SGD::step() {
  ++t_;
  float lr = static_cast<float>(lr_), mu = static_cast<float>(momentum_), wd = static_cast<float>(wd_);
  for (size_t i = 0; i < params_.size(); ++i) {
    Var& p = params_[i];
    if (!p.has_grad()) continue;
    auto w = p.mutable_value().arr();
    Eigen::ArrayXf g = p.grad().arr();
    if (wd != 0) g += wd * w;
    if (mu != 0) {
      if (!buf_[i].defined()) {
        buf_[i] = Tensor(p.shape());
        buf_[i].arr() = g;
      } else {
        buf_[i].arr() = mu * buf_[i].arr() + g;
      }
      if (nesterov_) g += mu * buf_[i].arr();
      else g = buf_[i].arr();
    }
    w -= lr * g;
  }
}

Adam::Adam(std::vector<Var> params, double lr, double b1, double b2, double eps, double wd, bool decoupled)
    : Optimizer(std::move(params), lr), b1_(b1), b2_(b2), eps_(eps), wd_(wd), decoupled_(decoupled) {
  if (b1 < 0 || b1 >= 1 || b2 < 0 || b2 >= 1) throw Error(fmt::format("Adam: betas ({}, {}) not in [0, 1)", b1, b2));
  for (auto& p : params_) {
    m_.push_back(Tensor::zeros(p.shape()));
    v_.push_back(Tensor::zeros(p.shape()));
  }
}

void Adam::step() {
  ++t_;
  double bc1 = 1 - std::pow(b1_, static_cast<double>(t_)), bc2 = 1 - std::pow(b2_, static_cast<double>(t_));
  float step = static_cast<float>(lr_ / bc1), isq = static_cast<float>(1.0 / std::sqrt(bc2));
  float b1 = static_cast<float>(b1_), b2 = static_cast<float>(b2_), eps = static_cast<float>(eps_);
  float wd = static_cast<float>(wd_), lr = static_cast<float>(lr_);
  for (size_t i = 0; i < params_.size(); ++i) {
    Var& p = params_[i];
    if (!p.has_grad()) continue;
    float* w = p.mutable_value().data();
    const float* g = p.grad().data();
    float* m = m_[i].data();
    float* v = v_[i].data();
    const int64_t n = p.numel();
    const bool decay = decoupled_ && wd != 0, l2 = !decoupled_ && wd != 0;
    // Element-wise, so any split between threads gives the same result.
    parallel_for(n, 1 << 15, [=](int64_t j0, int64_t j1) {
      float* __restrict W = w + j0;
      const float* __restrict G = g + j0;
      float* __restrict M = m + j0;
      float* __restrict V = v + j0;
      const float keep = decay ? 1 - lr * wd : 1.0f, l2wd = l2 ? wd : 0.0f;
      for (int64_t j = 0; j < j1 - j0; ++j) {
        W[j] *= keep;
        float gj = G[j] + l2wd * W[j];
        M[j] = b1 * M[j] + (1 - b1) * gj;
        V[j] = b2 * V[j] + (1 - b2) * gj * gj;
        W[j] -= step * M[j] / (std::sqrt(V[j]) * isq + eps);
      }
    });
  }
}

std::map<std::string, Tensor> Adam::state() const {
  std::map<std::string, Tensor> s;
  for (size_t i = 0; i < m_.size(); ++i) {
    s["m." + std::to_string(i)] = m_[i].clone();
    s["v." + std::to_string(i)] = v_[i].clone();
  }
  return s;
}

void Adam::load_state(const std::map<std::string, Tensor>& s, int64_t steps) {
  for (size_t i = 0; i < m_.size(); ++i) {
    for (auto* pair : {&m_, &v_}) {
      std::string key = (pair == &m_ ? "m." : "v.") + std::to_string(i);
      auto it = s.find(key);
      if (it == s.end()) throw Error(fmt::format("Adam state: missing '{}'", key));
      check_same_shape(it->second.shape(), (*pair)[i].shape(), "Adam state");
      (*pair)[i] = it->second.clone();
    }
  }
  t_ = steps;
}

double clip_grad_norm(const std::vector<Var>& params, double max_norm) {
  double ss = 0;
  for (auto& p : params)
    if (p.has_grad()) ss += p.grad().arr().template cast<double>().square().sum();
  double norm = std::sqrt(ss);
  if (norm > max_norm && norm > 0) {
    float s = static_cast<float>(max_norm / (norm + 1e-6));
    for (auto p : params)
      if (p.has_grad()) p.mutable_grad().arr() *= s;
  }
  return norm;
}

double LrSchedule::at(int64_t step) const {
  if (warmup_steps > 0 && step < warmup_steps) return base_lr * static_cast<double>(step + 1) / warmup_steps;
  if (kind == Kind::kConstant) return base_lr;
  int64_t span = std::max<int64_t>(1, total_steps - warmup_steps);
  double progress = std::min(1.0, static_cast<double>(step - warmup_steps) / span);
  return min_lr + 0.5 * (base_lr - min_lr) * (1 + std::cos(std::numbers::pi * progress));
}

LrSchedule LrSchedule::constant(double lr, int64_t warmup) {
  LrSchedule s;
  s.kind = Kind::kConstant;
  s.base_lr = lr;
  s.warmup_steps = warmup;
  return s;
}

LrSchedule LrSchedule::cosine(double lr, int64_t warmup, int64_t total, double min_lr) {
  LrSchedule s;
  s.kind = Kind::kCosine;
  s.base_lr = lr;
  s.warmup_steps = warmup;
  s.total_steps = total;
  s.min_lr = min_lr;
  return s;
}

Ema::Ema(const std::vector<Var>& params, double decay) : params_(params), decay_(decay) {
  for (auto& p : params_) shadow_.push_back(p.value().clone());
}

double Ema::current_decay() const {
  return std::min(decay_, (1.0 + static_cast<double>(t_)) / (10.0 + static_cast<double>(t_)));
}

void Ema::update() {
  float d = static_cast<float>(current_decay());
  ++t_;
  // Element-wise, so any split between threads gives the same result (it was one serial pass
  // over every weight at the end of each step).
  for (size_t i = 0; i < params_.size(); ++i) {
    float* s = shadow_[i].data();
    const float* w = params_[i].value().data();
    parallel_for(shadow_[i].numel(), 1 << 15, [=](int64_t j0, int64_t j1) {
      for (int64_t j = j0; j < j1; ++j) s[j] = d * s[j] + (1 - d) * w[j];
    });
  }
}

void Ema::load_state(const std::vector<Tensor>& shadow, int64_t updates) {
  if (shadow.size() != shadow_.size())
    throw Error(fmt::format("Ema: {} averaged tensors given, {} parameters", shadow.size(), shadow_.size()));
  for (size_t i = 0; i < shadow.size(); ++i) {
    check_same_shape(shadow[i].shape(), shadow_[i].shape(), "Ema::load_state");
    shadow_[i] = shadow[i].clone();
  }
  t_ = updates;
}

void Ema::copy_to(const std::vector<Var>& params) const {
  if (params.size() != shadow_.size())
    throw Error(fmt::format("Ema: {} parameters given, {} averaged", params.size(), shadow_.size()));
  for (size_t i = 0; i < params.size(); ++i) {
    check_same_shape(params[i].shape(), shadow_[i].shape(), "Ema::copy_to");
    Var p = params[i];
    std::copy(shadow_[i].data(), shadow_[i].data() + shadow_[i].numel(), p.mutable_value().data());
  }
}

}  // namespace dq::optim
