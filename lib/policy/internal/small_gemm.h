// Private: C = A · Bᵀ for a small number of B rows, without packing.
//
// A is [M, K] row-major (weights), Bt is [n, K] row-major (inputs, one row per output
// column), C[m · cs_m + j · cs_n] = Σ_k A[m, k] · Bt[j, k]. Eigen's GEMM packs A on every call,
// which dominates when n is a few tens (UNet and FiLM layers at batch 1); here A is streamed
// once per block of 4 rows and each output is a 4 × 4 register-blocked dot product over K
// with 64-byte vectors. Rows are split between threads in fixed blocks, and every output's
// summation order is fixed, so results do not depend on the thread count.
#pragma once
#include <cstdint>
#include <cstring>

#include "core/parallel.h"

namespace dq::policy::internal {

template <class T>
struct SmallGemm {
  static constexpr int VL = 64 / sizeof(T);
  using V [[gnu::vector_size(64)]] = T;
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
  // Rows [m0, m1) of C.
  static void rows(int64_t m0, int64_t m1, int64_t n, int64_t K, const T* A, const T* Bt, T* C, int64_t cs_m,
                   int64_t cs_n) {
    const int64_t Kv = K / VL * VL;
    int64_t m = m0;
    for (; m + 4 <= m1; m += 4) {
      const T* a0 = A + m * K;
      int64_t j = 0;
      for (; j + 4 <= n; j += 4) {
        const T* b0 = Bt + j * K;
        V acc[4][4] = {};
        for (int64_t k = 0; k < Kv; k += VL) {
          V a[4], b[4];
          for (int r = 0; r < 4; ++r) a[r] = load(a0 + r * K + k);
          for (int c = 0; c < 4; ++c) b[c] = load(b0 + c * K + k);
          for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) acc[r][c] += a[r] * b[c];
        }
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) {
            T s = hsum(acc[r][c]);
            for (int64_t k = Kv; k < K; ++k) s += a0[r * K + k] * b0[c * K + k];
            C[(m + r) * cs_m + (j + c) * cs_n] = s;
          }
      }
      for (; j < n; ++j)
        for (int r = 0; r < 4; ++r) C[(m + r) * cs_m + j * cs_n] = dot(a0 + r * K, Bt + j * K, K, Kv);
    }
    for (; m < m1; ++m)
      for (int64_t j = 0; j < n; ++j) C[m * cs_m + j * cs_n] = dot(A + m * K, Bt + j * K, K, Kv);
  }
  static T dot(const T* a, const T* b, int64_t K, int64_t Kv) {
    V acc = {};
    for (int64_t k = 0; k < Kv; k += VL) acc += load(a + k) * load(b + k);
    T s = hsum(acc);
    for (int64_t k = Kv; k < K; ++k) s += a[k] * b[k];
    return s;
  }
};

// Threshold below which small_gemm beats Eigen's packed GEMM (number of B rows).
inline constexpr int64_t kSmallN = 48;

template <class T>
void small_gemm(int64_t M, int64_t n, int64_t K, const T* A, const T* Bt, T* C, int64_t cs_m, int64_t cs_n) {
  constexpr int64_t kBlock = 32;  // rows per task (multiple of 4)
  int64_t blocks = (M + kBlock - 1) / kBlock;
  auto run = [&](int64_t s, int64_t e) {
    for (int64_t b = s; b < e; ++b)
      SmallGemm<T>::rows(b * kBlock, std::min(M, (b + 1) * kBlock), n, K, A, Bt, C, cs_m, cs_n);
  };
  if (M * n * K < (int64_t(1) << 16)) run(0, blocks);
  else parallel_for(blocks, 1, run);
}

}  // namespace dq::policy::internal
