// Forward-only conv1d / linear with half-precision weights (see half.h). The weights are kept
// in 16-row panels (k-major inside a panel); the kernel converts a panel's 16 weights of one k
// to float (vcvtph2ps) and multiplies them with broadcast inputs into a register tile (outer
// products, no horizontal sums): 32 rows x 10 columns under AVX-512, 16 x 6 under AVX2.
#include <algorithm>
#include <utility>

#include <fmt/format.h>

// AVX-512: a panel's 16 weights of one k are one vector. AVX2 + FMA: two vectors of 8.
#if defined(__F16C__) && defined(__AVX512F__)
#include <immintrin.h>
#define DQ_HAVE_HALF 1
#define DQ_HALF_AVX512 1
#elif defined(__F16C__) && defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#define DQ_HAVE_HALF 1
#define DQ_HALF_AVX512 0
#else
#define DQ_HAVE_HALF 0
#endif

#include "core/error.h"
#include "core/parallel.h"
#include "autograd/half.h"

namespace dq::ag {

bool half_supported() { return DQ_HAVE_HALF; }

#if DQ_HAVE_HALF
namespace {

#if DQ_HALF_AVX512
inline __m512 load_h(const uint16_t* p) { return _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); }

// One register tile of C = A · B: NP panels of 16 weight rows (NP = 1 or 2) by NJ columns.
// A panel holds its 16 rows k-major (16 halves per k), so each k converts one or two vectors
// of weights and multiplies them by NJ broadcast inputs: 2·NJ FMAs per 2 conversions, no
// horizontal sums. out[(pp·NJ + j)·16 + r] = Σ_k A[16·pp + r, k] · b[j][k].
template <int NP, int NJ>
void tile(const uint16_t* panel, int64_t K, const float* const* b, float* out) {
  __m512 acc[NP][NJ];
  for (auto& row : acc)
    for (auto& v : row) v = _mm512_setzero_ps();
  for (int64_t k = 0; k < K; ++k) {
    __m512 a[NP];
    for (int pp = 0; pp < NP; ++pp) a[pp] = load_h(panel + pp * 16 * K + 16 * k);
    for (int j = 0; j < NJ; ++j) {
      __m512 bj = _mm512_set1_ps(b[j][k]);
      for (int pp = 0; pp < NP; ++pp) acc[pp][j] = _mm512_fmadd_ps(a[pp], bj, acc[pp][j]);
    }
  }
  for (int pp = 0; pp < NP; ++pp)
    for (int j = 0; j < NJ; ++j) _mm512_storeu_ps(out + (pp * NJ + j) * 16, acc[pp][j]);
}

constexpr int kTileCols = 10;  // 2 panels x 10 columns: 20 accumulators of the 32 registers
constexpr int kTilePanels = 2;
#else
inline __m256 load_h8(const uint16_t* p) { return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); }

// The AVX2 tile: one panel of 16 rows (two vectors of 8 per k) by NJ columns, the same
// out layout as above (NP = 1). 2·NJ accumulators + 2 weights + 1 broadcast of 16 registers.
template <int NP, int NJ>
void tile(const uint16_t* panel, int64_t K, const float* const* b, float* out) {
  static_assert(NP == 1, "the AVX2 tile is one panel wide");
  __m256 acc[NJ][2];
  for (auto& v : acc) v[0] = v[1] = _mm256_setzero_ps();
  for (int64_t k = 0; k < K; ++k) {
    const __m256 a0 = load_h8(panel + 16 * k), a1 = load_h8(panel + 16 * k + 8);
    for (int j = 0; j < NJ; ++j) {
      const __m256 bj = _mm256_broadcast_ss(b[j] + k);
      acc[j][0] = _mm256_fmadd_ps(a0, bj, acc[j][0]);
      acc[j][1] = _mm256_fmadd_ps(a1, bj, acc[j][1]);
    }
  }
  for (int j = 0; j < NJ; ++j) {
    _mm256_storeu_ps(out + j * 16, acc[j][0]);
    _mm256_storeu_ps(out + j * 16 + 8, acc[j][1]);
  }
}

constexpr int kTileCols = 6;  // 6 columns x 2 vectors: 12 accumulators of the 16 registers
constexpr int kTilePanels = 1;
#endif

template <int NP, int... J>
void tile_dispatch(int nj, const uint16_t* panel, int64_t K, const float* const* b, float* out,
                   std::integer_sequence<int, J...>) {
  ((nj == J + 1 ? tile<NP, J + 1>(panel, K, b, out) : void()), ...);
}

// C[m·cs_m + j·cs_n] = Σ_k A[m, k] Bt[j, k] for the M rows of A (panel layout) and n columns.
void gemm_h(const HalfMatrix& A, int64_t n, const float* Bt, float* C, int64_t cs_m, int64_t cs_n) {
  const int64_t M = A.rows, K = A.cols, panels = (M + 15) / 16;
  const int64_t pairs = (panels + kTilePanels - 1) / kTilePanels;  // groups of kTilePanels panels
  auto run = [&](int64_t s, int64_t e) {
    float tmp[kTilePanels * kTileCols * 16];
    const float* b[kTileCols];
    for (int64_t q = s; q < e; ++q) {
      const int64_t p0 = kTilePanels * q;
      const int np = static_cast<int>(std::min<int64_t>(kTilePanels, panels - p0));
      const uint16_t* panel = A.data.data() + p0 * 16 * K;
      for (int64_t j = 0; j < n; j += kTileCols) {
        const int nj = static_cast<int>(std::min<int64_t>(kTileCols, n - j));
        for (int jj = 0; jj < nj; ++jj) b[jj] = Bt + (j + jj) * K;
#if DQ_HALF_AVX512
        if (np == 2) tile_dispatch<2>(nj, panel, K, b, tmp, std::make_integer_sequence<int, kTileCols>{});
        else
#endif
          tile_dispatch<1>(nj, panel, K, b, tmp, std::make_integer_sequence<int, kTileCols>{});
        for (int pp = 0; pp < np; ++pp)
          for (int jj = 0; jj < nj; ++jj)
            for (int r = 0; r < 16; ++r) {
              const int64_t row = (p0 + pp) * 16 + r;
              if (row < M) C[row * cs_m + (j + jj) * cs_n] = tmp[(pp * nj + jj) * 16 + r];
            }
      }
    }
  };
  if (M * n * K < (int64_t(1) << 16)) run(0, pairs);
  else parallel_for(pairs, 1, run);
}

}  // namespace
#endif

HalfMatrix to_half(const Tensor& w) {
  if (!half_supported()) throw Error("half-precision weights need a build with F16C and AVX2/FMA or AVX-512");
  HalfMatrix h;
  h.rows = w.dim() ? w.size(0) : 1;
  h.cols = h.rows ? w.numel() / h.rows : 0;
  // 16-row panels, k-major; the last panel's missing rows are zeros.
  h.data.assign(static_cast<size_t>((h.rows + 15) / 16 * 16 * h.cols), 0);
#if DQ_HAVE_HALF
  for (int64_t r = 0; r < h.rows; ++r)
    for (int64_t k = 0; k < h.cols; ++k)
      h.data[(r / 16) * 16 * h.cols + 16 * k + r % 16] = _cvtss_sh(w[r * h.cols + k], _MM_FROUND_TO_NEAREST_INT);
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
    gemm_h(w, Lout, cols.data(), on, Lout, 1);
    if (bias)
      for (int64_t co = 0; co < Cout; ++co)
        for (int64_t t = 0; t < Lout; ++t) on[co * Lout + t] += (*bias)[co];
  }
#else
  (void)N, (void)Cin, (void)L, (void)Cout, (void)CK;
  throw Error("conv1d_half: this build has no F16C with AVX2/FMA or AVX-512 (half_supported() is false)");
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
  gemm_h(w, R, x.data(), o.data(), 1, w.rows);
  if (bias)
    for (int64_t r = 0; r < R; ++r)
      for (int64_t j = 0; j < w.rows; ++j) o[r * w.rows + j] += (*bias)[j];
#else
  (void)R;
  throw Error("linear_half: this build has no F16C with AVX2/FMA or AVX-512 (half_supported() is false)");
#endif
  return o;
}

}  // namespace dq::ag
