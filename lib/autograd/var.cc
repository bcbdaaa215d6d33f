#include "autograd/var.h"

#include <atomic>
#include <chrono>
#include <mutex>

#include <fmt/format.h>

#include "autograd/profile.h"
#include "core/error.h"

namespace dq::ag {
namespace {

thread_local bool t_grad_enabled = true;
std::atomic<uint64_t> g_visit{0};

// Fixed-size free list for the memory allocate_shared asks for (node + control block).
template <size_t Bytes>
struct FreeList {
  std::mutex mu;
  std::vector<void*> items;
  void* get() {
    {
      std::lock_guard<std::mutex> l(mu);
      if (!items.empty()) {
        void* p = items.back();
        items.pop_back();
        return p;
      }
    }
    return ::operator new(Bytes, std::align_val_t(alignof(std::max_align_t)));
  }
  void put(void* p) {
    std::lock_guard<std::mutex> l(mu);
    if (items.size() < 1 << 20) items.push_back(p);
    else ::operator delete(p, std::align_val_t(alignof(std::max_align_t)));
  }
};

template <class U>
struct NodeAlloc {
  using value_type = U;
  NodeAlloc() = default;
  template <class V>
  NodeAlloc(const NodeAlloc<V>&) {}
  static FreeList<sizeof(U)>& list() {
    static auto* l = new FreeList<sizeof(U)>;  // leaked on purpose: outlives static tensors
    return *l;
  }
  U* allocate(size_t n) {
    if (n != 1) return static_cast<U*>(::operator new(n * sizeof(U)));
    return static_cast<U*>(list().get());
  }
  void deallocate(U* p, size_t n) {
    if (n != 1) {
      ::operator delete(p);
      return;
    }
    list().put(p);
  }
  template <class V>
  bool operator==(const NodeAlloc<V>&) const {
    return true;
  }
};

}  // namespace

bool grad_enabled() { return t_grad_enabled; }
NoGrad::NoGrad() : prev_(t_grad_enabled) { t_grad_enabled = false; }
NoGrad::~NoGrad() { t_grad_enabled = prev_; }

template <class T>
NodePtr<T> make_node() {
  return std::allocate_shared<NodeT<T>>(NodeAlloc<NodeT<T>>());
}

template <class T>
void NodeT<T>::accumulate(int i, TensorT<T> g) {
  NodeT<T>* p = input(i);
  if (!p->requires_grad) return;
  if (g.shape() != p->value.shape())
    throw Error(fmt::format("autograd: op '{}' produced a gradient of shape {} for an input of shape {}", op,
                            g.shape().str(), p->value.shape().str()));
  if (!p->grad.defined()) {
    p->grad = g.use_count() == 1 ? std::move(g) : g.clone();
  } else {
    p->grad.arr() += g.arr();
  }
}

template <class T>
VarT<T>::VarT(TensorT<T> value, bool requires_grad) : n_(make_node<T>()) {
  n_->value = std::move(value);
  n_->requires_grad = requires_grad;
}

template <class T>
VarT<T> make_result(TensorT<T> value, const char* op, std::initializer_list<const VarT<T>*> inputs) {
  VarT<T> out(make_node<T>());
  NodeT<T>* n = out.node();
  n->value = std::move(value);
  n->op = op;
  bool req = false;
  if (t_grad_enabled)
    for (auto* v : inputs) req = req || (v->defined() && v->requires_grad());
  n->requires_grad = req;
  if (req)
    for (auto* v : inputs) n->add_input(v->defined() ? v->node_ptr() : make_node<T>());
  if (Profile* prof = Profile::current()) prof->op_result(op);
  return out;
}

template <class T>
VarT<T> make_result(TensorT<T> value, const char* op, const std::vector<VarT<T>>& inputs) {
  VarT<T> out(make_node<T>());
  NodeT<T>* n = out.node();
  n->value = std::move(value);
  n->op = op;
  bool req = false;
  if (t_grad_enabled)
    for (auto& v : inputs) req = req || v.requires_grad();
  n->requires_grad = req;
  if (req)
    for (auto& v : inputs) n->add_input(v.node_ptr());
  if (Profile* prof = Profile::current()) prof->op_result(op);
  return out;
}

namespace {
template <class T>
void run_backward(const NodePtr<T>& root, TensorT<T> seed) {
  if (!root->requires_grad)
    throw Error(fmt::format("autograd: backward() from '{}', which depends on nothing that requires grad", root->op));
  // Post-order DFS over nodes that require grad; stack entries are (node, next input).
  thread_local std::vector<NodePtr<T>> order;
  thread_local std::vector<std::pair<NodeT<T>*, int>> stack;
  order.clear();
  stack.clear();
  uint64_t stamp = ++g_visit;
  root->visit = stamp;
  stack.push_back({root.get(), 0});
  std::vector<NodePtr<T>>* ord = &order;
  // Keep shared owners of every node in `order` so that releasing edges cannot free a node
  // that is still to be processed.
  thread_local std::vector<NodeT<T>*> raw;
  raw.clear();
  while (!stack.empty()) {
    auto& [n, next] = stack.back();
    if (next < n->num_inputs) {
      NodeT<T>* c = n->input(next++);
      if (c->requires_grad && c->visit != stamp) {
        c->visit = stamp;
        stack.push_back({c, 0});
      }
    } else {
      raw.push_back(n);
      stack.pop_back();
    }
  }
  // Owners: each node is owned by its consumer's input slot; collect them before cutting edges.
  ord->clear();
  ord->push_back(root);
  for (NodeT<T>* n : raw)
    for (int i = 0; i < n->num_inputs; ++i) {
      NodeT<T>* c = n->input(i);
      if (c->visit == stamp) {
        ord->push_back(i < NodeT<T>::kInline ? n->in[i] : n->more[i - NodeT<T>::kInline]);
        c->visit = stamp + 1;  // record once (stamp + 1 is never another sweep's stamp: see below)
      }
    }
  ++g_visit;  // reserve stamp + 1
  if (root->grad.defined()) root->grad.arr() += seed.arr();
  else root->grad = seed.use_count() == 1 ? std::move(seed) : seed.clone();
  Profile* prof = Profile::current();
  for (auto it = raw.rbegin(); it != raw.rend(); ++it) {
    NodeT<T>* n = *it;
    if (n->is_leaf()) continue;
    if (n->grad.defined()) {
      if (prof) {
        const auto t0 = std::chrono::steady_clock::now();
        n->backward(*n);
        prof->op_backward(n->op, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      } else {
        n->backward(*n);
      }
    }
    n->backward.reset();
    n->grad = TensorT<T>();
    n->clear_inputs();
  }
  order.clear();
}
}  // namespace

template <class T>
void VarT<T>::backward() {
  if (numel() != 1)
    throw Error(fmt::format("autograd: backward() without a seed needs a scalar, got shape {}", shape().str()));
  run_backward(n_, TensorT<T>::full(shape(), T(1)));
}

template <class T>
void VarT<T>::backward(const TensorT<T>& seed) {
  check_same_shape(seed.shape(), shape(), "autograd: backward seed");
  run_backward(n_, seed.clone());
}

#define DQ_INSTANTIATE(T)                                                                               \
  template struct NodeT<T>;                                                                             \
  template class VarT<T>;                                                                               \
  template NodePtr<T> make_node<T>();                                                                   \
  template VarT<T> make_result<T>(TensorT<T>, const char*, std::initializer_list<const VarT<T>*>);      \
  template VarT<T> make_result<T>(TensorT<T>, const char*, const std::vector<VarT<T>>&);
DQ_INSTANTIATE(float)
DQ_INSTANTIATE(double)
#undef DQ_INSTANTIATE

}  // namespace dq::ag
