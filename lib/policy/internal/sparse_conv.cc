// Sparse convolution and sum pooling over a kernel map: forward and backward side by side.
//
// Forward: the output rows are split into fixed chunks shared out between threads. With few
// input channels (the stem) a chunk gathers all offsets' neighbours into one [rows, K·Cin]
// matrix and takes one GEMM (and the weight gradient the transposed product per chunk). For each
// kernel offset, a chunk takes the pairs whose output row falls inside it (pairs are sorted
// by output row, so this is a contiguous slice), gathers those input rows into scratch,
// multiplies by W[k] and adds the product into its own output rows. Input gradient: the
// same with the roles swapped, over the pairs sorted by input row. Weight gradient: the
// offsets are split between threads; dW[k] = gather(x)ᵀ · gather(dy) over offset k's pairs.
#include <algorithm>
#include <vector>

#include <fmt/format.h>

#include "autograd/ops.h"
#include "core/error.h"
#include "core/parallel.h"
#include "autograd/gemm.h"
#include "policy/sparse.h"

namespace dq::policy {
namespace {

using ag::NodeT;
using ag::VarT;

// Per-thread scratch reused across calls (no per-site or per-call heap traffic once warm).
template <class T>
std::vector<T>& scratch(int which) {
  thread_local std::vector<T> buf[2];
  return buf[which];
}

// Within offset k's pairs [b, e) sorted by key, the sub-range whose key is in [lo, hi).
inline std::pair<int64_t, int64_t> key_range(const std::vector<int32_t>& key, int64_t b, int64_t e, int64_t lo,
                                             int64_t hi) {
  auto first = key.begin() + b, last = key.begin() + e;
  auto s = std::lower_bound(first, last, static_cast<int32_t>(lo));
  auto t = std::lower_bound(s, last, static_cast<int32_t>(hi));
  return {s - key.begin(), t - key.begin()};
}

// out[dst rows] += gather(src, src rows) · W_k (W_k [Cs, Cd], or its transpose when trans).
// Pairs are taken from (src_idx, dst_idx) sorted by dst; dst rows of this call are [lo, hi).
template <class T>
void gather_gemm_scatter(const T* src, int64_t Cs, const T* w, bool trans, int64_t Cd, T* dst, const KernelMap& m,
                         const std::vector<int32_t>& src_idx, const std::vector<int32_t>& dst_idx, int64_t lo,
                         int64_t hi) {
  std::vector<T>& g = scratch<T>(0);
  std::vector<T>& r = scratch<T>(1);
  for (int k = 0; k < m.volume; ++k) {
    auto [b, e] = key_range(dst_idx, m.start[k], m.start[k + 1], lo, hi);
    int64_t n = e - b;
    if (n == 0) continue;
    if (static_cast<int64_t>(g.size()) < n * Cs) g.resize(n * Cs);
    if (static_cast<int64_t>(r.size()) < n * Cd) r.resize(n * Cd);
    for (int64_t j = 0; j < n; ++j) std::copy_n(src + int64_t(src_idx[b + j]) * Cs, Cs, g.data() + j * Cs);
    const T* wk = w + int64_t(k) * Cs * Cd;
    // W is stored [K, Cin, Cout]; forward multiplies by W_k [Cin, Cout], input-gradient by W_kᵀ.
    ag::gemm_serial<T>(false, trans, n, Cd, Cs, g.data(), wk, r.data(), false);
    for (int64_t j = 0; j < n; ++j) {
      T* d = dst + int64_t(dst_idx[b + j]) * Cd;
      const T* rr = r.data() + j * Cd;
      for (int64_t c = 0; c < Cd; ++c) d[c] += rr[c];
    }
  }
}

// Rows are processed in fixed chunks (independent of the thread count), so every GEMM has
// the same shape whatever the number of threads and results are bit-identical.
constexpr int64_t kChunk = 512;
template <class F>
void for_chunks(int64_t rows, F&& f) {
  int64_t chunks = (rows + kChunk - 1) / kChunk;
  parallel_for(chunks, 1, [&](int64_t s, int64_t e) {
    for (int64_t c = s; c < e; ++c) f(c * kChunk, std::min(rows, (c + 1) * kChunk));
  });
}

// Few input channels (the stem: xyz + rgb): per-offset products of Cin columns are too thin
// for a GEMM to run well, so a chunk of output rows gathers its neighbours of every offset
// side by side — cols [rows, K·Cin], zeros where a neighbour is absent — and multiplies once by
// the weight seen as [K·Cin, Cout].
inline bool use_cols(int64_t Cin, int volume) { return Cin <= 16 && Cin * volume <= 512; }

// cols[(o - lo), k·Cin + c] = src[in row of (k, o), c] for the pairs whose output row o is in
// [lo, hi); the rest stays zero.
template <class T>
void gather_cols(const T* src, int64_t Cin, const KernelMap& m, int64_t lo, int64_t hi, std::vector<T>& cols) {
  const int64_t width = int64_t(m.volume) * Cin;
  cols.assign(static_cast<size_t>((hi - lo) * width), T(0));
  for (int k = 0; k < m.volume; ++k) {
    auto [b, e] = key_range(m.out_idx, m.start[k], m.start[k + 1], lo, hi);
    for (int64_t j = b; j < e; ++j)
      std::copy_n(src + int64_t(m.in_idx[j]) * Cin, Cin, cols.data() + (m.out_idx[j] - lo) * width + k * Cin);
  }
}

}  // namespace

template <class T>
VarT<T> sparse_conv(const VarT<T>& x, const VarT<T>& w, const KernelMapPtr& map) {
  const KernelMap& m = *map;
  if (x.dim() != 2 || x.size(0) != m.n_in)
    throw Error(fmt::format("sparse_conv: features {} do not match the kernel map's {} input sites", x.shape().str(),
                            m.n_in));
  if (w.dim() != 3 || w.size(0) != m.volume || w.size(1) != x.size(1))
    throw Error(fmt::format("sparse_conv: weight {} must be [{}, {}, Cout]", w.shape().str(), m.volume, x.size(1)));
  const int64_t Cin = x.size(1), Cout = w.size(2);
  TensorT<T> o = TensorT<T>::zeros(Shape{m.n_out, Cout});
  {
    const T* px = x.value().data();
    const T* pw = w.value().data();
    T* po = o.data();
    if (use_cols(Cin, m.volume)) {
      for_chunks(m.n_out, [&](int64_t s, int64_t e) {
        std::vector<T>& cols = scratch<T>(0);
        gather_cols(px, Cin, m, s, e, cols);
        ag::gemm_serial<T>(false, false, e - s, Cout, int64_t(m.volume) * Cin, cols.data(), pw, po + s * Cout, false);
      });
    } else {
      for_chunks(m.n_out, [&](int64_t s, int64_t e) {
        gather_gemm_scatter<T>(px, Cin, pw, false, Cout, po, m, m.in_idx, m.out_idx, s, e);
      });
    }
  }
  auto out = ag::make_result(std::move(o), "sparse_conv", {&x, &w});
  if (out.requires_grad())
    out.node()->backward.set([map, Cin, Cout](NodeT<T>& n) {
      const KernelMap& m = *map;
      const T* gy = n.grad.data();
      if (n.input(0)->requires_grad) {
        TensorT<T> gx = TensorT<T>::zeros(Shape{m.n_in, Cin});
        const T* pw = n.input(1)->value.data();
        T* pgx = gx.data();
        for_chunks(m.n_in, [&](int64_t s, int64_t e) {
          // dx[i] += dy[o] · W_kᵀ; W_k is [Cin, Cout] so multiply by it transposed.
          std::vector<T>& g = scratch<T>(0);
          std::vector<T>& r = scratch<T>(1);
          for (int k = 0; k < m.volume; ++k) {
            auto [b, e2] = key_range(m.t_in, m.start[k], m.start[k + 1], s, e);
            int64_t cnt = e2 - b;
            if (cnt == 0) continue;
            if (static_cast<int64_t>(g.size()) < cnt * Cout) g.resize(cnt * Cout);
            if (static_cast<int64_t>(r.size()) < cnt * Cin) r.resize(cnt * Cin);
            for (int64_t j = 0; j < cnt; ++j) std::copy_n(gy + int64_t(m.t_out[b + j]) * Cout, Cout, g.data() + j * Cout);
            ag::gemm_serial<T>(false, true, cnt, Cin, Cout, g.data(), pw + int64_t(k) * Cin * Cout, r.data(), false);
            for (int64_t j = 0; j < cnt; ++j) {
              T* d = pgx + int64_t(m.t_in[b + j]) * Cin;
              const T* rr = r.data() + j * Cin;
              for (int64_t c = 0; c < Cin; ++c) d[c] += rr[c];
            }
          }
        });
        n.accumulate(0, std::move(gx));
      }
      if (n.input(1)->requires_grad && use_cols(Cin, m.volume)) {
        // dW [K·Cin, Cout] = Σ over chunks of colsᵀ · dy[chunk]: each chunk's product in its own
        // slot, then added in chunk order (the same result for any number of threads).
        const int64_t width = int64_t(m.volume) * Cin, chunks = (m.n_out + kChunk - 1) / kChunk;
        std::vector<T> part(static_cast<size_t>(chunks * width * Cout));
        const T* px = n.input(0)->value.data();
        for_chunks(m.n_out, [&](int64_t s, int64_t e) {
          std::vector<T>& cols = scratch<T>(0);
          gather_cols(px, Cin, m, s, e, cols);
          ag::gemm_serial<T>(true, false, width, Cout, e - s, cols.data(), gy + s * Cout, part.data() + s / kChunk * width * Cout,
                             false);
        });
        TensorT<T> gw = TensorT<T>::zeros(Shape{m.volume, Cin, Cout});
        T* pgw = gw.data();
        const int64_t n_w = width * Cout;
        parallel_for(n_w, 4096, [&](int64_t a, int64_t b) {
          for (int64_t c = 0; c < chunks; ++c) {
            const T* q = part.data() + c * n_w;
            for (int64_t i = a; i < b; ++i) pgw[i] += q[i];
          }
        });
        n.accumulate(1, std::move(gw));
      } else if (n.input(1)->requires_grad) {
        TensorT<T> gw = TensorT<T>::zeros(Shape{m.volume, Cin, Cout});
        const T* px = n.input(0)->value.data();
        T* pgw = gw.data();
        parallel_for(m.volume, 1, [&](int64_t s, int64_t e) {
          std::vector<T>& g = scratch<T>(0);
          std::vector<T>& r = scratch<T>(1);
          for (int64_t k = s; k < e; ++k) {
            int64_t b = m.start[k], cnt = m.start[k + 1] - b;
            if (cnt == 0) continue;
            if (static_cast<int64_t>(g.size()) < cnt * Cin) g.resize(cnt * Cin);
            if (static_cast<int64_t>(r.size()) < cnt * Cout) r.resize(cnt * Cout);
            for (int64_t j = 0; j < cnt; ++j) {
              std::copy_n(px + int64_t(m.in_idx[b + j]) * Cin, Cin, g.data() + j * Cin);
              std::copy_n(gy + int64_t(m.out_idx[b + j]) * Cout, Cout, r.data() + j * Cout);
            }
            ag::gemm_serial<T>(true, false, Cin, Cout, cnt, g.data(), r.data(), pgw + k * Cin * Cout, false);
          }
        });
        n.accumulate(1, std::move(gw));
      }
    });
  return out;
}

template <class T>
VarT<T> sparse_sum_pool(const VarT<T>& x, const KernelMapPtr& map) {
  const KernelMap& m = *map;
  if (x.dim() != 2 || x.size(0) != m.n_in)
    throw Error(fmt::format("sparse_sum_pool: features {} do not match the kernel map's {} input sites",
                            x.shape().str(), m.n_in));
  const int64_t C = x.size(1);
  TensorT<T> o = TensorT<T>::zeros(Shape{m.n_out, C});
  {
    const T* px = x.value().data();
    T* po = o.data();
    for_chunks(m.n_out, [&](int64_t s, int64_t e) {
      for (int k = 0; k < m.volume; ++k) {
        auto [b, e2] = key_range(m.out_idx, m.start[k], m.start[k + 1], s, e);
        for (int64_t j = b; j < e2; ++j) {
          const T* a = px + int64_t(m.in_idx[j]) * C;
          T* d = po + int64_t(m.out_idx[j]) * C;
          for (int64_t c = 0; c < C; ++c) d[c] += a[c];
        }
      }
    });
  }
  auto out = ag::make_result(std::move(o), "sparse_sum_pool", {&x});
  if (out.requires_grad())
    out.node()->backward.set([map, C](NodeT<T>& n) {
      const KernelMap& m = *map;
      TensorT<T> gx = TensorT<T>::zeros(Shape{m.n_in, C});
      const T* gy = n.grad.data();
      T* pgx = gx.data();
      for_chunks(m.n_in, [&](int64_t s, int64_t e) {
        for (int k = 0; k < m.volume; ++k) {
          auto [b, e2] = key_range(m.t_in, m.start[k], m.start[k + 1], s, e);
          for (int64_t j = b; j < e2; ++j) {
            const T* a = gy + int64_t(m.t_out[j]) * C;
            T* d = pgx + int64_t(m.t_in[j]) * C;
            for (int64_t c = 0; c < C; ++c) d[c] += a[c];
          }
        }
      });
      n.accumulate(0, std::move(gx));
    });
  return out;
}

#define DQ_INSTANTIATE(T)                                                                      \
  template VarT<T> sparse_conv<T>(const VarT<T>&, const VarT<T>&, const KernelMapPtr&);        \
  template VarT<T> sparse_sum_pool<T>(const VarT<T>&, const KernelMapPtr&);
DQ_INSTANTIATE(float)
DQ_INSTANTIATE(double)
#undef DQ_INSTANTIATE

}  // namespace dq::policy
