// Linear algebra, softmax, losses, normalisation, dropout, convolution and attention:
// forward and backward side by side.
#include <cmath>
#include <limits>

#include "autograd/internal/kernels.h"
#include "autograd/ops.h"

namespace dq::ag {

using internal::pfor;

// ---- matmul / linear ---------------------------------------------------------------------

template <class T>
VarT<T> matmul(const VarT<T>& a, const VarT<T>& b) {
  const Shape &sa = a.shape(), &sb = b.shape();
  if (sa.dim() < 2 || sb.dim() < 2)
    throw Error(fmt::format("matmul: need at least 2-D operands, got {} and {}", sa.str(), sb.str()));
  int64_t M = sa[-2], K = sa[-1], N = sb[-1];
  if (sb[-2] != K) throw Error(fmt::format("matmul: inner sizes differ: {} @ {}", sa.str(), sb.str()));
  int64_t batch = sa.prod(0, sa.dim() - 2);
  bool shared = sb.dim() == 2;
  if (!shared) {
    bool ok = sb.dim() == sa.dim();
    for (int d = 0; ok && d < sa.dim() - 2; ++d) ok = sa[d] == sb[d];
    if (!ok) throw Error(fmt::format("matmul: batch dims differ: {} @ {}", sa.str(), sb.str()));
  }
  Shape so = sa;
  so[-1] = N;
  TensorT<T> o(so);
  const T* pa = a.value().data();
  const T* pb = b.value().data();
  T* po = o.data();
  if (shared) {
    gemm(false, false, batch * M, N, K, pa, pb, po, false);
  } else {
    pfor(batch, 1, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) gemm(false, false, M, N, K, pa + i * M * K, pb + i * K * N, po + i * M * N, false);
    });
  }
  auto out = make_result(std::move(o), "matmul", {&a, &b});
  if (out.requires_grad())
    out.node()->backward.set([M, N, K, batch, shared](NodeT<T>& n) {
      const TensorT<T>& av = n.input(0)->value;
      const TensorT<T>& bv = n.input(1)->value;
      const T* g = n.grad.data();
      if (n.input(0)->requires_grad) {
        TensorT<T> ga(av.shape());
        if (shared) gemm(false, true, batch * M, K, N, g, bv.data(), ga.data(), false);
        else
          pfor(batch, 1, [&](int64_t s, int64_t e) {
            for (int64_t i = s; i < e; ++i)
              gemm(false, true, M, K, N, g + i * M * N, bv.data() + i * K * N, ga.data() + i * M * K, false);
          });
        n.accumulate(0, std::move(ga));
      }
      if (n.input(1)->requires_grad) {
        TensorT<T> gb(bv.shape());
        if (shared) gemm(true, false, K, N, batch * M, av.data(), g, gb.data(), false);
        else
          pfor(batch, 1, [&](int64_t s, int64_t e) {
            for (int64_t i = s; i < e; ++i)
              gemm(true, false, K, N, M, av.data() + i * M * K, g + i * M * N, gb.data() + i * K * N, false);
          });
        n.accumulate(1, std::move(gb));
      }
    });
  return out;
}

template <class T>
VarT<T> linear(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b) {
  const Shape& sx = x.shape();
  if (w.dim() != 2 || sx.dim() < 1 || sx[-1] != w.shape()[1])
    throw Error(fmt::format("linear: input {} does not match weight {} ([out, in])", sx.str(), w.shape().str()));
  int64_t in = w.shape()[1], outf = w.shape()[0], R = sx.numel() / std::max<int64_t>(in, 1);
  if (b.defined() && (b.dim() != 1 || b.shape()[0] != outf))
    throw Error(fmt::format("linear: bias {} does not match weight {}", b.shape().str(), w.shape().str()));
  Shape so = sx;
  so[-1] = outf;
  TensorT<T> o(so);
  // out[R, out] = x[R, in] · Wᵀ: for few rows (FiLM and step-embedding layers, batch-1
  // inference) small_gemm(W, x) writing C transposed, otherwise Eigen.
  if (R <= kSmallGemmMaxN) small_gemm<T>(outf, R, in, w.value().data(), x.value().data(), o.data(), 1, outf);
  else gemm(false, true, R, outf, in, x.value().data(), w.value().data(), o.data(), false);
  if (b.defined()) o.mat(R, outf).rowwise() += b.value().mat(1, outf).row(0);
  auto out = make_result(std::move(o), "linear", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([R, in, outf](NodeT<T>& n) {
      const T* g = n.grad.data();
      if (n.input(0)->requires_grad) {
        TensorT<T> gx(n.input(0)->value.shape());
        gemm(false, false, R, in, outf, g, n.input(1)->value.data(), gx.data(), false);
        n.accumulate(0, std::move(gx));
      }
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(n.input(1)->value.shape());
        gemm(true, false, outf, in, R, g, n.input(0)->value.data(), gw.data(), false);
        n.accumulate(1, std::move(gw));
      }
      if (n.input(2)->requires_grad) {
        TensorT<T> gb(Shape{outf});
        internal::column_sums<T>(g, nullptr, R, outf, gb.data());
        n.accumulate(2, std::move(gb));
      }
    });
  return out;
}

// ---- softmax -------------------------------------------------------------------------------

namespace {
// Mean of x[0..n) into *mean and 1/sqrt(biased variance + eps): the statistics of layer and
// group normalisation (two passes, as before, so results are unchanged).
template <class T>
T mean_rstd(const T* x, int64_t n, double eps, T* mean) {
  T m = 0;
  for (int64_t j = 0; j < n; ++j) m += x[j];
  m /= n;
  T v = 0;
  for (int64_t j = 0; j < n; ++j) v += (x[j] - m) * (x[j] - m);
  v /= n;
  *mean = m;
  return T(1) / std::sqrt(v + T(eps));
}
}  // namespace

namespace {
template <class T>
TensorT<T> softmax_rows(const TensorT<T>& x, bool log_out) {
  int64_t C = x.dim() ? x.shape()[-1] : 1, R = x.numel() / std::max<int64_t>(C, 1);
  TensorT<T> o(x.shape());
  const T* px = x.data();
  T* po = o.data();
  pfor(R, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(C, 1)), [&](int64_t s, int64_t e) {
    for (int64_t r = s; r < e; ++r) {
      const T* xi = px + r * C;
      T* oi = po + r * C;
      T m = xi[0];
      for (int64_t j = 1; j < C; ++j) m = std::max(m, xi[j]);
      T z = 0;
      for (int64_t j = 0; j < C; ++j) z += std::exp(xi[j] - m);
      if (log_out) {
        T lz = m + std::log(z);
        for (int64_t j = 0; j < C; ++j) oi[j] = xi[j] - lz;
      } else {
        T iz = T(1) / z;
        for (int64_t j = 0; j < C; ++j) oi[j] = std::exp(xi[j] - m) * iz;
      }
    }
  });
  return o;
}
}  // namespace

template <class T>
VarT<T> softmax(const VarT<T>& a) {
  auto out = make_result(softmax_rows(a.value(), false), "softmax", {&a});
  if (out.requires_grad())
    out.node()->backward.set([](NodeT<T>& n) {
      int64_t C = n.value.shape()[-1], R = n.value.numel() / C;
      TensorT<T> gx(n.value.shape());
      auto y = n.value.mat(R, C);
      auto g = n.grad.mat(R, C);
      auto d = (g.array() * y.array()).rowwise().sum();
      gx.mat(R, C) = (y.array() * (g.array().colwise() - d)).matrix();
      n.accumulate(0, std::move(gx));
    });
  return out;
}

template <class T>
VarT<T> log_softmax(const VarT<T>& a) {
  auto out = make_result(softmax_rows(a.value(), true), "log_softmax", {&a});
  if (out.requires_grad())
    out.node()->backward.set([](NodeT<T>& n) {
      int64_t C = n.value.shape()[-1], R = n.value.numel() / C;
      TensorT<T> gx(n.value.shape());
      auto g = n.grad.mat(R, C);
      auto s = g.rowwise().sum();
      gx.mat(R, C) = (g.array() - n.value.mat(R, C).array().exp().colwise() * s.array()).matrix();
      n.accumulate(0, std::move(gx));
    });
  return out;
}

// ---- losses ------------------------------------------------------------------------------

template <class T>
VarT<T> cross_entropy(const VarT<T>& logits, const IndexTensor& target) {
  if (logits.dim() != 2) throw Error(fmt::format("cross_entropy: logits must be [N, C], got {}", logits.shape().str()));
  int64_t N = logits.shape()[0], C = logits.shape()[1];
  if (target.numel() != N) throw Error(fmt::format("cross_entropy: {} targets for {} rows", target.numel(), N));
  if (N == 0) throw Error("cross_entropy: empty batch");
  for (int64_t i = 0; i < N; ++i)
    if (target[i] < 0 || target[i] >= C)
      throw Error(fmt::format("cross_entropy: target {} of row {} not in [0, {})", target[i], i, C));
  TensorT<T> ls = softmax_rows(logits.value(), true);
  T loss = 0;
  for (int64_t i = 0; i < N; ++i) loss -= ls[i * C + target[i]];
  loss /= static_cast<T>(N);
  auto out = make_result(TensorT<T>::scalar(loss), "cross_entropy", {&logits});
  if (out.requires_grad())
    out.node()->backward.set([ls, target, N, C](NodeT<T>& n) {
      T s = n.grad.item() / static_cast<T>(N);
      TensorT<T> g(ls.shape());
      for (int64_t i = 0; i < N * C; ++i) g[i] = std::exp(ls[i]) * s;
      for (int64_t i = 0; i < N; ++i) g[i * C + target[i]] -= s;
      n.accumulate(0, std::move(g));
    });
  return out;
}

template <class T>
VarT<T> mse_loss(const VarT<T>& a, const VarT<T>& b) {
  check_same_shape(a.shape(), b.shape(), "mse_loss");
  if (a.numel() == 0) throw Error("mse_loss: empty input");
  T inv = T(1) / static_cast<T>(a.numel());
  T loss = (a.value().arr() - b.value().arr()).square().sum() * inv;
  auto out = make_result(TensorT<T>::scalar(loss), "mse_loss", {&a, &b});
  if (out.requires_grad())
    out.node()->backward.set([inv](NodeT<T>& n) {
      T s = 2 * inv * n.grad.item();
      TensorT<T> d = internal::map2(n.input(0)->value, n.input(1)->value, [s](T x, T y) { return s * (x - y); });
      if (n.input(1)->requires_grad) n.accumulate(1, internal::map(d, [](T v) { return -v; }));
      n.accumulate(0, std::move(d));
    });
  return out;
}

template <class T>
VarT<T> l1_loss(const VarT<T>& a, const VarT<T>& b) {
  check_same_shape(a.shape(), b.shape(), "l1_loss");
  if (a.numel() == 0) throw Error("l1_loss: empty input");
  T inv = T(1) / static_cast<T>(a.numel());
  T loss = (a.value().arr() - b.value().arr()).abs().sum() * inv;
  auto out = make_result(TensorT<T>::scalar(loss), "l1_loss", {&a, &b});
  if (out.requires_grad())
    out.node()->backward.set([inv](NodeT<T>& n) {
      T s = inv * n.grad.item();
      TensorT<T> d = internal::map2(n.input(0)->value, n.input(1)->value,
                                    [s](T x, T y) { return s * (T(x > y) - T(x < y)); });
      if (n.input(1)->requires_grad) n.accumulate(1, internal::map(d, [](T v) { return -v; }));
      n.accumulate(0, std::move(d));
    });
  return out;
}

// ---- normalisation ----------------------------------------------------------------------

template <class T>
VarT<T> layer_norm(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, double eps) {
  if (x.dim() < 1) throw Error("layer_norm: scalar input");
  int64_t D = x.shape()[-1], R = x.numel() / std::max<int64_t>(D, 1);
  for (const VarT<T>* p : {&w, &b})
    if (p->defined() && (p->dim() != 1 || p->shape()[0] != D))
      throw Error(fmt::format("layer_norm: parameter {} for input {}", p->shape().str(), x.shape().str()));
  TensorT<T> xhat(x.shape()), o(x.shape()), rstd(Shape{R});
  const T* px = x.value().data();
  const T* pw = w.defined() ? w.value().data() : nullptr;
  const T* pb = b.defined() ? b.value().data() : nullptr;
  pfor(R, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(D, 1)), [&](int64_t s, int64_t e) {
    for (int64_t r = s; r < e; ++r) {
      const T* xi = px + r * D;
      T m;
      T rs = mean_rstd(xi, D, eps, &m);
      rstd[r] = rs;
      T* hi = xhat.data() + r * D;
      T* oi = o.data() + r * D;
      for (int64_t j = 0; j < D; ++j) {
        hi[j] = (xi[j] - m) * rs;
        oi[j] = hi[j] * (pw ? pw[j] : T(1)) + (pb ? pb[j] : T(0));
      }
    }
  });
  auto out = make_result(std::move(o), "layer_norm", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([xhat, rstd, R, D](NodeT<T>& n) {
      const T* g = n.grad.data();
      const T* h = xhat.data();
      const T* pw = n.input(1)->value.defined() ? n.input(1)->value.data() : nullptr;
      if (n.input(0)->requires_grad) {
        TensorT<T> gx(xhat.shape());
        pfor(R, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(D, 1)), [&](int64_t s, int64_t e) {
          for (int64_t r = s; r < e; ++r) {
            const T* gi = g + r * D;
            const T* hi = h + r * D;
            T m1 = 0, m2 = 0;
            for (int64_t j = 0; j < D; ++j) {
              T dh = gi[j] * (pw ? pw[j] : T(1));
              m1 += dh;
              m2 += dh * hi[j];
            }
            m1 /= D;
            m2 /= D;
            T* o = gx.data() + r * D;
            for (int64_t j = 0; j < D; ++j) o[j] = rstd[r] * (gi[j] * (pw ? pw[j] : T(1)) - m1 - hi[j] * m2);
          }
        });
        n.accumulate(0, std::move(gx));
      }
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(Shape{D});
        internal::column_sums<T>(g, h, R, D, gw.data());
        n.accumulate(1, std::move(gw));
      }
      if (n.input(2)->requires_grad) {
        TensorT<T> gb(Shape{D});
        internal::column_sums<T>(g, nullptr, R, D, gb.data());
        n.accumulate(2, std::move(gb));
      }
    });
  return out;
}

template <class T>
VarT<T> group_norm(const VarT<T>& x, int groups, const VarT<T>& w, const VarT<T>& b, double eps) {
  if (x.dim() < 2) throw Error(fmt::format("group_norm: input must be [N, C, ...], got {}", x.shape().str()));
  int64_t N = x.shape()[0], C = x.shape()[1], L = x.shape().prod(2, x.dim());
  if (groups <= 0 || C % groups != 0)
    throw Error(fmt::format("group_norm: {} channels not divisible into {} groups", C, groups));
  for (const VarT<T>* p : {&w, &b})
    if (p->defined() && (p->dim() != 1 || p->shape()[0] != C))
      throw Error(fmt::format("group_norm: parameter {} for {} channels", p->shape().str(), C));
  int64_t cg = C / groups, gs = cg * L, NG = N * groups;
  TensorT<T> xhat(x.shape()), o(x.shape()), rstd(Shape{NG});
  const T* px = x.value().data();
  const T* pw = w.defined() ? w.value().data() : nullptr;
  const T* pb = b.defined() ? b.value().data() : nullptr;
  pfor(NG, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(gs, 1)), [&](int64_t s, int64_t e) {
    for (int64_t q = s; q < e; ++q) {
      const T* xi = px + q * gs;
      T m;
      T rs = mean_rstd(xi, gs, eps, &m);
      rstd[q] = rs;
      int64_t c0 = (q % groups) * cg;
      for (int64_t j = 0; j < gs; ++j) {
        int64_t c = c0 + j / L;
        T h = (xi[j] - m) * rs;
        xhat[q * gs + j] = h;
        o[q * gs + j] = h * (pw ? pw[c] : T(1)) + (pb ? pb[c] : T(0));
      }
    }
  });
  auto out = make_result(std::move(o), "group_norm", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([xhat, rstd, N, C, L, groups, cg, gs, NG](NodeT<T>& n) {
      const T* g = n.grad.data();
      const T* pw = n.input(1)->value.defined() ? n.input(1)->value.data() : nullptr;
      if (n.input(0)->requires_grad) {
        TensorT<T> gx(xhat.shape());
        pfor(NG, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(gs, 1)), [&](int64_t s, int64_t e) {
          for (int64_t q = s; q < e; ++q) {
            int64_t c0 = (q % groups) * cg;
            T m1 = 0, m2 = 0;
            for (int64_t j = 0; j < gs; ++j) {
              T dh = g[q * gs + j] * (pw ? pw[c0 + j / L] : T(1));
              m1 += dh;
              m2 += dh * xhat[q * gs + j];
            }
            m1 /= gs;
            m2 /= gs;
            for (int64_t j = 0; j < gs; ++j) {
              T dh = g[q * gs + j] * (pw ? pw[c0 + j / L] : T(1));
              gx[q * gs + j] = rstd[q] * (dh - m1 - xhat[q * gs + j] * m2);
            }
          }
        });
        n.accumulate(0, std::move(gx));
      }
      bool need_w = n.input(1)->requires_grad, need_b = n.input(2)->requires_grad;
      if (need_w || need_b) {
        TensorT<T> gw = TensorT<T>::zeros(Shape{C}), gb = TensorT<T>::zeros(Shape{C});
        for (int64_t i = 0; i < N; ++i)
          for (int64_t c = 0; c < C; ++c) {
            const T* gi = g + (i * C + c) * L;
            const T* hi = xhat.data() + (i * C + c) * L;
            T sw = 0, sb = 0;
            for (int64_t l = 0; l < L; ++l) {
              sw += gi[l] * hi[l];
              sb += gi[l];
            }
            gw[c] += sw;
            gb[c] += sb;
          }
        if (need_w) n.accumulate(1, std::move(gw));
        if (need_b) n.accumulate(2, std::move(gb));
      }
    });
  return out;
}

template <class T>
VarT<T> batch_norm(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, TensorT<T>& running_mean,
                   TensorT<T>& running_var, bool training, double momentum, double eps) {
  if (x.dim() != 2 && x.dim() != 3)
    throw Error(fmt::format("batch_norm: input must be [N, C] or [N, C, L], got {}", x.shape().str()));
  int64_t N = x.shape()[0], C = x.shape()[1], L = x.dim() == 3 ? x.shape()[2] : 1;
  if (running_mean.numel() != C || running_var.numel() != C)
    throw Error(fmt::format("batch_norm: running stats of size {}/{} for {} channels", running_mean.numel(),
                            running_var.numel(), C));
  for (const VarT<T>* p : {&w, &b})
    if (p->defined() && (p->dim() != 1 || p->shape()[0] != C))
      throw Error(fmt::format("batch_norm: parameter {} for {} channels", p->shape().str(), C));
  int64_t M = N * L;
  if (training && M < 2) throw Error(fmt::format("batch_norm: training needs more than one value per channel, got {}", x.shape().str()));
  TensorT<T> xhat(x.shape()), o(x.shape()), rstd(Shape{C});
  const T* px = x.value().data();
  const T* pw = w.defined() ? w.value().data() : nullptr;
  const T* pb = b.defined() ? b.value().data() : nullptr;
  for (int64_t c = 0; c < C; ++c) {
    T m, v;
    if (training) {
      T s = 0;
      for (int64_t i = 0; i < N; ++i)
        for (int64_t l = 0; l < L; ++l) s += px[(i * C + c) * L + l];
      m = s / M;
      T ss = 0;
      for (int64_t i = 0; i < N; ++i)
        for (int64_t l = 0; l < L; ++l) {
          T d = px[(i * C + c) * L + l] - m;
          ss += d * d;
        }
      v = ss / M;
      T mo = static_cast<T>(momentum);
      running_mean[c] = (1 - mo) * running_mean[c] + mo * m;
      running_var[c] = (1 - mo) * running_var[c] + mo * ss / (M - 1);
    } else {
      m = running_mean[c];
      v = running_var[c];
    }
    T rs = T(1) / std::sqrt(v + T(eps));
    rstd[c] = rs;
    for (int64_t i = 0; i < N; ++i)
      for (int64_t l = 0; l < L; ++l) {
        int64_t k = (i * C + c) * L + l;
        xhat[k] = (px[k] - m) * rs;
        o[k] = xhat[k] * (pw ? pw[c] : T(1)) + (pb ? pb[c] : T(0));
      }
  }
  auto out = make_result(std::move(o), training ? "batch_norm(train)" : "batch_norm(eval)", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([xhat, rstd, N, C, L, M, training](NodeT<T>& n) {
      const T* g = n.grad.data();
      const T* pw = n.input(1)->value.defined() ? n.input(1)->value.data() : nullptr;
      TensorT<T> gx(xhat.shape()), gw(Shape{C}), gb(Shape{C});
      for (int64_t c = 0; c < C; ++c) {
        T sw = 0, sb = 0;
        for (int64_t i = 0; i < N; ++i)
          for (int64_t l = 0; l < L; ++l) {
            int64_t k = (i * C + c) * L + l;
            sw += g[k] * xhat[k];
            sb += g[k];
          }
        gw[c] = sw;
        gb[c] = sb;
        T wc = pw ? pw[c] : T(1);
        for (int64_t i = 0; i < N; ++i)
          for (int64_t l = 0; l < L; ++l) {
            int64_t k = (i * C + c) * L + l;
            gx[k] = training ? rstd[c] * wc * (g[k] - sb / M - xhat[k] * sw / M) : rstd[c] * wc * g[k];
          }
      }
      n.accumulate(0, std::move(gx));
      n.accumulate(1, std::move(gw));
      n.accumulate(2, std::move(gb));
    });
  return out;
}

// ---- dropout --------------------------------------------------------------------------------

template <class T>
VarT<T> dropout(const VarT<T>& x, double p, Rng& rng, bool training) {
  if (p < 0 || p >= 1) throw Error(fmt::format("dropout: p = {} not in [0, 1)", p));
  if (!training || p == 0) return reshape(x, x.shape());
  TensorT<T> mask(x.shape());
  T keep = static_cast<T>(1.0 / (1.0 - p));
  for (int64_t i = 0; i < mask.numel(); ++i) mask[i] = rng.uniform() >= p ? keep : T(0);
  auto out = make_result(internal::map2(x.value(), mask, [](T a, T m) { return a * m; }), "dropout", {&x});
  if (out.requires_grad())
    out.node()->backward.set([mask](NodeT<T>& n) {
      n.accumulate(0, internal::map2(n.grad, mask, [](T g, T m) { return g * m; }));
    });
  return out;
}

// ---- convolution ------------------------------------------------------------------------------

namespace {
// cols[c*K + k, n*Lc + t] = x[n, c, t*s + k - p] (0 outside), x [N, C, L].
template <class T>
TensorT<T> im2col(const T* x, int64_t N, int64_t C, int64_t L, int64_t K, int64_t s, int64_t p, int64_t Lc) {
  TensorT<T> cols(Shape{C * K, N * Lc});
  T* pc = cols.data();
  pfor(C * K, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(N * Lc, 1)), [&](int64_t b, int64_t e) {
    for (int64_t row = b; row < e; ++row) {
      int64_t c = row / K, k = row % K;
      T* dst = pc + row * N * Lc;
      for (int64_t n = 0; n < N; ++n) {
        const T* src = x + (n * C + c) * L;
        for (int64_t t = 0; t < Lc; ++t) {
          int64_t pos = t * s + k - p;
          dst[n * Lc + t] = (pos >= 0 && pos < L) ? src[pos] : T(0);
        }
      }
    }
  });
  return cols;
}
// Adjoint of im2col: x[n, c, t*s + k - p] += cols[c*K + k, n*Lc + t]. Parallel over c
// (disjoint output rows); within c the order is fixed.
template <class T>
void col2im(const T* cols, T* x, int64_t N, int64_t C, int64_t L, int64_t K, int64_t s, int64_t p, int64_t Lc) {
  std::fill(x, x + N * C * L, T(0));
  pfor(C, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(K * N * Lc, 1)), [&](int64_t b, int64_t e) {
    for (int64_t c = b; c < e; ++c)
      for (int64_t k = 0; k < K; ++k) {
        const T* src = cols + (c * K + k) * N * Lc;
        for (int64_t n = 0; n < N; ++n) {
          T* dst = x + (n * C + c) * L;
          for (int64_t t = 0; t < Lc; ++t) {
            int64_t pos = t * s + k - p;
            if (pos >= 0 && pos < L) dst[pos] += src[n * Lc + t];
          }
        }
      }
  });
}
// [N, C, L] <-> [C, N*L]
template <class T>
void ncl_to_cnl(const T* x, T* y, int64_t N, int64_t C, int64_t L) {
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c) std::copy(x + (n * C + c) * L, x + (n * C + c + 1) * L, y + (c * N + n) * L);
}
template <class T>
void cnl_to_ncl(const T* y, T* x, int64_t N, int64_t C, int64_t L) {
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c) std::copy(y + (c * N + n) * L, y + (c * N + n + 1) * L, x + (n * C + c) * L);
}
template <class T>
void check_conv(const char* op, const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, int64_t cin_w, int64_t cout,
                int stride, int padding) {
  if (x.dim() != 3) throw Error(fmt::format("{}: input must be [N, C, L], got {}", op, x.shape().str()));
  if (w.dim() != 3 || x.shape()[1] != cin_w)
    throw Error(fmt::format("{}: weight {} does not match input {}", op, w.shape().str(), x.shape().str()));
  if (b.defined() && (b.dim() != 1 || b.shape()[0] != cout))
    throw Error(fmt::format("{}: bias {} for {} output channels", op, b.shape().str(), cout));
  if (stride < 1 || padding < 0) throw Error(fmt::format("{}: stride {} / padding {} invalid", op, stride, padding));
}
// colsᵀ[(n·Lout + t), (c·K + k)] = x[n, c, t·stride - padding + k] (0 outside): im2col
// transposed, one row per output position (conv1d's layout).
template <class T>
TensorT<T> im2col_t(const T* x, int64_t N, int64_t Cin, int64_t L, int64_t K, int stride, int padding, int64_t Lout) {
  TensorT<T> cols(Shape{N * Lout, Cin * K});
  T* p = cols.data();
  // Rows (one per output position) are independent: split between threads.
  pfor(N * Lout, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(Cin * K, 1)), [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t n = r / Lout, t = r % Lout;
      T* row = p + r * Cin * K;
      const int64_t base = t * stride - padding;
      for (int64_t c = 0; c < Cin; ++c) {
        const T* xc = x + (n * Cin + c) * L;
        for (int64_t k = 0; k < K; ++k) {
          const int64_t s = base + k;
          row[c * K + k] = s >= 0 && s < L ? xc[s] : T(0);
        }
      }
    }
  });
  return cols;
}
}  // namespace

// conv1d as colsᵀ [N·Lout, Cin·K] (one row per output position: im2col transposed), so the
// forward is Y[Cout, N·Lout] = W[Cout, Cin·K] · cols — small_gemm(W, colsᵀ) when N·Lout is
// small (batch-1 inference of the UNet), otherwise Eigen over blocks of 64 weight rows.
//   dW = dY · colsᵀ,   dcolsᵀ = dYᵀ · W  (then scattered back to x),   db = Σ dY.
template <class T>
VarT<T> conv1d(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, int stride, int padding) {
  int64_t Cout = w.dim() == 3 ? w.shape()[0] : 0;
  check_conv("conv1d", x, w, b, w.dim() == 3 ? w.shape()[1] : -1, Cout, stride, padding);
  const int64_t N = x.shape()[0], Cin = x.shape()[1], L = x.shape()[2], K = w.shape()[2];
  if (L + 2 * padding < K)
    throw Error(fmt::format("conv1d: kernel {} longer than padded input {}", K, L + 2 * padding));
  const int64_t Lout = (L + 2 * padding - K) / stride + 1, P = N * Lout, CK = Cin * K;
  TensorT<T> cols = im2col_t(x.value().data(), N, Cin, L, K, stride, padding, Lout);
  TensorT<T> o(Shape{N, Cout, Lout});
  const T* pw = w.value().data();
  if (P <= kSmallGemmMaxN) {
    // C[m = co, j = n·Lout + t] lands at o[(n·Cout + co)·Lout + t]: strides differ per n.
    for (int64_t n = 0; n < N; ++n)
      small_gemm<T>(Cout, Lout, CK, pw, cols.data() + n * Lout * CK, o.data() + n * Cout * Lout, Lout, 1);
  } else {
    TensorT<T> y(Shape{Cout, P});
    const int64_t blocks = (Cout + 63) / 64;
    parallel_for(blocks, 1, [&](int64_t s, int64_t e) {
      const int64_t r0 = s * 64, r1 = std::min(Cout, e * 64);
      gemm_serial<T>(false, true, r1 - r0, P, CK, pw + r0 * CK, cols.data(), y.data() + r0 * P, false);
    });
    cnl_to_ncl(y.data(), o.data(), N, Cout, Lout);
  }
  if (b.defined())
    for (int64_t n = 0; n < N; ++n)
      for (int64_t co = 0; co < Cout; ++co) {
        const T bc = b.value()[co];
        T* r = o.data() + (n * Cout + co) * Lout;
        for (int64_t t = 0; t < Lout; ++t) r[t] += bc;
      }
  auto out = make_result(std::move(o), "conv1d", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([cols, N, Cin, L, K, Cout, Lout, stride, padding](NodeT<T>& n) {
      const int64_t P = N * Lout, CK = Cin * K;
      TensorT<T> g(Shape{Cout, P});  // dY as [Cout, N·Lout]
      ncl_to_cnl(n.grad.data(), g.data(), N, Cout, Lout);
      // Both products split C's rows between threads (gemm), which keeps every output's
      // summation order; the scatter back to x splits the batch (disjoint rows of gx).
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(Shape{Cout, Cin, K});
        gemm<T>(false, false, Cout, CK, P, g.data(), cols.data(), gw.data(), false);
        n.accumulate(1, std::move(gw));
      }
      if (n.input(0)->requires_grad) {
        TensorT<T> gc(Shape{P, CK});
        gemm<T>(true, false, P, CK, Cout, g.data(), n.input(1)->value.data(), gc.data(), false);
        TensorT<T> gx = TensorT<T>::zeros(Shape{N, Cin, L});
        pfor(N, std::max<int64_t>(1, internal::kElemGrain / std::max<int64_t>(Lout * CK, 1)), [&](int64_t b0, int64_t b1) {
          for (int64_t b = b0; b < b1; ++b)
            for (int64_t t = 0; t < Lout; ++t) {
              const T* row = gc.data() + (b * Lout + t) * CK;
              const int64_t base = t * stride - padding;
              for (int64_t c = 0; c < Cin; ++c) {
                T* xc = gx.data() + (b * Cin + c) * L;
                for (int64_t k = 0; k < K; ++k) {
                  const int64_t s = base + k;
                  if (s >= 0 && s < L) xc[s] += row[c * K + k];
                }
              }
            }
        });
        n.accumulate(0, std::move(gx));
      }
      if (n.input(2)->requires_grad) {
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
VarT<T> conv_transpose1d(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, int stride, int padding,
                         int output_padding) {
  int64_t Cout = w.dim() == 3 ? w.shape()[1] : 0;
  check_conv("conv_transpose1d", x, w, b, w.dim() == 3 ? w.shape()[0] : -1, Cout, stride, padding);
  if (output_padding < 0 || (output_padding > 0 && output_padding >= stride))
    throw Error(fmt::format("conv_transpose1d: output_padding {} must be smaller than stride {}", output_padding,
                              stride));
  int64_t N = x.shape()[0], Cin = x.shape()[1], L = x.shape()[2], K = w.shape()[2];
  int64_t Lout = (L - 1) * stride - 2 * padding + K + output_padding;
  if (Lout <= 0) throw Error(fmt::format("conv_transpose1d: output length {} <= 0", Lout));
  TensorT<T> x2(Shape{Cin, N * L});
  ncl_to_cnl(x.value().data(), x2.data(), N, Cin, L);
  TensorT<T> cols(Shape{Cout * K, N * L});
  gemm(true, false, Cout * K, N * L, Cin, w.value().data(), x2.data(), cols.data(), false);
  TensorT<T> o(Shape{N, Cout, Lout});
  col2im(cols.data(), o.data(), N, Cout, Lout, K, stride, padding, L);
  if (b.defined())
    for (int64_t n = 0; n < N; ++n)
      for (int64_t c = 0; c < Cout; ++c) {
        T bc = b.value()[c];
        T* r = o.data() + (n * Cout + c) * Lout;
        for (int64_t t = 0; t < Lout; ++t) r[t] += bc;
      }
  auto out = make_result(std::move(o), "conv_transpose1d", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([N, Cin, L, K, Cout, Lout, stride, padding, x2](NodeT<T>& n) {
      TensorT<T> gcols = im2col(n.grad.data(), N, Cout, Lout, K, stride, padding, L);
      if (n.input(0)->requires_grad) {
        TensorT<T> gx2(Shape{Cin, N * L});
        gemm(false, false, Cin, N * L, Cout * K, n.input(1)->value.data(), gcols.data(), gx2.data(), false);
        TensorT<T> gx(n.input(0)->value.shape());
        cnl_to_ncl(gx2.data(), gx.data(), N, Cin, L);
        n.accumulate(0, std::move(gx));
      }
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(n.input(1)->value.shape());
        gemm(false, true, Cin, Cout * K, N * L, x2.data(), gcols.data(), gw.data(), false);
        n.accumulate(1, std::move(gw));
      }
      if (n.input(2)->requires_grad) {
        TensorT<T> gb = TensorT<T>::zeros(Shape{Cout});
        for (int64_t i = 0; i < N; ++i)
          for (int64_t c = 0; c < Cout; ++c) {
            const T* r = n.grad.data() + (i * Cout + c) * Lout;
            T s = 0;
            for (int64_t t = 0; t < Lout; ++t) s += r[t];
            gb[c] += s;
          }
        n.accumulate(2, std::move(gb));
      }
    });
  return out;
}

// ---- attention ------------------------------------------------------------------------------

template <class T>
VarT<T> attention(const VarT<T>& q, const VarT<T>& k, const VarT<T>& v, const MaskTensor& mask) {
  const Shape &sq = q.shape(), &sk = k.shape(), &sv = v.shape();
  if (sq.dim() != 4 || sk.dim() != 4 || sv.dim() != 4 || sq[0] != sk[0] || sq[1] != sk[1] || sq[3] != sk[3] ||
      sv[0] != sk[0] || sv[1] != sk[1] || sv[2] != sk[2])
    throw Error(fmt::format("attention: q {}, k {}, v {} are not [B, H, Lq, d], [B, H, Lk, d], [B, H, Lk, dv]",
                            sq.str(), sk.str(), sv.str()));
  int64_t B = sq[0], H = sq[1], Lq = sq[2], d = sq[3], Lk = sk[2], dv = sv[3];
  if (mask.defined() && (mask.dim() != 2 || mask.shape()[0] != B || mask.shape()[1] != Lk))
    throw Error(fmt::format("attention: key padding mask {} for batch {} and {} keys", mask.shape().str(), B, Lk));
  T scale = T(1) / std::sqrt(static_cast<T>(d));
  TensorT<T> P(Shape{B, H, Lq, Lk}), o(Shape{B, H, Lq, dv});
  const T* pq = q.value().data();
  const T* pk = k.value().data();
  const T* pv = v.value().data();
  pfor(B * H, 1, [&](int64_t s, int64_t e) {
    for (int64_t bh = s; bh < e; ++bh) {
      int64_t bi = bh / H;
      T* S = P.data() + bh * Lq * Lk;
      gemm(false, true, Lq, Lk, d, pq + bh * Lq * d, pk + bh * Lk * d, S, false);
      const uint8_t* m = mask.defined() ? mask.data() + bi * Lk : nullptr;
      for (int64_t i = 0; i < Lq; ++i) {
        T* row = S + i * Lk;
        T mx = -std::numeric_limits<T>::infinity();
        for (int64_t j = 0; j < Lk; ++j) {
          row[j] *= scale;
          if (!(m && m[j]) && row[j] > mx) mx = row[j];
        }
        if (mx == -std::numeric_limits<T>::infinity()) {  // every key is padding
          std::fill(row, row + Lk, T(0));
          continue;
        }
        T z = 0;
        for (int64_t j = 0; j < Lk; ++j) {
          row[j] = (m && m[j]) ? T(0) : std::exp(row[j] - mx);
          z += row[j];
        }
        for (int64_t j = 0; j < Lk; ++j) row[j] /= z;
      }
      gemm(false, false, Lq, dv, Lk, S, pv + bh * Lk * dv, o.data() + bh * Lq * dv, false);
    }
  });
  auto out = make_result(std::move(o), "attention", {&q, &k, &v});
  if (out.requires_grad())
    out.node()->backward.set([P, B, H, Lq, Lk, d, dv, scale](NodeT<T>& n) {
      const T* pq = n.input(0)->value.data();
      const T* pk = n.input(1)->value.data();
      const T* pv = n.input(2)->value.data();
      const T* g = n.grad.data();
      TensorT<T> gq(n.input(0)->value.shape()), gk(n.input(1)->value.shape()), gv(n.input(2)->value.shape());
      TensorT<T> dS(Shape{B, H, Lq, Lk});
      pfor(B * H, 1, [&](int64_t s, int64_t e) {
        for (int64_t bh = s; bh < e; ++bh) {
          const T* Pb = P.data() + bh * Lq * Lk;
          const T* gb = g + bh * Lq * dv;
          T* dSb = dS.data() + bh * Lq * Lk;
          gemm(true, false, Lk, dv, Lq, Pb, gb, gv.data() + bh * Lk * dv, false);   // dv = P^T dO
          gemm(false, true, Lq, Lk, dv, gb, pv + bh * Lk * dv, dSb, false);         // dP = dO v^T
          for (int64_t i = 0; i < Lq; ++i) {
            T* r = dSb + i * Lk;
            const T* p = Pb + i * Lk;
            T dot = 0;
            for (int64_t j = 0; j < Lk; ++j) dot += r[j] * p[j];
            for (int64_t j = 0; j < Lk; ++j) r[j] = p[j] * (r[j] - dot) * scale;
          }
          gemm(false, false, Lq, d, Lk, dSb, pk + bh * Lk * d, gq.data() + bh * Lq * d, false);  // dq = dS k
          gemm(true, false, Lk, d, Lq, dSb, pq + bh * Lq * d, gk.data() + bh * Lk * d, false);   // dk = dS^T q
        }
      });
      n.accumulate(0, std::move(gq));
      n.accumulate(1, std::move(gk));
      n.accumulate(2, std::move(gv));
    });
  return out;
}

#define DQ_INST(T)                                                                                                   \
  template VarT<T> matmul<T>(const VarT<T>&, const VarT<T>&);                                                        \
  template VarT<T> linear<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&);                                        \
  template VarT<T> softmax<T>(const VarT<T>&);                                                                       \
  template VarT<T> log_softmax<T>(const VarT<T>&);                                                                   \
  template VarT<T> cross_entropy<T>(const VarT<T>&, const IndexTensor&);                                             \
  template VarT<T> mse_loss<T>(const VarT<T>&, const VarT<T>&);                                                      \
  template VarT<T> l1_loss<T>(const VarT<T>&, const VarT<T>&);                                                       \
  template VarT<T> layer_norm<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, double);                            \
  template VarT<T> group_norm<T>(const VarT<T>&, int, const VarT<T>&, const VarT<T>&, double);                       \
  template VarT<T> batch_norm<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, TensorT<T>&, TensorT<T>&, bool,     \
                                 double, double);                                                                    \
  template VarT<T> dropout<T>(const VarT<T>&, double, Rng&, bool);                                                   \
  template VarT<T> conv1d<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, int, int);                              \
  template VarT<T> conv_transpose1d<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, int, int, int);               \
  template VarT<T> attention<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, const MaskTensor&);
DQ_INST(float)
DQ_INST(double)

}  // namespace dq::ag
