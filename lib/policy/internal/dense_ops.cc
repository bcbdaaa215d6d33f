// conv1d and linear with a packing-free forward for few columns: forward and backward side
// by side. Backward (training, where the batch makes the products large) uses Eigen.
//
// conv1d: colsᵀ [N·Lout, Cin·K] (one row per output position, im2col transposed) so the
// forward is Y[Cout, N·Lout] = W[Cout, Cin·K] · cols, i.e. small_gemm(W, colsᵀ).
//   dW = dY · colsᵀ,   dcolsᵀ = dYᵀ · W  (then scattered back to x),  db = Σ dY.
// linear: out[R, out] = x[R, in] · Wᵀ, i.e. small_gemm(W, x) with C written transposed.
//   dx = dout · W,   dW = doutᵀ · x,   db = Σ_rows dout.
#include <algorithm>

#include <fmt/format.h>

#include "core/error.h"
#include "policy/internal/gemm.h"
#include "policy/internal/small_gemm.h"
#include "policy/ops.h"

namespace dq::policy {
namespace {

using ag::NodeT;
using ag::VarT;

// colsᵀ[(n·Lout + t), (c·K + k)] = x[n, c, t·stride - padding + k] (0 outside).
template <class T>
TensorT<T> im2col_t(const T* x, int64_t N, int64_t Cin, int64_t L, int64_t K, int stride, int padding, int64_t Lout) {
  TensorT<T> cols(Shape{N * Lout, Cin * K});
  T* p = cols.data();
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < Lout; ++t) {
      T* row = p + (n * Lout + t) * Cin * K;
      int64_t base = t * stride - padding;
      for (int64_t c = 0; c < Cin; ++c) {
        const T* xc = x + (n * Cin + c) * L;
        for (int64_t k = 0; k < K; ++k) {
          int64_t s = base + k;
          row[c * K + k] = s >= 0 && s < L ? xc[s] : T(0);
        }
      }
    }
  return cols;
}

}  // namespace

template <class T>
VarT<T> conv1d(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, int stride, int padding) {
  if (x.dim() != 3 || w.dim() != 3 || w.size(1) != x.size(1) || stride < 1 || padding < 0 ||
      (b.defined() && (b.dim() != 1 || b.size(0) != w.size(0))))
    throw Error(fmt::format("conv1d: input {} weight {} bias {} stride {} padding {}", x.shape().str(),
                            w.shape().str(), b.defined() ? b.shape().str() : "none", stride, padding));
  const int64_t N = x.size(0), Cin = x.size(1), L = x.size(2), Cout = w.size(0), K = w.size(2);
  if (L + 2 * padding < K) throw Error(fmt::format("conv1d: kernel {} longer than padded input {}", K, L + 2 * padding));
  const int64_t Lout = (L + 2 * padding - K) / stride + 1, P = N * Lout, CK = Cin * K;
  TensorT<T> cols = im2col_t(x.value().data(), N, Cin, L, K, stride, padding, Lout);
  TensorT<T> o(Shape{N, Cout, Lout});
  const T* pw = w.value().data();
  // Y[co, (n, t)] written straight into o[n, co, t].
  if (P <= internal::kSmallN) {
    // C[m = co, j = n·Lout + t] at o[(n·Cout + co)·Lout + t]: strides differ per n, so run per n.
    for (int64_t n = 0; n < N; ++n)
      internal::small_gemm<T>(Cout, Lout, CK, pw, cols.data() + n * Lout * CK, o.data() + n * Cout * Lout, Lout, 1);
  } else {
    TensorT<T> y(Shape{Cout, P});
    int64_t blocks = (Cout + 63) / 64;
    parallel_for(blocks, 1, [&](int64_t s, int64_t e) {
      int64_t r0 = s * 64, r1 = std::min(Cout, e * 64);
      internal::gemm<T>(false, true, r1 - r0, P, CK, pw + r0 * CK, cols.data(), y.data() + r0 * P, false);
    });
    for (int64_t n = 0; n < N; ++n)
      for (int64_t co = 0; co < Cout; ++co)
        std::copy_n(y.data() + co * P + n * Lout, Lout, o.data() + (n * Cout + co) * Lout);
  }
  if (b.defined())
    for (int64_t n = 0; n < N; ++n)
      for (int64_t co = 0; co < Cout; ++co) {
        T bc = b.value()[co];
        T* r = o.data() + (n * Cout + co) * Lout;
        for (int64_t t = 0; t < Lout; ++t) r[t] += bc;
      }
  auto out = ag::make_result(std::move(o), "policy_conv1d", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([cols, N, Cin, L, K, Cout, Lout, stride, padding](NodeT<T>& n) {
      const int64_t P = N * Lout, CK = Cin * K;
      // dY as [Cout, P].
      TensorT<T> g(Shape{Cout, P});
      for (int64_t b = 0; b < N; ++b)
        for (int64_t co = 0; co < Cout; ++co)
          std::copy_n(n.grad.data() + (b * Cout + co) * Lout, Lout, g.data() + co * P + b * Lout);
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(Shape{Cout, Cin, K});
        internal::gemm<T>(false, false, Cout, CK, P, g.data(), cols.data(), gw.data(), false);
        n.accumulate(1, std::move(gw));
      }
      if (n.input(0)->requires_grad) {
        TensorT<T> gc(Shape{P, CK});
        internal::gemm<T>(true, false, P, CK, Cout, g.data(), n.input(1)->value.data(), gc.data(), false);
        TensorT<T> gx = TensorT<T>::zeros(Shape{N, Cin, L});
        for (int64_t b = 0; b < N; ++b)
          for (int64_t t = 0; t < Lout; ++t) {
            const T* row = gc.data() + (b * Lout + t) * CK;
            int64_t base = t * stride - padding;
            for (int64_t c = 0; c < Cin; ++c) {
              T* xc = gx.data() + (b * Cin + c) * L;
              for (int64_t k = 0; k < K; ++k) {
                int64_t s = base + k;
                if (s >= 0 && s < L) xc[s] += row[c * K + k];
              }
            }
          }
        n.accumulate(0, std::move(gx));
      }
      if (n.num_inputs > 2 && n.input(2) && n.input(2)->requires_grad) {
        TensorT<T> gb(Shape{Cout});
        for (int64_t co = 0; co < Cout; ++co) {
          T s = 0;
          for (int64_t p = 0; p < P; ++p) s += g[co * P + p];
          gb[co] = s;
        }
        n.accumulate(2, std::move(gb));
      }
    });
  return out;
}

template <class T>
VarT<T> linear(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b) {
  const Shape& sx = x.shape();
  if (w.dim() != 2 || sx.dim() < 1 || sx[-1] != w.size(1) || (b.defined() && (b.dim() != 1 || b.size(0) != w.size(0))))
    throw Error(fmt::format("linear: input {} weight {} bias {}", sx.str(), w.shape().str(),
                            b.defined() ? b.shape().str() : "none"));
  const int64_t in = w.size(1), outf = w.size(0), R = sx.numel() / std::max<int64_t>(in, 1);
  Shape so = sx;
  so[-1] = outf;
  TensorT<T> o(so);
  if (R <= internal::kSmallN) {
    internal::small_gemm<T>(outf, R, in, w.value().data(), x.value().data(), o.data(), 1, outf);
  } else {
    internal::gemm<T>(false, true, R, outf, in, x.value().data(), w.value().data(), o.data(), false);
  }
  if (b.defined())
    for (int64_t r = 0; r < R; ++r)
      for (int64_t j = 0; j < outf; ++j) o[r * outf + j] += b.value()[j];
  auto out = ag::make_result(std::move(o), "policy_linear", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([R, in, outf](NodeT<T>& n) {
      const T* g = n.grad.data();
      if (n.input(0)->requires_grad) {
        TensorT<T> gx(n.input(0)->value.shape());
        internal::gemm<T>(false, false, R, in, outf, g, n.input(1)->value.data(), gx.data(), false);
        n.accumulate(0, std::move(gx));
      }
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(n.input(1)->value.shape());
        internal::gemm<T>(true, false, outf, in, R, g, n.input(0)->value.data(), gw.data(), false);
        n.accumulate(1, std::move(gw));
      }
      if (n.num_inputs > 2 && n.input(2) && n.input(2)->requires_grad) {
        TensorT<T> gb = TensorT<T>::zeros(Shape{outf});
        for (int64_t r = 0; r < R; ++r)
          for (int64_t j = 0; j < outf; ++j) gb[j] += g[r * outf + j];
        n.accumulate(2, std::move(gb));
      }
    });
  return out;
}

#define DQ_INSTANTIATE(T)                                                                          \
  template VarT<T> conv1d<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, int, int);            \
  template VarT<T> linear<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&);
DQ_INSTANTIATE(float)
DQ_INSTANTIATE(double)
#undef DQ_INSTANTIATE

}  // namespace dq::policy
