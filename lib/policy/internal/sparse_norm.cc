// Batch normalisation over the active sites of a sparse tensor (features [N, C], row-major),
// optionally fused with ReLU: forward and backward side by side.
//
// Per-channel sums are taken over fixed chunks of rows (independent of the thread count),
// each chunk in double, and the chunk partials are added in chunk order, so the result is
// deterministic and the same for any number of threads. Statistics and running-average
// updates follow PyTorch: batch (biased) variance for normalisation, unbiased variance in
// the running average, new = (1 - momentum) · old + momentum · batch. Under a BatchNormSync
// the sums are added over processes before they are used (policy/sparse.h).
#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "core/parallel.h"
#include "policy/sparse.h"

namespace dq::policy {
namespace {

using ag::NodeT;
using ag::VarT;

constexpr int64_t kRows = 1024;

// Per-chunk per-channel sums of f(row, c) -> (a, b), then reduced in chunk order.
template <class F>
void channel_sums(int64_t N, int64_t C, F f, std::vector<double>& sa, std::vector<double>& sb) {
  int64_t chunks = (N + kRows - 1) / kRows;
  std::vector<double> part(chunks * 2 * C, 0.0);
  parallel_for(chunks, 1, [&](int64_t s, int64_t e) {
    for (int64_t k = s; k < e; ++k) {
      double* pa = part.data() + k * 2 * C;
      double* pb = pa + C;
      for (int64_t i = k * kRows; i < std::min(N, (k + 1) * kRows); ++i) f(i, pa, pb);
    }
  });
  sa.assign(C, 0.0);
  sb.assign(C, 0.0);
  for (int64_t k = 0; k < chunks; ++k)
    for (int64_t c = 0; c < C; ++c) {
      sa[c] += part[k * 2 * C + c];
      sb[c] += part[k * 2 * C + C + c];
    }
}

template <class F>
void rows(int64_t N, F f) {
  int64_t chunks = (N + kRows - 1) / kRows;
  parallel_for(chunks, 1, [&](int64_t s, int64_t e) {
    for (int64_t k = s; k < e; ++k)
      for (int64_t i = k * kRows; i < std::min(N, (k + 1) * kRows); ++i) f(i);
  });
}

thread_local const BatchNormSync* t_sync = nullptr;

}  // namespace

BatchNormSync::BatchNormSync(Sum sum, bool contributes)
    : sum_(std::move(sum)), contributes_(contributes), previous_(t_sync) {
  t_sync = this;
}
BatchNormSync::~BatchNormSync() { t_sync = previous_; }
const BatchNormSync* BatchNormSync::current() { return t_sync; }
void BatchNormSync::sum(double* data, int64_t n) const {
  if (!contributes_) std::fill(data, data + n, 0.0);
  sum_(data, n);
}

template <class T>
VarT<T> sparse_batch_norm(const VarT<T>& x, const VarT<T>& w, const VarT<T>& b, TensorT<T>& running_mean,
                          TensorT<T>& running_var, bool training, double momentum, double eps, bool relu) {
  if (x.dim() != 2) throw Error(fmt::format("sparse_batch_norm: features must be [N, C], got {}", x.shape().str()));
  const int64_t N = x.size(0), C = x.size(1);
  if (running_mean.numel() != C || running_var.numel() != C || !w.defined() || !b.defined() || w.numel() != C ||
      b.numel() != C)
    throw Error(fmt::format("sparse_batch_norm: parameters/statistics do not match {} channels", C));
  const BatchNormSync* sync = training ? BatchNormSync::current() : nullptr;
  const T* px = x.value().data();
  TensorT<T> scale(Shape{C}), shift(Shape{C}), rstd(Shape{C}), mean(Shape{C});
  double Ng = static_cast<double>(N);  // sites over all processes
  if (training) {
    std::vector<double> s1, s2;
    channel_sums(N, C, [&](int64_t i, double* a, double*) {
      const T* r = px + i * C;
      for (int64_t c = 0; c < C; ++c) a[c] += r[c];
    }, s1, s2);
    if (sync) {
      std::vector<double> buf(C + 1);
      buf[0] = Ng;
      std::copy(s1.begin(), s1.end(), buf.begin() + 1);
      sync->sum(buf.data(), C + 1);
      Ng = buf[0];
      std::copy(buf.begin() + 1, buf.end(), s1.begin());
    }
    if (Ng < 2) throw Error(fmt::format("sparse_batch_norm: training needs at least 2 sites, got {}", Ng));
    std::vector<double> m(C);
    for (int64_t c = 0; c < C; ++c) m[c] = s1[c] / Ng;
    channel_sums(N, C, [&](int64_t i, double* a, double*) {
      const T* r = px + i * C;
      for (int64_t c = 0; c < C; ++c) {
        double d = r[c] - m[c];
        a[c] += d * d;
      }
    }, s1, s2);
    if (sync) sync->sum(s1.data(), C);
    for (int64_t c = 0; c < C; ++c) {
      double v = s1[c] / Ng;
      running_mean[c] = static_cast<T>((1 - momentum) * running_mean[c] + momentum * m[c]);
      running_var[c] = static_cast<T>((1 - momentum) * running_var[c] + momentum * s1[c] / (Ng - 1));
      mean[c] = static_cast<T>(m[c]);
      rstd[c] = static_cast<T>(1 / std::sqrt(v + eps));
    }
  } else {
    for (int64_t c = 0; c < C; ++c) {
      mean[c] = running_mean[c];
      rstd[c] = static_cast<T>(1 / std::sqrt(double(running_var[c]) + eps));
    }
  }
  const T* pw = w.value().data();
  const T* pb = b.value().data();
  for (int64_t c = 0; c < C; ++c) {
    scale[c] = rstd[c] * pw[c];
    shift[c] = pb[c] - mean[c] * scale[c];
  }
  TensorT<T> o(x.shape());
  T* po = o.data();
  rows(N, [&](int64_t i) {
    const T* r = px + i * C;
    T* q = po + i * C;
    for (int64_t c = 0; c < C; ++c) q[c] = r[c] * scale[c] + shift[c];
    if (relu)
      for (int64_t c = 0; c < C; ++c) q[c] = q[c] > 0 ? q[c] : T(0);
  });
  auto out = ag::make_result(std::move(o), relu ? "sparse_batch_norm_relu" : "sparse_batch_norm", {&x, &w, &b});
  if (out.requires_grad())
    out.node()->backward.set([mean, rstd, scale, N, Ng, C, training, relu, synced = sync != nullptr,
                              stand_in = sync && !sync->contributes()](NodeT<T>& n) {
      const T* px = n.input(0)->value.data();
      const T* py = n.value.data();
      const T* pg = n.grad.data();
      // g' = dL/d(pre-ReLU output); xhat = (x - mean) * rstd.
      auto grad_at = [&](int64_t k) { return relu && !(py[k] > 0) ? T(0) : pg[k]; };
      std::vector<double> sg, sgx;
      channel_sums(N, C, [&](int64_t i, double* a, double* bb) {
        for (int64_t c = 0; c < C; ++c) {
          int64_t k = i * C + c;
          double g = grad_at(k);
          a[c] += g;
          bb[c] += g * (double(px[k]) - mean[c]) * rstd[c];
        }
      }, sg, sgx);
      // w and b get this process's sums; x's gradient needs the sums over all processes.
      std::vector<double> all;
      if (synced) {
        const BatchNormSync* sync = BatchNormSync::current();
        if (!sync) throw Error("sparse_batch_norm: backward outside the BatchNormSync of its forward pass");
        all.resize(2 * C);
        std::copy(sg.begin(), sg.end(), all.begin());
        std::copy(sgx.begin(), sgx.end(), all.begin() + C);
        sync->sum(all.data(), 2 * C);
      }
      if (stand_in) {  // rows that are not part of the batch: no gradient at all
        std::fill(sg.begin(), sg.end(), 0.0);
        std::fill(sgx.begin(), sgx.end(), 0.0);
      }
      if (n.input(1)->requires_grad) {
        TensorT<T> gw(Shape{C});
        for (int64_t c = 0; c < C; ++c) gw[c] = static_cast<T>(sgx[c]);
        n.accumulate(1, std::move(gw));
      }
      if (n.input(2)->requires_grad) {
        TensorT<T> gb(Shape{C});
        for (int64_t c = 0; c < C; ++c) gb[c] = static_cast<T>(sg[c]);
        n.accumulate(2, std::move(gb));
      }
      if (n.input(0)->requires_grad) {
        TensorT<T> gx(Shape{N, C});
        T* pgx = gx.data();
        std::vector<T> mg(C), mgx(C);
        for (int64_t c = 0; c < C; ++c) {
          mg[c] = static_cast<T>((synced ? all[c] : sg[c]) / Ng);
          mgx[c] = static_cast<T>((synced ? all[C + c] : sgx[c]) / Ng);
        }
        rows(N, [&](int64_t i) {
          for (int64_t c = 0; c < C; ++c) {
            int64_t k = i * C + c;
            T g = grad_at(k);
            if (stand_in) {
              pgx[k] = T(0);
            } else if (training) {
              T xh = (px[k] - mean[c]) * rstd[c];
              pgx[k] = scale[c] * (g - mg[c] - xh * mgx[c]);
            } else {
              pgx[k] = scale[c] * g;
            }
          }
        });
        n.accumulate(0, std::move(gx));
      }
    });
  return out;
}

#define DQ_INSTANTIATE(T)                                                                                     \
  template VarT<T> sparse_batch_norm<T>(const VarT<T>&, const VarT<T>&, const VarT<T>&, TensorT<T>&, TensorT<T>&, \
                                        bool, double, double, bool);
DQ_INSTANTIATE(float)
DQ_INSTANTIATE(double)
#undef DQ_INSTANTIATE

}  // namespace dq::policy
