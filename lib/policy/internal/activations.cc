// fast_mish: forward and backward.
//   mish(x) = x · w,  w = tanh(softplus(x)) = n / (n + 2),  n = eˣ (eˣ + 2)
//   mish'(x) = w + x · dw/dx,  dw/dx = 4 eˣ (eˣ + 1) / (n + 2)²
// x is clamped at 20 inside the exponential (w = 1 to float precision beyond that).
#include <algorithm>

#include <Eigen/Core>

#include "core/parallel.h"
#include "policy/ops.h"

namespace dq::policy {
namespace {
constexpr int64_t kElems = 1 << 14;
template <class F>
void chunks(int64_t n, F f) {
  int64_t k = (n + kElems - 1) / kElems;
  if (k <= 1) {
    if (n > 0) f(0, n);
    return;
  }
  parallel_for(k, 1, [&](int64_t s, int64_t e) {
    for (int64_t c = s; c < e; ++c) f(c * kElems, std::min(n, (c + 1) * kElems));
  });
}
template <class T>
using Arr = Eigen::Array<T, Eigen::Dynamic, 1>;
template <class T>
using CMap = Eigen::Map<const Arr<T>>;
template <class T>
using MMap = Eigen::Map<Arr<T>>;
}  // namespace

template <class T>
ag::VarT<T> fast_mish(const ag::VarT<T>& x) {
  const int64_t n = x.numel();
  TensorT<T> o(x.shape());
  const T* px = x.value().data();
  T* po = o.data();
  chunks(n, [&](int64_t s, int64_t e) {
    CMap<T> a(px + s, e - s);
    Arr<T> ex = a.min(T(20)).exp();
    Arr<T> nn = ex * (ex + T(2));
    MMap<T>(po + s, e - s) = a * nn / (nn + T(2));
  });
  auto out = ag::make_result(std::move(o), "fast_mish", {&x});
  if (out.requires_grad())
    out.node()->backward.set([n](ag::NodeT<T>& node) {
      TensorT<T> gx(node.input(0)->value.shape());
      const T* px = node.input(0)->value.data();
      const T* pg = node.grad.data();
      T* pgx = gx.data();
      chunks(n, [&](int64_t s, int64_t e) {
        CMap<T> a(px + s, e - s);
        Arr<T> ex = a.min(T(20)).exp();
        Arr<T> nn = ex * (ex + T(2));
        Arr<T> d = nn + T(2);
        Arr<T> w = nn / d;
        Arr<T> dw = T(4) * ex * (ex + T(1)) / (d * d);
        MMap<T>(pgx + s, e - s) = CMap<T>(pg + s, e - s) * (w + a * dw);
      });
      node.accumulate(0, std::move(gx));
    });
  return out;
}

template ag::VarT<float> fast_mish<float>(const ag::VarT<float>&);
template ag::VarT<double> fast_mish<double>(const ag::VarT<double>&);

}  // namespace dq::policy
