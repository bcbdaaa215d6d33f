// dq/autograd: the engine's dense matrix-product kernels on raw row-major pointers — the one
// GEMM that every op uses (matmul, linear, conv1d, conv_transpose1d, attention) and that ops
// built on top of the engine use too (lib/policy's sparse convolution).
//
//   gemm_serial   C[M, N] (+)= op(A) op(B) through Eigen, on the calling thread.
//   gemm          the same, C's rows split over the pool when the product is large enough
//                 (≥ 8 MFLOP and ≥ 64 rows); every output's summation order is that of
//                 gemm_serial's Eigen product on the row block.
//   small_gemm    C = A · Btᵀ for few columns (n ≤ kSmallGemmMaxN), without packing: Eigen packs
//                 A on every call, which dominates when n is a few tens (UNet and FiLM layers at
//                 batch 1); here A is streamed once per block of rows and each output is a
//                 register-blocked dot product over K with the target's native vectors (4 × 4
//                 blocks of 64-byte vectors on AVX-512, 2 × 4 of 32-byte ones on AVX2). Rows
//                 split between threads in fixed blocks and the summation order is fixed, so the
//                 result does not depend on the thread count.
//
// op(A) is [M, K] (A stored [K, M] when ta), op(B) is [K, N] (B stored [N, K] when tb).
// Thread safety: reentrant; gemm and small_gemm may use core's pool (parallel_for).
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstring>

#include <Eigen/Core>

#include "core/parallel.h"

namespace dq::ag {

namespace gemm_detail {
template <class T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Rows [m0, m1) of C.
template <class T>
void rows(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const T* A, const T* B, T* C, bool accumulate,
          int64_t m0, int64_t m1) {
  using CMap = Eigen::Map<const Mat<T>>;
  using MMap = Eigen::Map<Mat<T>>;
  CMap a(A, ta ? K : M, ta ? M : K);
  CMap b(B, tb ? N : K, tb ? K : N);
  MMap c(C + m0 * N, m1 - m0, N);
  const int64_t m = m1 - m0;
  auto run = [&](const auto& x, const auto& y) {
    if (accumulate) c.noalias() += x * y;
    else c.noalias() = x * y;
  };
  if (!ta && !tb) run(a.middleRows(m0, m), b);
  else if (!ta && tb) run(a.middleRows(m0, m), b.transpose());
  else if (ta && !tb) run(a.middleCols(m0, m).transpose(), b);
  else run(a.middleCols(m0, m).transpose(), b.transpose());
}

template <class T>
bool trivial(int64_t M, int64_t N, int64_t K, T* C, bool accumulate) {
  if (M == 0 || N == 0) return true;
  if (K == 0) {
    if (!accumulate) std::fill(C, C + M * N, T(0));
    return true;
  }
  return false;
}
}  // namespace gemm_detail

template <class T>
void gemm_serial(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const T* A, const T* B, T* C, bool accumulate) {
  if (gemm_detail::trivial(M, N, K, C, accumulate)) return;
  gemm_detail::rows(ta, tb, M, N, K, A, B, C, accumulate, 0, M);
}

template <class T>
void gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const T* A, const T* B, T* C, bool accumulate) {
  if (gemm_detail::trivial(M, N, K, C, accumulate)) return;
  const int64_t flops = 2 * M * N * K;
  const int threads = num_threads();
  if (threads > 1 && flops >= int64_t(8) << 20 && M >= 64) {
    int64_t grain = std::max<int64_t>(32, M / threads);
    grain = (grain + 7) / 8 * 8;
    parallel_for(M, grain, [&](int64_t b0, int64_t e0) { gemm_detail::rows(ta, tb, M, N, K, A, B, C, accumulate, b0, e0); });
  } else {
    gemm_detail::rows(ta, tb, M, N, K, A, B, C, accumulate, 0, M);
  }
}

// Number of Bt rows (output columns) up to which the ops take small_gemm over Eigen's packed
// GEMM. small_gemm uses the target's native vectors: 64 bytes with a 4 x 4 block of
// accumulators under AVX-512 (32 registers), 32 bytes with a 2 x 4 block under AVX/AVX2 (16
// registers, so the block and its operands stay in registers). Measured with dq_bench_engine
// (BM_SmallGemm against BM_EigenGemm at the UNet's batch-1 and FiLM shapes); without AVX the
// ops never pick it.
#if defined(__AVX512F__)
inline constexpr int64_t kSmallGemmMaxN = 48;
#elif defined(__AVX__)
inline constexpr int64_t kSmallGemmMaxN = 48;
#else
inline constexpr int64_t kSmallGemmMaxN = 0;
#endif

namespace gemm_detail {
#if defined(__AVX512F__)
inline constexpr int kVecBytes = 64, kBlockRows = 4, kBlockCols = 4;
#elif defined(__AVX__)
inline constexpr int kVecBytes = 32, kBlockRows = 2, kBlockCols = 4;
#else
inline constexpr int kVecBytes = 16, kBlockRows = 2, kBlockCols = 2;
#endif
// GCC vectors in inline functions: the ABI note (-Wpsabi) for builds without them concerns
// calls across translation units compiled differently, which these never are.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
template <class T>
struct Small {
  static constexpr int VL = kVecBytes / sizeof(T);
  static constexpr int R = kBlockRows, CB = kBlockCols;
  using V [[gnu::vector_size(kVecBytes)]] = T;
  static V load(const T* p) {
    V v;
    std::memcpy(&v, p, sizeof(V));
    return v;
  }
  static T hsum(const V& v) {
    T s = 0;
    for (int i = 0; i < VL; ++i) s += v[i];
    return s;
  }
  static T dot(const T* a, const T* b, int64_t K, int64_t Kv) {
    V acc = {};
    for (int64_t k = 0; k < Kv; k += VL) acc += load(a + k) * load(b + k);
    T s = hsum(acc);
    for (int64_t k = Kv; k < K; ++k) s += a[k] * b[k];
    return s;
  }
  // Rows [m0, m1) of C, in blocks of R rows x CB columns of register accumulators.
  static void rows(int64_t m0, int64_t m1, int64_t n, int64_t K, const T* A, const T* Bt, T* C, int64_t cs_m,
                   int64_t cs_n) {
    const int64_t Kv = K / VL * VL;
    int64_t m = m0;
    for (; m + R <= m1; m += R) {
      const T* a0 = A + m * K;
      int64_t j = 0;
      for (; j + CB <= n; j += CB) {
        const T* b0 = Bt + j * K;
        V acc[R][CB] = {};
        for (int64_t k = 0; k < Kv; k += VL) {
          V a[R], b[CB];
          for (int r = 0; r < R; ++r) a[r] = load(a0 + r * K + k);
          for (int c = 0; c < CB; ++c) b[c] = load(b0 + c * K + k);
          for (int r = 0; r < R; ++r)
            for (int c = 0; c < CB; ++c) acc[r][c] += a[r] * b[c];
        }
        for (int r = 0; r < R; ++r)
          for (int c = 0; c < CB; ++c) {
            T s = hsum(acc[r][c]);
            for (int64_t k = Kv; k < K; ++k) s += a0[r * K + k] * b0[c * K + k];
            C[(m + r) * cs_m + (j + c) * cs_n] = s;
          }
      }
      for (; j < n; ++j)
        for (int r = 0; r < R; ++r) C[(m + r) * cs_m + j * cs_n] = dot(a0 + r * K, Bt + j * K, K, Kv);
    }
    for (; m < m1; ++m)
      for (int64_t j = 0; j < n; ++j) C[m * cs_m + j * cs_n] = dot(A + m * K, Bt + j * K, K, Kv);
  }
};
#pragma GCC diagnostic pop
}  // namespace gemm_detail

// C[m · cs_m + j · cs_n] = Σ_k A[m, k] · Bt[j, k] for A [M, K] and Bt [n, K], both row-major.
template <class T>
void small_gemm(int64_t M, int64_t n, int64_t K, const T* A, const T* Bt, T* C, int64_t cs_m, int64_t cs_n) {
  constexpr int64_t kBlock = 32;  // rows per task (multiple of 4)
  const int64_t blocks = (M + kBlock - 1) / kBlock;
  auto run = [&](int64_t s, int64_t e) {
    for (int64_t b = s; b < e; ++b)
      gemm_detail::Small<T>::rows(b * kBlock, std::min(M, (b + 1) * kBlock), n, K, A, Bt, C, cs_m, cs_n);
  };
  if (M * n * K < (int64_t(1) << 16)) run(0, blocks);
  else parallel_for(blocks, 1, run);
}

}  // namespace dq::ag
