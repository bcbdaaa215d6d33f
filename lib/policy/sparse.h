// dq/policy: sparse 3D tensors and convolutions with MinkowskiEngine semantics.
//
// A sparse tensor is a set of active sites — integer voxel coordinates (batch, x, y, z) —
// with one feature row per site. Coordinates are always in units of the finest voxel; a
// tensor at tensor stride s has every x, y, z divisible by s (MinkowskiEngine's convention).
//
//  * Submanifold convolution (kernel 3, stride 1): output sites = input sites; output site o
//    sums W[k] · x(o + d_k · s) over the kernel offsets d_k ∈ {-1, 0, 1}³ present in the input.
//  * Strided convolution (stride 2): output sites are the distinct floor(c / 2s) · 2s of the
//    input sites (per axis; sorted by batch, x, y, z); kernel 3 uses offsets {-1, 0, 1}³ · s
//    around the output coordinate, kernel 2 uses {0, 1}³ · s, kernel 1 uses the output
//    coordinate only (an input site at a non-multiple of 2s then contributes nothing, as in
//    MinkowskiEngine's 1×1 stride-2 downsample).
//  * Sum pooling (kernel 2, stride 2): as the kernel-2 strided convolution with identity weights.
//
// Convolutions are gather–GEMM–scatter over a kernel map (for each offset k the pairs (input
// row, output row)), built by a merge of sorted keys when both coordinate sets are sorted (the
// shifted output keys stay sorted, so one pass per offset finds every pair, sorted by input and
// by output row at once) and by hash probes otherwise. Forward partitions the output rows between threads and backward
// partitions the input rows (input gradient) or the offsets (weight gradient), so no two
// threads ever add into the same row: results do not depend on the thread count.
// Weights are [K, Cin, Cout] with K = kernel³ offsets ordered (dx, dy, dz) lexicographically.
#pragma once
#include <functional>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <tuple>
#include <vector>

#include "autograd/var.h"

namespace dq::policy {

// Active sites: 4 int32 per site (batch, x, y, z), with a hash from coordinate to row.
class CoordSet {
 public:
  // coords: 4·n values; each x, y, z must be a multiple of stride and within ±(2^15 - 1);
  // batch in [0, 65535]; duplicates throw dq::Error.
  CoordSet(std::vector<int32_t> coords, int stride);
  int64_t size() const { return n_; }
  int stride() const { return stride_; }
  const int32_t* coord(int64_t i) const { return c_.data() + 4 * i; }
  const std::vector<int32_t>& coords() const { return c_; }
  // Row of (b, x, y, z), or -1.
  int64_t find(int32_t b, int32_t x, int32_t y, int32_t z) const;
  // Sites per batch index 0..max.
  std::vector<int64_t> batch_counts() const;
  // True when the rows are in strictly increasing (batch, x, y, z) order — what voxelised
  // clouds, batches of them and downsample() give; kernel maps between sorted sets are built
  // by merging sorted key lists instead of probing the hash.
  bool sorted() const { return sorted_; }
  // Row i's packed key: order-preserving for (batch, x, y, z).
  uint64_t key(int64_t i) const { return keys_[static_cast<size_t>(i)]; }

 private:
  void build_hash() const;  // throws dq::Error on a duplicate site

  std::vector<int32_t> c_;
  std::vector<uint64_t> keys_;
  bool sorted_ = true;
  int64_t n_ = 0;
  int stride_ = 1;
  struct Slot {  // key and row side by side: one cache line per probe
    uint64_t key;
    int32_t row;
  };
  // The hash from key to row: built by the constructor for an unsorted set (which is where a
  // duplicate can hide), on the first find() for a sorted one (kernel maps between sorted sets
  // never probe it). Not copyable or movable (share it through CoordSetPtr).
  mutable std::once_flag hash_once_;
  mutable std::vector<Slot> slots_;
  mutable uint64_t mask_ = 0;
};
using CoordSetPtr = std::shared_ptr<const CoordSet>;

// The output sites of a stride-2 convolution / pooling of `in` (tensor stride 2·in.stride()).
CoordSetPtr downsample(const CoordSet& in);

// For each kernel offset k, the pairs (in row, out row): rows [start[k], start[k+1]) of
// in_idx/out_idx, sorted by out row; the same pairs again sorted by in row in t_in/t_out.
struct KernelMap {
  int kernel = 3;
  int volume = 27;
  int64_t n_in = 0, n_out = 0;
  std::vector<int64_t> start;
  std::vector<int32_t> in_idx, out_idx;
  std::vector<int32_t> t_in, t_out;  // per offset sorted by input row (same start[])
  int64_t pairs() const { return static_cast<int64_t>(in_idx.size()); }
};
using KernelMapPtr = std::shared_ptr<const KernelMap>;

// Kernel map from `in` (stride s) to `out` (stride s for submanifold, 2s for strided) for a
// kernel of size 1, 2 or 3 (offsets as described above, scaled by in.stride()).
KernelMapPtr make_kernel_map(const CoordSet& in, const CoordSet& out, int kernel);

// Caches downsampled coordinate sets and kernel maps for one batch, so that layers with
// the same coordinates (and the backward pass) reuse them.
class SparseContext {
 public:
  CoordSetPtr downsample(const CoordSetPtr& in);
  KernelMapPtr kernel_map(const CoordSetPtr& in, const CoordSetPtr& out, int kernel);

 private:
  std::map<const CoordSet*, CoordSetPtr> down_;
  std::map<std::tuple<const CoordSet*, const CoordSet*, int>, KernelMapPtr> maps_;
  std::vector<CoordSetPtr> keep_;
};

// Features [n_in, Cin], weight [K, Cin, Cout] -> [n_out, Cout].
template <class T>
ag::VarT<T> sparse_conv(const ag::VarT<T>& x, const ag::VarT<T>& w, const KernelMapPtr& map);
// Features [n_in, C] -> [n_out, C]: out[o] = sum over pairs (i, o) of x[i].
template <class T>
ag::VarT<T> sparse_sum_pool(const ag::VarT<T>& x, const KernelMapPtr& map);

// Batch norm over the sites: x [N, C] normalised per channel with batch statistics
// (training; running stats updated with PyTorch's momentum convention, unbiased variance) or
// the running statistics (eval), then w · x̂ + b, then ReLU when `relu`. Deterministic and
// independent of the thread count (fixed-chunk sums in double). w and b are required.
// In training mode under a BatchNormSync the statistics are those of all processes' sites.
template <class T>
ag::VarT<T> sparse_batch_norm(const ag::VarT<T>& x, const ag::VarT<T>& w, const ag::VarT<T>& b,
                              TensorT<T>& running_mean, TensorT<T>& running_var, bool training, double momentum,
                              double eps, bool relu);

// Synchronised batch norm, for data parallelism: while one is alive on a thread, training-mode
// sparse_batch_norm on that thread passes its per-channel sums to `sum` — the site count and
// feature sums, then the centred squares (forward), and the two gradient sums (backward) —
// so that every process normalises with the statistics of the whole batch, as one process
// holding all of it would. The gradients of w and b stay local (the trainer sums parameter
// gradients over processes itself). `sum(data, n)` must add the n doubles element-wise over
// all processes, in place, with the same result everywhere (MPI_Allreduce).
// A process that holds no real sample this step (contributes = false) still makes the same
// calls, with zeros as its sums, and gets zero gradients for its stand-in rows.
class BatchNormSync {
 public:
  using Sum = std::function<void(double* data, int64_t n)>;
  explicit BatchNormSync(Sum sum, bool contributes = true);
  ~BatchNormSync();
  BatchNormSync(const BatchNormSync&) = delete;
  BatchNormSync& operator=(const BatchNormSync&) = delete;
  static const BatchNormSync* current();  // this thread's, or nullptr
  // Adds this process's n sums (zeros when it does not contribute) over all processes.
  void sum(double* data, int64_t n) const;
  bool contributes() const { return contributes_; }

 private:
  Sum sum_;
  bool contributes_;
  const BatchNormSync* previous_;
};

// A sparse tensor: coordinates (shared) and features [n, C].
struct SparseTensor {
  CoordSetPtr coords;
  ag::Var feats;
};

}  // namespace dq::policy
