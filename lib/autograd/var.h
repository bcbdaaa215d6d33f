// dq/autograd: reverse-mode, define-by-run automatic differentiation.
//
// A VarT<T> is a handle to a graph node holding a value (TensorT<T>), its gradient, the
// nodes it was computed from and a backward closure. Ops (ops.h) compute the result and
// record the closure right below it. backward() orders the graph reachable from the root
// once (iterative DFS), runs the closures in reverse, and then drops every closure and
// edge of the interior nodes: the tape's memory (saved activations) is released as soon
// as backward finishes. Leaves (parameters) keep their accumulated gradient until
// zero_grad(). Nodes come from a pool and closures live inside the node (no heap per op).
#pragma once
#include <cstdint>
#include <memory>
#include <new>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "tensor/tensor.h"

namespace dq::ag {

template <class T>
struct NodeT;

// A move-only callable void(NodeT<T>&) stored inline (captures up to kBytes).
template <class T>
class BackwardFn {
 public:
  static constexpr size_t kBytes = 256;
  BackwardFn() = default;
  BackwardFn(const BackwardFn&) = delete;
  BackwardFn& operator=(const BackwardFn&) = delete;
  ~BackwardFn() { reset(); }
  template <class F>
  void set(F&& f) {
    using D = std::decay_t<F>;
    static_assert(sizeof(D) <= kBytes, "backward closure captures too much; save tensors in the node");
    static_assert(alignof(D) <= alignof(std::max_align_t));
    reset();
    new (buf_) D(std::forward<F>(f));
    call_ = [](void* p, NodeT<T>& n) { (*static_cast<D*>(p))(n); };
    destroy_ = [](void* p) { static_cast<D*>(p)->~D(); };
  }
  explicit operator bool() const { return call_ != nullptr; }
  void operator()(NodeT<T>& n) { call_(buf_, n); }
  void reset() {
    if (destroy_) destroy_(buf_);
    call_ = nullptr;
    destroy_ = nullptr;
  }

 private:
  alignas(std::max_align_t) unsigned char buf_[kBytes];
  void (*call_)(void*, NodeT<T>&) = nullptr;
  void (*destroy_)(void*) = nullptr;
};

template <class T>
using NodePtr = std::shared_ptr<NodeT<T>>;

template <class T>
struct NodeT {
  TensorT<T> value;
  TensorT<T> grad;  // same shape as value once defined
  bool requires_grad = false;
  const char* op = "leaf";
  uint64_t visit = 0;  // DFS stamp
  // Inputs: the first kInline inline, the rest (concat) in `more`.
  static constexpr int kInline = 3;
  NodePtr<T> in[kInline];
  std::vector<NodePtr<T>> more;
  int num_inputs = 0;
  BackwardFn<T> backward;

  NodeT<T>* input(int i) const { return i < kInline ? in[i].get() : more[i - kInline].get(); }
  void add_input(NodePtr<T> p) {
    if (num_inputs < kInline) in[num_inputs] = std::move(p);
    else more.push_back(std::move(p));
    ++num_inputs;
  }
  void clear_inputs() {
    for (auto& p : in) p.reset();
    more.clear();
    num_inputs = 0;
  }

  bool is_leaf() const { return !backward; }
  // Adds g into inputs[i]'s gradient (takes the buffer over when nobody else holds it).
  void accumulate(int i, TensorT<T> g);
};

// Gradient recording is on by default; NoGrad turns it off for this thread in a scope.
bool grad_enabled();
class NoGrad {
 public:
  NoGrad();
  ~NoGrad();
  NoGrad(const NoGrad&) = delete;
  NoGrad& operator=(const NoGrad&) = delete;

 private:
  bool prev_;
};

// Pooled node allocation (nodes are recycled between steps).
template <class T>
NodePtr<T> make_node();

template <class T>
class VarT {
 public:
  using Scalar = T;
  VarT() = default;
  // A leaf holding `value`.
  explicit VarT(TensorT<T> value, bool requires_grad = false);
  explicit VarT(NodePtr<T> n) : n_(std::move(n)) {}

  bool defined() const { return n_ != nullptr; }
  const TensorT<T>& value() const { return n_->value; }
  TensorT<T>& mutable_value() { return n_->value; }
  const TensorT<T>& grad() const { return n_->grad; }
  TensorT<T>& mutable_grad() { return n_->grad; }
  bool has_grad() const { return n_->grad.defined(); }
  bool requires_grad() const { return n_ && n_->requires_grad; }
  void set_requires_grad(bool r) { n_->requires_grad = r; }
  const Shape& shape() const { return n_->value.shape(); }
  int dim() const { return shape().dim(); }
  int64_t size(int i) const { return shape()[i]; }
  int64_t numel() const { return shape().numel(); }
  T item() const { return n_->value.item(); }
  const char* op() const { return n_->op; }
  NodeT<T>* node() const { return n_.get(); }
  const NodePtr<T>& node_ptr() const { return n_; }

  // Reverse-mode sweep from this variable. A scalar root is seeded with 1; otherwise
  // pass the seed gradient (same shape as the value).
  void backward();
  void backward(const TensorT<T>& seed);
  void zero_grad() { n_->grad = TensorT<T>(); }

 private:
  NodePtr<T> n_;
};

using Var = VarT<float>;
using VarD = VarT<double>;

// Creates the output node of an op: value, inputs, and whether it needs a backward
// closure (some input requires grad and recording is on). Used by op implementations.
template <class T>
VarT<T> make_result(TensorT<T> value, const char* op, std::initializer_list<const VarT<T>*> inputs);
template <class T>
VarT<T> make_result(TensorT<T> value, const char* op, const std::vector<VarT<T>>& inputs);

}  // namespace dq::ag
