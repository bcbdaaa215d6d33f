// dq/tensor: dense, contiguous, row-major N-d arrays with pooled storage.
//
// TensorT<T> is a cheap handle (shape + reference-counted buffer): copying shares the
// buffer, clone() copies it. Buffers come from a process-wide size-class pool, so a
// training loop that creates the same tensors every step allocates nothing from the
// system after the first step. Every tensor is contiguous; view-like ops (permute,
// transpose, slice) produce copies, which keeps every kernel a plain loop over memory.
#pragma once
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace dq {

inline constexpr int kMaxDims = 6;

// A shape of at most kMaxDims dimensions, stored inline (no heap).
class Shape {
 public:
  Shape() = default;
  Shape(std::initializer_list<int64_t> d);
  explicit Shape(const std::vector<int64_t>& d);
  int dim() const { return nd_; }
  int64_t operator[](int i) const { return d_[i < 0 ? i + nd_ : i]; }
  int64_t& operator[](int i) { return d_[i < 0 ? i + nd_ : i]; }
  int64_t numel() const {
    int64_t n = 1;
    for (int i = 0; i < nd_; ++i) n *= d_[i];
    return n;
  }
  void push_back(int64_t v);
  const int64_t* begin() const { return d_; }
  const int64_t* end() const { return d_ + nd_; }
  std::vector<int64_t> vec() const { return {d_, d_ + nd_}; }
  bool operator==(const Shape& o) const {
    if (nd_ != o.nd_) return false;
    for (int i = 0; i < nd_; ++i)
      if (d_[i] != o.d_[i]) return false;
    return true;
  }
  bool operator!=(const Shape& o) const { return !(*this == o); }
  // "[2, 3, 4]"
  std::string str() const;
  // Product of dims in [from, to).
  int64_t prod(int from, int to) const {
    int64_t n = 1;
    for (int i = from; i < to; ++i) n *= d_[i];
    return n;
  }

 private:
  int nd_ = 0;
  int64_t d_[kMaxDims] = {};
};

namespace tensor_internal {
// A pooled, 64-byte aligned buffer with an intrusive reference count.
struct Block {
  std::atomic<int> refs{1};
  size_t capacity = 0;  // bytes
  int size_class = 0;
  void* data = nullptr;
};
Block* acquire(size_t bytes);
void release(Block* b);
}  // namespace tensor_internal

// Statistics of the buffer pool (for tests and benchmarks).
struct PoolStats {
  int64_t system_allocations = 0;  // buffers obtained from the system so far
  int64_t live_blocks = 0;         // buffers currently held by tensors
  int64_t cached_bytes = 0;        // bytes held in the free lists
};
PoolStats pool_stats();
// Returns cached buffers to the system.
void pool_trim();

template <class T>
class TensorT {
 public:
  using Scalar = T;
  TensorT() = default;
  // Uninitialised contents.
  explicit TensorT(const Shape& s) : shape_(s) {
    int64_t n = s.numel();
    block_ = tensor_internal::acquire(static_cast<size_t>(std::max<int64_t>(n, 1)) * sizeof(T));
  }
  TensorT(const TensorT& o) : shape_(o.shape_), block_(o.block_) { retain(); }
  TensorT(TensorT&& o) noexcept : shape_(o.shape_), block_(o.block_) { o.block_ = nullptr; }
  TensorT& operator=(const TensorT& o) {
    if (this != &o) {
      if (o.block_) o.block_->refs.fetch_add(1, std::memory_order_relaxed);
      drop();
      shape_ = o.shape_;
      block_ = o.block_;
    }
    return *this;
  }
  TensorT& operator=(TensorT&& o) noexcept {
    if (this != &o) {
      drop();
      shape_ = o.shape_;
      block_ = o.block_;
      o.block_ = nullptr;
    }
    return *this;
  }
  ~TensorT() { drop(); }

  static TensorT zeros(const Shape& s) {
    TensorT t(s);
    std::memset(t.data(), 0, sizeof(T) * t.numel());
    return t;
  }
  static TensorT full(const Shape& s, T v) {
    TensorT t(s);
    std::fill(t.data(), t.data() + t.numel(), v);
    return t;
  }
  static TensorT from(const Shape& s, const std::vector<T>& values) {
    TensorT t(s);
    if (static_cast<int64_t>(values.size()) != t.numel()) throw_size_mismatch(s, values.size());
    std::copy(values.begin(), values.end(), t.data());
    return t;
  }
  static TensorT scalar(T v) { return full(Shape{}, v); }

  bool defined() const { return block_ != nullptr; }
  const Shape& shape() const { return shape_; }
  int dim() const { return shape_.dim(); }
  int64_t size(int i) const { return shape_[i]; }
  int64_t numel() const { return shape_.numel(); }
  T* data() { return static_cast<T*>(block_->data); }
  const T* data() const { return static_cast<const T*>(block_->data); }
  T& operator[](int64_t i) { return data()[i]; }
  T operator[](int64_t i) const { return data()[i]; }
  T item() const { return data()[0]; }
  // Number of handles sharing the buffer.
  int use_count() const { return block_ ? block_->refs.load(std::memory_order_relaxed) : 0; }

  TensorT clone() const {
    TensorT t(shape_);
    std::memcpy(t.data(), data(), sizeof(T) * numel());
    return t;
  }
  // Same buffer, new shape (same number of elements); one dim may be -1.
  TensorT reshaped(Shape s) const;
  template <class U>
  TensorT<U> cast() const {
    TensorT<U> t(shape_);
    for (int64_t i = 0; i < numel(); ++i) t[i] = static_cast<U>(data()[i]);
    return t;
  }
  std::vector<T> vec() const { return {data(), data() + numel()}; }
  void fill(T v) { std::fill(data(), data() + numel(), v); }
  void set_zero() { std::memset(data(), 0, sizeof(T) * numel()); }

  // Row-major matrix views of the whole buffer as rows x cols.
  using MatMap = Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  using ConstMatMap = Eigen::Map<const Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  using VecMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
  using ConstVecMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>;
  MatMap mat(int64_t rows, int64_t cols) { return MatMap(data(), rows, cols); }
  ConstMatMap mat(int64_t rows, int64_t cols) const { return ConstMatMap(data(), rows, cols); }
  // As a matrix with the last dim as columns.
  MatMap mat() { return mat(numel() / last(), last()); }
  ConstMatMap mat() const { return mat(numel() / last(), last()); }
  VecMap arr() { return VecMap(data(), numel()); }
  ConstVecMap arr() const { return ConstVecMap(data(), numel()); }

 private:
  int64_t last() const { return dim() == 0 ? 1 : std::max<int64_t>(shape_[-1], 1); }
  void retain() {
    if (block_) block_->refs.fetch_add(1, std::memory_order_relaxed);
  }
  void drop() {
    if (block_ && block_->refs.fetch_sub(1, std::memory_order_acq_rel) == 1) tensor_internal::release(block_);
    block_ = nullptr;
  }
  [[noreturn]] static void throw_size_mismatch(const Shape& s, size_t n);

  Shape shape_;
  tensor_internal::Block* block_ = nullptr;
};

using Tensor = TensorT<float>;
using TensorD = TensorT<double>;
using IndexTensor = TensorT<int64_t>;
using MaskTensor = TensorT<uint8_t>;

// Throws dq::Error unless the shapes are equal ("<what>: shape [..] vs [..]").
void check_same_shape(const Shape& a, const Shape& b, const char* what);
// Normalises a possibly negative axis; throws dq::Error if out of range.
int normalize_axis(int axis, int ndim, const char* what);

// Resolves a -1 in `to` and checks the element count against `from`.
Shape infer_reshape(const Shape& from, Shape to);
[[noreturn]] void throw_values_size(const Shape& s, size_t n);

template <class T>
TensorT<T> TensorT<T>::reshaped(Shape s) const {
  TensorT t(*this);
  t.shape_ = infer_reshape(shape_, s);
  return t;
}
template <class T>
void TensorT<T>::throw_size_mismatch(const Shape& s, size_t n) {
  throw_values_size(s, n);
}

}  // namespace dq
