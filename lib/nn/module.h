// dq/nn: modules with named parameters (PyTorch's names, so checkpoints line up:
// "layers.0.weight", "norm.running_mean", "attn.in_proj_weight", ...).
//
// A Module owns its parameters (leaf Vars that require grad) and buffers (tensors that are
// saved but not trained, e.g. BatchNorm running statistics) and its child modules.
// Modules are neither copyable nor movable (children are registered by address); keep
// them in place or behind a unique_ptr.
#pragma once
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "autograd/ops.h"

namespace dq::nn {

using ag::Var;

class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // Every parameter / buffer of this module and its children, with dotted names, in
  // registration order.
  std::vector<std::pair<std::string, Var>> named_parameters() const;
  std::vector<std::pair<std::string, Tensor*>> named_buffers() const;
  std::vector<Var> parameters() const;
  int64_t num_parameters() const;

  void train(bool on = true);
  void eval() { train(false); }
  bool training() const { return training_; }
  void zero_grad();

 protected:
  // Registers a parameter named `name` initialised to `init`; returns the handle.
  Var register_parameter(const std::string& name, Tensor init);
  void register_buffer(const std::string& name, Tensor* t);
  void register_module(const std::string& name, Module* m);

 private:
  std::vector<std::pair<std::string, Var>> params_;
  std::vector<std::pair<std::string, Tensor*>> buffers_;
  std::vector<std::pair<std::string, Module*>> children_;
  bool training_ = true;
};

// Tensor with uniform entries in [-bound, bound).
Tensor uniform_tensor(const Shape& s, double bound, Rng& rng);

}  // namespace dq::nn
