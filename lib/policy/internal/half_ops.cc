// Forward-only conv1d / linear with half-precision weights (see ops.h). The kernel is the
// small-N dot-product kernel of small_gemm.h with the weight rows converted from half to
// float 16 at a time (vcvtph2ps) as they stream in.
#include <algorithm>

#include <fmt/format.h>

#if defined(__F16C__) && defined(__AVX512F__)
#include <immintrin.h>
#define DQ_HAVE_HALF 1
#else
#define DQ_HAVE_HALF 0
#endif

#include "core/error.h"
#include "core/parallel.h"
#include "policy/ops.h"

namespace dq::policy {

bool half_supported() { return DQ_HAVE_HALF; }

#if DQ_HAVE_HALF
namespace {

inline float hsum(__m512 v) { return _mm512_reduce_add_ps(v); }
inline __m512 load_h(const uint16_t* p) { return _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); }
inline float h2f(uint16_t h) { return _cvtsh_ss(h); }

// C[m·cs_m + j·cs_n] = Σ_k A[m, k] Bt[j, k] for rows [m0, m1).
void rows_h(int64_t m0, int64_t m1, int64_t n, int64_t K, const uint16_t* A, const float* Bt, float* C, int64_t cs_m,
            int64_t cs_n) {
  const int64_t Kv = K / 16 * 16;
  auto dot = [&](const uint16_t* a, const float* b) {
    __m512 acc = _mm512_setzero_ps();
    for (int64_t k = 0; k < Kv; k += 16) acc = _mm512_fmadd_ps(load_h(a + k), _mm512_loadu_ps(b + k), acc);
    float s = hsum(acc);
    for (int64_t k = Kv; k < K; ++k) s += h2f(a[k]) * b[k];
    return s;
  };
  int64_t m = m0;
  for (; m + 4 <= m1; m += 4) {
    const uint16_t* a0 = A + m * K;
    int64_t j = 0;
    for (; j + 4 <= n; j += 4) {
      const float* b0 = Bt + j * K;
      __m512 acc[4][4];
      for (auto& r : acc)
        for (auto& c : r) c = _mm512_setzero_ps();
      for (int64_t k = 0; k < Kv; k += 16) {
        __m512 a[4], b[4];
        for (int r = 0; r < 4; ++r) a[r] = load_h(a0 + r * K + k);
        for (int c = 0; c < 4; ++c) b[c] = _mm512_loadu_ps(b0 + c * K + k);
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) acc[r][c] = _mm512_fmadd_ps(a[r], b[c], acc[r][c]);
      }
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) {
          float s = hsum(acc[r][c]);
          for (int64_t k = Kv; k < K; ++k) s += h2f(a0[r * K + k]) * b0[c * K + k];
          C[(m + r) * cs_m + (j + c) * cs_n] = s;
        }
    }
    for (; j < n; ++j)
      for (int r = 0; r < 4; ++r) C[(m + r) * cs_m + j * cs_n] = dot(a0 + r * K, Bt + j * K);
  }
  for (; m < m1; ++m)
    for (int64_t j = 0; j < n; ++j) C[m * cs_m + j * cs_n] = dot(A + m * K, Bt + j * K);
}

void gemm_h(int64_t M, int64_t n, int64_t K, const uint16_t* A, const float* Bt, float* C, int64_t cs_m, int64_t cs_n) {
  constexpr int64_t kBlock = 32;
  int64_t blocks = (M + kBlock - 1) / kBlock;
  auto run = [&](int64_t s, int64_t e) {
    for (int64_t b = s; b < e; ++b) rows_h(b * kBlock, std::min(M, (b + 1) * kBlock), n, K, A, Bt, C, cs_m, cs_n);
  };
  if (M * n * K < (int64_t(1) << 16)) run(0, blocks);
  else parallel_for(blocks, 1, run);
}

}  // namespace
#endif

HalfMatrix to_half(const Tensor& w) {
  if (!half_supported()) throw Error("half-precision weights need a build with F16C and AVX-512");
  HalfMatrix h;
  h.rows = w.dim() ? w.size(0) : 1;
  h.cols = h.rows ? w.numel() / h.rows : 0;
  h.data.resize(w.numel());
#if DQ_HAVE_HALF
  for (int64_t i = 0; i < w.numel(); ++i) h.data[i] = _cvtss_sh(w[i], _MM_FROUND_TO_NEAREST_INT);
#endif
  return h;
}

Tensor conv1d_half(const Tensor& x, const HalfMatrix& w, int64_t K, const Tensor* bias, int stride, int padding) {
  if (x.dim() != 3 || K < 1 || w.cols != x.size(1) * K || (bias && bias->numel() != w.rows))
    throw Error(fmt::format("conv1d_half: input {} for a [{}, {}] weight with kernel {}", x.shape().str(), w.rows,
                            w.cols, K));
  const int64_t N = x.size(0), Cin = x.size(1), L = x.size(2), Cout = w.rows, CK = w.cols;
  const int64_t Lout = (L + 2 * padding - K) / stride + 1;
  Tensor o(Shape{N, Cout, Lout});
#if DQ_HAVE_HALF
  Tensor cols(Shape{Lout, CK});
  for (int64_t n = 0; n < N; ++n) {
    const float* xn = x.data() + n * Cin * L;
    for (int64_t t = 0; t < Lout; ++t) {
      float* row = cols.data() + t * CK;
      int64_t base = t * stride - padding;
      for (int64_t c = 0; c < Cin; ++c)
        for (int64_t k = 0; k < K; ++k) {
          int64_t s = base + k;
          row[c * K + k] = s >= 0 && s < L ? xn[c * L + s] : 0.0f;
        }
    }
    float* on = o.data() + n * Cout * Lout;
    gemm_h(Cout, Lout, CK, w.data.data(), cols.data(), on, Lout, 1);
    if (bias)
      for (int64_t co = 0; co < Cout; ++co)
        for (int64_t t = 0; t < Lout; ++t) on[co * Lout + t] += (*bias)[co];
  }
#endif
  return o;
}

Tensor linear_half(const Tensor& x, const HalfMatrix& w, const Tensor* bias) {
  if (x.dim() < 1 || x.shape()[-1] != w.cols || (bias && bias->numel() != w.rows))
    throw Error(fmt::format("linear_half: input {} for a [{}, {}] weight", x.shape().str(), w.rows, w.cols));
  const int64_t R = x.numel() / std::max<int64_t>(w.cols, 1);
  Shape so = x.shape();
  so[-1] = w.rows;
  Tensor o(so);
#if DQ_HAVE_HALF
  gemm_h(w.rows, R, w.cols, w.data.data(), x.data(), o.data(), 1, w.rows);
  if (bias)
    for (int64_t r = 0; r < R; ++r)
      for (int64_t j = 0; j < w.rows; ++j) o[r * w.rows + j] += (*bias)[j];
#endif
  return o;
}

}  // namespace dq::policy
