// Shape ops, indexing and reductions: forward and backward side by side.
#include <numeric>

#include "autograd/internal/kernels.h"
#include "autograd/ops.h"

namespace dq::ag {
using internal::pfor;

namespace {
// x viewed as [outer, n, inner] around `axis`.
struct AxisView {
  int64_t outer, n, inner;
};
AxisView axis_view(const Shape& s, int axis) {
  return {s.prod(0, axis), s[axis], s.prod(axis + 1, s.dim())};
}

// Copies x into an output of shape `out` where out dim d walks x with stride in_stride[d].
template <class T>
TensorT<T> strided_copy(const TensorT<T>& x, const Shape& out, const int64_t* in_stride) {
  TensorT<T> o(out);
  int nd = out.dim();
  const T* px = x.data();
  T* po = o.data();
  if (nd == 0 || o.numel() == 0) {
    if (o.numel()) po[0] = px[0];
    return o;
  }
  int64_t inner = out[nd - 1], si = in_stride[nd - 1];
  int64_t outer = o.numel() / inner;
  int64_t idx[kMaxDims] = {};
  int64_t off = 0;
  for (int64_t r = 0; r < outer; ++r) {
    T* row = po + r * inner;
    const T* src = px + off;
    if (si == 1) std::copy(src, src + inner, row);
    else
      for (int64_t j = 0; j < inner; ++j) row[j] = src[j * si];
    for (int d = nd - 2; d >= 0; --d) {
      ++idx[d];
      off += in_stride[d];
      if (idx[d] < out[d]) break;
      off -= in_stride[d] * out[d];
      idx[d] = 0;
    }
  }
  return o;
}

template <class T>
TensorT<T> permute_tensor(const TensorT<T>& x, const std::vector<int>& perm) {
  int nd = x.dim();
  int64_t strides[kMaxDims];
  int64_t s = 1;
  for (int i = nd - 1; i >= 0; --i) {
    strides[i] = s;
    s *= x.shape()[i];
  }
  Shape out;
  int64_t in_stride[kMaxDims];
  for (int d = 0; d < nd; ++d) {
    out.push_back(x.shape()[perm[d]]);
    in_stride[d] = strides[perm[d]];
  }
  return strided_copy(x, out, in_stride);
}

std::vector<int> check_perm(const std::vector<int>& perm, int nd) {
  if (static_cast<int>(perm.size()) != nd) throw Error(fmt::format("permute: {} axes given for {} dims", perm.size(), nd));
  std::vector<int> p(nd);
  std::vector<bool> seen(nd, false);
  for (int i = 0; i < nd; ++i) {
    int a = normalize_axis(perm[i], nd, "permute");
    if (seen[a]) throw Error(fmt::format("permute: axis {} repeated", a));
    seen[a] = true;
    p[i] = a;
  }
  return p;
}

void check_index(const IndexTensor& idx, int64_t n, const char* op) {
  const int64_t* p = idx.data();
  for (int64_t i = 0; i < idx.numel(); ++i)
    if (p[i] < 0 || p[i] >= n)
      throw Error(fmt::format("{}: index {} at position {} out of range [0, {})", op, p[i], i, n));
}

template <class T>
TensorT<T> gather_tensor(const TensorT<T>& x, int axis, const IndexTensor& index) {
  AxisView v = axis_view(x.shape(), axis);
  int64_t m = index.numel();
  Shape out = x.shape();
  out[axis] = m;
  TensorT<T> o(out);
  const T* px = x.data();
  T* po = o.data();
  const int64_t* pi = index.data();
  pfor(v.outer * m, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(v.inner, 1)),
       [&](int64_t b, int64_t e) {
         for (int64_t r = b; r < e; ++r) {
           int64_t oi = r / m, i = r % m;
           const T* src = px + (oi * v.n + pi[i]) * v.inner;
           std::copy(src, src + v.inner, po + r * v.inner);
         }
       });
  return o;
}

template <class T>
TensorT<T> scatter_add_tensor(const TensorT<T>& src, int axis, const IndexTensor& index, int64_t dim_size) {
  AxisView v = axis_view(src.shape(), axis);  // v.n == index.numel()
  Shape out = src.shape();
  out[axis] = dim_size;
  TensorT<T> o = TensorT<T>::zeros(out);
  const T* ps = src.data();
  T* po = o.data();
  const int64_t* pi = index.data();
  // Parallel over disjoint column ranges of each row (order of accumulation fixed: i ascending).
  int64_t cols = v.outer * v.inner;
  pfor(cols, std::max<int64_t>(16, internal::kElemGrain / std::max<int64_t>(v.n, 1)), [&](int64_t b, int64_t e) {
    for (int64_t oi = b / v.inner; oi <= (e - 1) / v.inner; ++oi) {
      int64_t c0 = std::max(b - oi * v.inner, int64_t(0)), c1 = std::min(e - oi * v.inner, v.inner);
      for (int64_t i = 0; i < v.n; ++i) {
        const T* s = ps + (oi * v.n + i) * v.inner;
        T* d = po + (oi * dim_size + pi[i]) * v.inner;
        for (int64_t c = c0; c < c1; ++c) d[c] += s[c];
      }
    }
  });
  return o;
}
}  // namespace

// ---- shape ---------------------------------------------------------------------------------

template <class T>
VarT<T> reshape(const VarT<T>& x, const Shape& shape) {
  auto out = make_result(x.value().reshaped(shape), "reshape", {&x});
  if (out.requires_grad())
    out.node()->backward.set([s = x.shape()](NodeT<T>& n) { n.accumulate(0, n.grad.reshaped(s)); });
  return out;
}

template <class T>
VarT<T> concat(const std::vector<VarT<T>>& xs, int axis) {
  if (xs.empty()) throw Error("concat: no inputs");
  const Shape& s0 = xs[0].shape();
  int ax = normalize_axis(axis, s0.dim(), "concat");
  Shape out = s0;
  int64_t total = 0;
  for (size_t i = 0; i < xs.size(); ++i) {
    const Shape& s = xs[i].shape();
    bool ok = s.dim() == s0.dim();
    for (int d = 0; ok && d < s.dim(); ++d) ok = d == ax || s[d] == s0[d];
    if (!ok) throw Error(fmt::format("concat: input {} has shape {}, input 0 has {} (axis {})", i, s.str(), s0.str(), ax));
    total += s[ax];
  }
  out[ax] = total;
  TensorT<T> o(out);
  int64_t outer = s0.prod(0, ax), inner = s0.prod(ax + 1, s0.dim());
  int64_t off = 0;
  for (auto& x : xs) {
    int64_t len = x.shape()[ax] * inner;
    const T* px = x.value().data();
    for (int64_t r = 0; r < outer; ++r) std::copy(px + r * len, px + (r + 1) * len, o.data() + r * total * inner + off);
    off += len;
  }
  auto res = make_result(std::move(o), "concat", xs);
  if (res.requires_grad())
    res.node()->backward.set([ax, outer, inner, total](NodeT<T>& n) {
      int64_t off = 0;
      for (int i = 0; i < n.num_inputs; ++i) {
        const Shape& s = n.input(i)->value.shape();
        int64_t len = s[ax] * inner;
        if (n.input(i)->requires_grad) {
          TensorT<T> g(s);
          for (int64_t r = 0; r < outer; ++r)
            std::copy(n.grad.data() + r * total * inner + off, n.grad.data() + r * total * inner + off + len,
                      g.data() + r * len);
          n.accumulate(i, std::move(g));
        }
        off += len;
      }
    });
  return res;
}

template <class T>
VarT<T> slice(const VarT<T>& x, int axis, int64_t start, int64_t end) {
  int ax = normalize_axis(axis, x.dim(), "slice");
  int64_t n = x.shape()[ax];
  if (start < 0) start += n;
  if (end < 0) end += n;
  if (start < 0 || end > n || start > end)
    throw Error(fmt::format("slice: [{}, {}) out of range for size {} along axis {} of {}", start, end, n, ax,
                            x.shape().str()));
  AxisView v = axis_view(x.shape(), ax);
  Shape out = x.shape();
  out[ax] = end - start;
  TensorT<T> o(out);
  int64_t len = (end - start) * v.inner;
  for (int64_t r = 0; r < v.outer; ++r) {
    const T* src = x.value().data() + (r * v.n + start) * v.inner;
    std::copy(src, src + len, o.data() + r * len);
  }
  auto res = make_result(std::move(o), "slice", {&x});
  if (res.requires_grad())
    res.node()->backward.set([v, start, len, s = x.shape()](NodeT<T>& nd) {
      TensorT<T> g = TensorT<T>::zeros(s);
      for (int64_t r = 0; r < v.outer; ++r)
        std::copy(nd.grad.data() + r * len, nd.grad.data() + (r + 1) * len, g.data() + (r * v.n + start) * v.inner);
      nd.accumulate(0, std::move(g));
    });
  return res;
}

template <class T>
VarT<T> permute(const VarT<T>& x, const std::vector<int>& perm_in) {
  std::vector<int> perm = check_perm(perm_in, x.dim());
  auto out = make_result(permute_tensor(x.value(), perm), "permute", {&x});
  if (out.requires_grad()) {
    std::array<int, kMaxDims> inv{};
    for (int i = 0; i < x.dim(); ++i) inv[perm[i]] = i;
    int nd = x.dim();
    out.node()->backward.set([inv, nd](NodeT<T>& n) {
      n.accumulate(0, permute_tensor(n.grad, std::vector<int>(inv.begin(), inv.begin() + nd)));
    });
  }
  return out;
}

template <class T>
VarT<T> transpose(const VarT<T>& x, int a0, int a1) {
  int nd = x.dim();
  std::vector<int> perm(nd);
  std::iota(perm.begin(), perm.end(), 0);
  std::swap(perm[normalize_axis(a0, nd, "transpose")], perm[normalize_axis(a1, nd, "transpose")]);
  return permute(x, perm);
}

// ---- indexing ------------------------------------------------------------------------------

template <class T>
VarT<T> gather(const VarT<T>& x, int axis, const IndexTensor& index) {
  int ax = normalize_axis(axis, x.dim(), "gather");
  check_index(index, x.shape()[ax], "gather");
  auto out = make_result(gather_tensor(x.value(), ax, index), "gather", {&x});
  if (out.requires_grad())
    out.node()->backward.set([ax, index, n0 = x.shape()[ax]](NodeT<T>& n) {
      n.accumulate(0, scatter_add_tensor(n.grad, ax, index, n0));
    });
  return out;
}

template <class T>
VarT<T> scatter_add(const VarT<T>& src, int axis, const IndexTensor& index, int64_t dim_size) {
  int ax = normalize_axis(axis, src.dim(), "scatter_add");
  if (index.numel() != src.shape()[ax])
    throw Error(fmt::format("scatter_add: {} indices for size {} along axis {} of {}", index.numel(),
                            src.shape()[ax], ax, src.shape().str()));
  check_index(index, dim_size, "scatter_add");
  auto out = make_result(scatter_add_tensor(src.value(), ax, index, dim_size), "scatter_add", {&src});
  if (out.requires_grad())
    out.node()->backward.set([ax, index](NodeT<T>& n) { n.accumulate(0, gather_tensor(n.grad, ax, index)); });
  return out;
}

template <class T>
VarT<T> embedding(const VarT<T>& weight, const IndexTensor& indices) {
  if (weight.dim() != 2) throw Error(fmt::format("embedding: weight must be [V, D], got {}", weight.shape().str()));
  Shape out = indices.shape();
  out.push_back(weight.shape()[1]);
  return reshape(gather(weight, 0, indices.reshaped(Shape{indices.numel()})), out);
}

// ---- reductions ---------------------------------------------------------------------------

template <class T>
VarT<T> sum(const VarT<T>& x) {
  auto out = make_result(TensorT<T>::scalar(x.value().arr().sum()), "sum", {&x});
  if (out.requires_grad())
    out.node()->backward.set([s = x.shape()](NodeT<T>& n) { n.accumulate(0, TensorT<T>::full(s, n.grad.item())); });
  return out;
}

template <class T>
VarT<T> mean(const VarT<T>& x) {
  if (x.numel() == 0) throw Error("mean: empty tensor");
  T inv = T(1) / static_cast<T>(x.numel());
  auto out = make_result(TensorT<T>::scalar(x.value().arr().sum() * inv), "mean", {&x});
  if (out.requires_grad())
    out.node()->backward.set(
        [s = x.shape(), inv](NodeT<T>& n) { n.accumulate(0, TensorT<T>::full(s, n.grad.item() * inv)); });
  return out;
}

namespace {
Shape reduced_shape(const Shape& s, int ax, bool keepdim) {
  Shape o;
  for (int d = 0; d < s.dim(); ++d) {
    if (d != ax) o.push_back(s[d]);
    else if (keepdim) o.push_back(1);
  }
  return o;
}

template <class T>
VarT<T> sum_axis(const VarT<T>& x, int axis, bool keepdim, bool average, const char* name) {
  int ax = normalize_axis(axis, x.dim(), name);
  AxisView v = axis_view(x.shape(), ax);
  if (average && v.n == 0) throw Error(fmt::format("{}: empty axis {} of {}", name, ax, x.shape().str()));
  T scale = average ? T(1) / static_cast<T>(v.n) : T(1);
  TensorT<T> o = TensorT<T>::zeros(reduced_shape(x.shape(), ax, keepdim));
  const T* px = x.value().data();
  T* po = o.data();
  for (int64_t r = 0; r < v.outer; ++r) {
    T* d = po + r * v.inner;
    for (int64_t i = 0; i < v.n; ++i) {
      const T* s = px + (r * v.n + i) * v.inner;
      for (int64_t c = 0; c < v.inner; ++c) d[c] += s[c];
    }
    if (average)
      for (int64_t c = 0; c < v.inner; ++c) d[c] *= scale;
  }
  auto out = make_result(std::move(o), name, {&x});
  if (out.requires_grad())
    out.node()->backward.set([v, scale, s = x.shape()](NodeT<T>& n) {
      TensorT<T> g(s);
      const T* pg = n.grad.data();
      for (int64_t r = 0; r < v.outer; ++r)
        for (int64_t i = 0; i < v.n; ++i) {
          T* d = g.data() + (r * v.n + i) * v.inner;
          for (int64_t c = 0; c < v.inner; ++c) d[c] = pg[r * v.inner + c] * scale;
        }
      n.accumulate(0, std::move(g));
    });
  return out;
}
}  // namespace

template <class T>
VarT<T> sum(const VarT<T>& x, int axis, bool keepdim) {
  return sum_axis(x, axis, keepdim, false, "sum");
}
template <class T>
VarT<T> mean(const VarT<T>& x, int axis, bool keepdim) {
  return sum_axis(x, axis, keepdim, true, "mean");
}

template <class T>
VarT<T> max(const VarT<T>& x) {
  if (x.numel() == 0) throw Error("max: empty tensor");
  const T* p = x.value().data();
  int64_t am = 0;
  for (int64_t i = 1; i < x.numel(); ++i)
    if (p[i] > p[am]) am = i;
  auto out = make_result(TensorT<T>::scalar(p[am]), "max", {&x});
  if (out.requires_grad())
    out.node()->backward.set([am, s = x.shape()](NodeT<T>& n) {
      TensorT<T> g = TensorT<T>::zeros(s);
      g[am] = n.grad.item();
      n.accumulate(0, std::move(g));
    });
  return out;
}

template <class T>
VarT<T> max(const VarT<T>& x, int axis, bool keepdim) {
  int ax = normalize_axis(axis, x.dim(), "max");
  AxisView v = axis_view(x.shape(), ax);
  if (v.n == 0) throw Error(fmt::format("max: empty axis {} of {}", ax, x.shape().str()));
  TensorT<T> o(reduced_shape(x.shape(), ax, keepdim));
  IndexTensor arg(Shape{v.outer * v.inner});
  const T* px = x.value().data();
  for (int64_t r = 0; r < v.outer; ++r)
    for (int64_t c = 0; c < v.inner; ++c) {
      int64_t best = 0;
      T bv = px[r * v.n * v.inner + c];
      for (int64_t i = 1; i < v.n; ++i) {
        T val = px[(r * v.n + i) * v.inner + c];
        if (val > bv) {
          bv = val;
          best = i;
        }
      }
      o[r * v.inner + c] = bv;
      arg[r * v.inner + c] = best;
    }
  auto out = make_result(std::move(o), "max", {&x});
  if (out.requires_grad())
    out.node()->backward.set([v, arg, s = x.shape()](NodeT<T>& n) {
      TensorT<T> g = TensorT<T>::zeros(s);
      for (int64_t r = 0; r < v.outer; ++r)
        for (int64_t c = 0; c < v.inner; ++c)
          g[(r * v.n + arg[r * v.inner + c]) * v.inner + c] = n.grad[r * v.inner + c];
      n.accumulate(0, std::move(g));
    });
  return out;
}

#define DQ_INST(T)                                                                        \
  template VarT<T> reshape<T>(const VarT<T>&, const Shape&);                              \
  template VarT<T> concat<T>(const std::vector<VarT<T>>&, int);                           \
  template VarT<T> slice<T>(const VarT<T>&, int, int64_t, int64_t);                       \
  template VarT<T> transpose<T>(const VarT<T>&, int, int);                                \
  template VarT<T> permute<T>(const VarT<T>&, const std::vector<int>&);                   \
  template VarT<T> gather<T>(const VarT<T>&, int, const IndexTensor&);                    \
  template VarT<T> scatter_add<T>(const VarT<T>&, int, const IndexTensor&, int64_t);      \
  template VarT<T> embedding<T>(const VarT<T>&, const IndexTensor&);                      \
  template VarT<T> sum<T>(const VarT<T>&);                                                \
  template VarT<T> sum<T>(const VarT<T>&, int, bool);                                     \
  template VarT<T> mean<T>(const VarT<T>&);                                               \
  template VarT<T> mean<T>(const VarT<T>&, int, bool);                                    \
  template VarT<T> max<T>(const VarT<T>&);                                                \
  template VarT<T> max<T>(const VarT<T>&, int, bool);
DQ_INST(float)
DQ_INST(double)

}  // namespace dq::ag
