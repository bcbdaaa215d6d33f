#include "tensor/tensor.h"

#include <cstdlib>
#include <mutex>
#include <new>

#include <fmt/format.h>

#include "core/error.h"

namespace dq {

Shape::Shape(std::initializer_list<int64_t> d) {
  if (d.size() > kMaxDims) throw Error(fmt::format("tensor: {} dims, at most {} supported", d.size(), kMaxDims));
  for (int64_t v : d) d_[nd_++] = v;
}
Shape::Shape(const std::vector<int64_t>& d) {
  if (d.size() > kMaxDims) throw Error(fmt::format("tensor: {} dims, at most {} supported", d.size(), kMaxDims));
  for (int64_t v : d) d_[nd_++] = v;
}
void Shape::push_back(int64_t v) {
  if (nd_ >= kMaxDims) throw Error(fmt::format("tensor: more than {} dims", kMaxDims));
  d_[nd_++] = v;
}
std::string Shape::str() const {
  std::string s = "[";
  for (int i = 0; i < nd_; ++i) s += (i ? ", " : "") + std::to_string(d_[i]);
  return s + "]";
}

Shape infer_reshape(const Shape& from, Shape to) {
  int neg = -1;
  int64_t known = 1;
  for (int i = 0; i < to.dim(); ++i) {
    if (to[i] == -1) {
      if (neg >= 0) throw Error("reshape: more than one -1 in " + to.str());
      neg = i;
    } else {
      known *= to[i];
    }
  }
  if (neg >= 0) {
    if (known == 0 || from.numel() % known != 0)
      throw Error(fmt::format("reshape: cannot reshape {} into {}", from.str(), to.str()));
    to[neg] = from.numel() / known;
  }
  if (to.numel() != from.numel())
    throw Error(fmt::format("reshape: cannot reshape {} ({} elements) into {} ({} elements)", from.str(),
                            from.numel(), to.str(), to.numel()));
  return to;
}

void throw_values_size(const Shape& s, size_t n) {
  throw Error(fmt::format("tensor: {} values given for shape {} ({} elements)", n, s.str(), s.numel()));
}

void check_same_shape(const Shape& a, const Shape& b, const char* what) {
  if (a != b) throw Error(fmt::format("{}: shape {} vs {}", what, a.str(), b.str()));
}

int normalize_axis(int axis, int ndim, const char* what) {
  int a = axis < 0 ? axis + ndim : axis;
  if (a < 0 || a >= ndim) throw Error(fmt::format("{}: axis {} out of range for {} dims", what, axis, ndim));
  return a;
}

namespace tensor_internal {
namespace {
// Size classes: powers of two from 64 bytes. Free lists are global and mutex-protected
// (tensors may die on another thread than the one that made them); cached memory is
// bounded, beyond which buffers go back to the system.
constexpr int kClasses = 48;
constexpr int64_t kMaxCached = int64_t(2) << 30;

struct Pool {
  std::mutex mu;
  std::vector<Block*> free[kClasses];
  int64_t cached = 0, system_allocs = 0, live = 0;
  ~Pool() {
    for (auto& l : free)
      for (Block* b : l) {
        std::free(b->data);
        delete b;
      }
  }
};
Pool& pool() {
  static Pool* p = new Pool;  // never destroyed: tensors in static storage may outlive it
  return *p;
}
int size_class(size_t bytes) {
  int c = 0;
  size_t cap = 64;
  while (cap < bytes) {
    cap <<= 1;
    ++c;
  }
  return c;
}
}  // namespace

Block* acquire(size_t bytes) {
  int c = size_class(bytes);
  Pool& p = pool();
  {
    std::lock_guard<std::mutex> l(p.mu);
    ++p.live;
    auto& fl = p.free[c];
    if (!fl.empty()) {
      Block* b = fl.back();
      fl.pop_back();
      p.cached -= static_cast<int64_t>(b->capacity);
      b->refs.store(1, std::memory_order_relaxed);
      return b;
    }
    ++p.system_allocs;
  }
  size_t cap = size_t(64) << c;
  void* d = std::aligned_alloc(64, cap);
  if (!d) throw std::bad_alloc();
  Block* b = new Block;
  b->capacity = cap;
  b->size_class = c;
  b->data = d;
  return b;
}

void release(Block* b) {
  Pool& p = pool();
  std::lock_guard<std::mutex> l(p.mu);
  --p.live;
  if (p.cached + static_cast<int64_t>(b->capacity) > kMaxCached) {
    std::free(b->data);
    delete b;
    return;
  }
  p.cached += static_cast<int64_t>(b->capacity);
  p.free[b->size_class].push_back(b);
}
}  // namespace tensor_internal

PoolStats pool_stats() {
  auto& p = tensor_internal::pool();
  std::lock_guard<std::mutex> l(p.mu);
  return {p.system_allocs, p.live, p.cached};
}

void pool_trim() {
  auto& p = tensor_internal::pool();
  std::lock_guard<std::mutex> l(p.mu);
  for (auto& fl : p.free) {
    for (auto* b : fl) {
      std::free(b->data);
      delete b;
    }
    fl.clear();
  }
  p.cached = 0;
}

}  // namespace dq
