// dq/optim: optimisers, gradient clipping, learning-rate schedules and parameter EMA.
// Updates run on each parameter's buffer in place; parameters without a gradient are
// skipped. Large buffers are updated in parallel chunks (core/parallel.h); every update is
// element-wise, so results do not depend on the thread count.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "autograd/var.h"

namespace dq::optim {

using ag::Var;

class Optimizer {
 public:
  explicit Optimizer(std::vector<Var> params, double lr);
  virtual ~Optimizer() = default;
  virtual void step() = 0;
  void zero_grad();
  void set_lr(double lr) { lr_ = lr; }
  double lr() const { return lr_; }
  int64_t steps() const { return t_; }
  const std::vector<Var>& params() const { return params_; }

 protected:
  std::vector<Var> params_;
  double lr_;
  int64_t t_ = 0;
};

// p -= lr * (g + wd p), with optional (Nesterov) momentum as in torch.optim.SGD.
class SGD : public Optimizer {
 public:
  SGD(std::vector<Var> params, double lr, double momentum = 0, double weight_decay = 0, bool nesterov = false);
  void step() override;

 private:
  double momentum_, wd_;
  bool nesterov_;
  std::vector<Tensor> buf_;
};

// Adam (Kingma & Ba) with bias correction; weight_decay adds wd * p to the gradient (L2),
// as torch.optim.Adam. AdamW instead decays the weights directly: p *= 1 - lr * wd.
class Adam : public Optimizer {
 public:
  Adam(std::vector<Var> params, double lr, double beta1 = 0.9, double beta2 = 0.999, double eps = 1e-8,
       double weight_decay = 0, bool decoupled = false);
  void step() override;
  // Moments, for checkpoint/resume: "m.<i>", "v.<i>" per parameter index.
  std::map<std::string, Tensor> state() const;
  void load_state(const std::map<std::string, Tensor>& s, int64_t steps);

 private:
  double b1_, b2_, eps_, wd_;
  bool decoupled_;
  std::vector<Tensor> m_, v_;
};

class AdamW : public Adam {
 public:
  AdamW(std::vector<Var> params, double lr, double beta1 = 0.9, double beta2 = 0.999, double eps = 1e-8,
        double weight_decay = 0.01)
      : Adam(std::move(params), lr, beta1, beta2, eps, weight_decay, true) {}
};

// Scales all gradients so their global L2 norm is at most max_norm; returns the norm
// before clipping (computed in double, parameters in order: deterministic).
double clip_grad_norm(const std::vector<Var>& params, double max_norm);

// Learning rate at a step.
struct LrSchedule {
  enum class Kind { kConstant, kCosine } kind = Kind::kConstant;
  double base_lr = 1e-3;
  int64_t warmup_steps = 0;  // linear warm-up from 0 to base_lr over these steps
  int64_t total_steps = 0;   // cosine: decay from base_lr to min_lr at total_steps
  double min_lr = 0;
  double at(int64_t step) const;
  static LrSchedule constant(double lr, int64_t warmup = 0);
  static LrSchedule cosine(double lr, int64_t warmup, int64_t total, double min_lr = 0);
};

// Exponential moving average of parameters: shadow = d * shadow + (1 - d) * p, with the
// decay warmed up as min(decay, (1 + t) / (10 + t)).
class Ema {
 public:
  Ema(const std::vector<Var>& params, double decay = 0.999);
  void update();
  // Writes the averaged values into the parameters (e.g. before saving for deploy).
  void copy_to(const std::vector<Var>& params) const;
  const std::vector<Tensor>& shadow() const { return shadow_; }
  double current_decay() const;
  // Number of update() calls so far, and restoring both for checkpoint/resume.
  int64_t updates() const { return t_; }
  void load_state(const std::vector<Tensor>& shadow, int64_t updates);

 private:
  std::vector<Var> params_;
  std::vector<Tensor> shadow_;
  double decay_;
  int64_t t_ = 0;
};

}  // namespace dq::optim
