// Private: small row-major GEMM helpers on raw pointers (Eigen, single-threaded per call;
// callers parallelise over disjoint row blocks).
#pragma once
#include <cstdint>

#include <Eigen/Core>

namespace dq::policy::internal {

template <class T>
using RowMat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using MapM = Eigen::Map<RowMat<T>>;
template <class T>
using CMapM = Eigen::Map<const RowMat<T>>;

// C[M,N] (+)= op(A) op(B); A is [M,K] (or [K,M] when ta), B is [K,N] (or [N,K] when tb).
template <class T>
inline void gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const T* A, const T* B, T* C, bool accumulate) {
  MapM<T> c(C, M, N);
  if (M == 0 || N == 0) return;
  if (K == 0) {
    if (!accumulate) c.setZero();
    return;
  }
  auto run = [&](const auto& a, const auto& b) {
    if (accumulate) c.noalias() += a * b;
    else c.noalias() = a * b;
  };
  if (!ta && !tb) run(CMapM<T>(A, M, K), CMapM<T>(B, K, N));
  else if (!ta && tb) run(CMapM<T>(A, M, K), CMapM<T>(B, N, K).transpose());
  else if (ta && !tb) run(CMapM<T>(A, K, M).transpose(), CMapM<T>(B, K, N));
  else run(CMapM<T>(A, K, M).transpose(), CMapM<T>(B, N, K).transpose());
}

}  // namespace dq::policy::internal
