// Sparse convolution against a dense 3D convolution over the same voxels (written out here
// with plain loops), for submanifold and strided kernels; kernel-map invariants; and
// finite-difference gradients of sparse_conv and sparse_sum_pool.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>

#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "core/error.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "policy/sparse.h"

namespace dq::policy {
namespace {

using ag::VarD;

// Random distinct sites in [lo, hi)^3 for each of `batches` batch entries.
std::vector<int32_t> random_sites(int n_per_batch, int batches, int lo, int hi, uint64_t seed) {
  Rng rng(seed);
  std::vector<int32_t> c;
  for (int b = 0; b < batches; ++b) {
    std::set<std::array<int32_t, 3>> seen;
    while (static_cast<int>(seen.size()) < n_per_batch) {
      std::array<int32_t, 3> p;
      for (auto& v : p) v = lo + static_cast<int32_t>(rng.below(hi - lo));
      if (seen.insert(p).second) c.insert(c.end(), {b, p[0], p[1], p[2]});
    }
  }
  return c;
}

TensorD rand_t(const Shape& s, uint64_t seed) {
  Rng rng(seed);
  TensorD t(s);
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = rng.uniform(-1, 1);
  return t;
}

// Dense reference: scatter the sites into a dense grid per batch (zeros elsewhere), run a
// plain dense 3D convolution with the kernel anchored as MinkowskiEngine does (offsets
// {-1,0,1} around the output for kernel 3, {0,1} for kernel 2, {0} for kernel 1, scaled by the
// input stride), and read the result at the output sites.
std::vector<double> dense_conv(const CoordSet& in, const TensorD& x, const TensorD& w, int kernel,
                               const CoordSet& out) {
  int64_t Cin = x.size(1), Cout = w.size(2);
  int s = in.stride();
  // Dense grid over the bounding box of the input, in units of the input stride.
  int lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX}, hi[3] = {INT32_MIN, INT32_MIN, INT32_MIN};
  int B = 0;
  for (int64_t i = 0; i < in.size(); ++i) {
    const int32_t* p = in.coord(i);
    B = std::max(B, p[0] + 1);
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a + 1] / s), hi[a] = std::max(hi[a], p[a + 1] / s);
  }
  int pad = 2;
  int dim[3];
  for (int a = 0; a < 3; ++a) lo[a] -= pad, dim[a] = hi[a] - lo[a] + 1 + pad;
  auto cell = [&](int b, int gx, int gy, int gz) -> int64_t {
    if (gx < 0 || gy < 0 || gz < 0 || gx >= dim[0] || gy >= dim[1] || gz >= dim[2]) return -1;
    return ((int64_t(b) * dim[0] + gx) * dim[1] + gy) * dim[2] + gz;
  };
  std::vector<double> grid(int64_t(B) * dim[0] * dim[1] * dim[2] * Cin, 0.0);
  for (int64_t i = 0; i < in.size(); ++i) {
    const int32_t* p = in.coord(i);
    int64_t c = cell(p[0], p[1] / s - lo[0], p[2] / s - lo[1], p[3] / s - lo[2]);
    for (int64_t ch = 0; ch < Cin; ++ch) grid[c * Cin + ch] = x[i * Cin + ch];
  }
  int first = kernel == 3 ? -1 : 0;
  std::vector<double> y(out.size() * Cout, 0.0);
  for (int64_t o = 0; o < out.size(); ++o) {
    const int32_t* p = out.coord(o);
    int k = 0;
    for (int dx = first; dx < first + kernel; ++dx)
      for (int dy = first; dy < first + kernel; ++dy)
        for (int dz = first; dz < first + kernel; ++dz, ++k) {
          int64_t c = cell(p[0], p[1] / s + dx - lo[0], p[2] / s + dy - lo[1], p[3] / s + dz - lo[2]);
          if (c < 0) continue;
          for (int64_t ci = 0; ci < Cin; ++ci)
            for (int64_t co = 0; co < Cout; ++co)
              y[o * Cout + co] += grid[c * Cin + ci] * w[(k * Cin + ci) * Cout + co];
        }
  }
  return y;
}

// The sites as (batch, x, y, z) 4-tuples in increasing order (how voxelised clouds come).
std::vector<int32_t> sorted_sites(const std::vector<int32_t>& c) {
  std::vector<std::array<int32_t, 4>> v(c.size() / 4);
  for (size_t i = 0; i < v.size(); ++i) v[i] = {c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]};
  std::sort(v.begin(), v.end());
  std::vector<int32_t> out;
  for (auto& a : v) out.insert(out.end(), a.begin(), a.end());
  return out;
}

// sorted: the sites in (batch, x, y, z) order, so the map is built by merging sorted keys;
// otherwise in generation order (hash probes).
// Cin = 3 takes the stem's path (all offsets' neighbours gathered side by side, one GEMM);
// Cin = 20 the per-offset gather-GEMM-scatter.
void check_against_dense(int in_stride, int kernel, bool strided, uint64_t seed, bool sorted = false, int64_t Cin = 3) {
  auto sites = random_sites(60, 2, -6, 6, seed);
  for (size_t i = 0; i < sites.size(); ++i)
    if (i % 4) sites[i] *= in_stride;
  if (sorted) sites = sorted_sites(sites);
  auto in = std::make_shared<CoordSet>(sites, in_stride);
  ASSERT_EQ(in->sorted(), sorted);
  CoordSetPtr out = strided ? downsample(*in) : in;
  auto map = make_kernel_map(*in, *out, kernel);
  const int64_t Cout = 4;
  TensorD x = rand_t(Shape{in->size(), Cin}, seed + 1);
  TensorD w = rand_t(Shape{int64_t(kernel * kernel * kernel), Cin, Cout}, seed + 2);
  VarD y = sparse_conv(VarD(x), VarD(w), map);
  std::vector<double> ref = dense_conv(*in, x, w, kernel, *out);
  ASSERT_EQ(y.numel(), static_cast<int64_t>(ref.size()));
  for (size_t i = 0; i < ref.size(); ++i) ASSERT_NEAR(y.value()[i], ref[i], 1e-12) << "element " << i;
}

TEST(SparseConv, SubmanifoldMatchesDense) {
  check_against_dense(1, 3, false, 11);
  check_against_dense(4, 3, false, 12);  // at tensor stride 4 the offsets scale by 4
}

TEST(SparseConv, StridedMatchesDense) {
  check_against_dense(1, 3, true, 21);
  check_against_dense(1, 2, true, 22);
  check_against_dense(2, 3, true, 23);
  check_against_dense(1, 1, true, 24);
}

TEST(SparseConv, ManyInputChannelsMatchDense) {
  check_against_dense(1, 3, false, 13, false, 20);
  check_against_dense(1, 3, true, 25, true, 20);
  check_against_dense(1, 2, true, 26, false, 20);
}

TEST(SparseConv, SortedSetsMatchDense) {
  check_against_dense(1, 3, false, 11, true);
  check_against_dense(4, 3, false, 12, true);
  check_against_dense(1, 3, true, 21, true);
  check_against_dense(1, 2, true, 22, true);
  check_against_dense(2, 3, true, 23, true);
  check_against_dense(1, 1, true, 24, true);
}

// A map built by merging sorted keys holds the same (input site, output site) pairs per offset
// as one built by hash probes over the same sites in another order, and keeps the map's
// orderings (pairs by output row; the transposed copy by input row).
TEST(SparseConv, MergedMapEqualsProbedMap) {
  const auto sites = random_sites(150, 3, -7, 7, 61);
  std::vector<int32_t> reversed;
  for (size_t i = sites.size() / 4; i-- > 0;) reversed.insert(reversed.end(), sites.begin() + 4 * i, sites.begin() + 4 * i + 4);
  auto s_in = std::make_shared<CoordSet>(sorted_sites(sites), 1);
  auto r_in = std::make_shared<CoordSet>(reversed, 1);
  ASSERT_TRUE(s_in->sorted());
  ASSERT_FALSE(r_in->sorted());
  auto pairs = [](const KernelMap& m, const CoordSet& in, const CoordSet& out, int k) {
    std::set<std::array<int32_t, 8>> v;
    for (int64_t j = m.start[k]; j < m.start[k + 1]; ++j) {
      const int32_t *a = in.coord(m.in_idx[j]), *b = out.coord(m.out_idx[j]);
      v.insert({a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]});
    }
    return v;
  };
  struct Case {
    bool strided;
    int kernel;
  };
  for (Case c : {Case{false, 3}, Case{true, 3}, Case{true, 2}, Case{true, 1}}) {
    CoordSetPtr s_out = c.strided ? downsample(*s_in) : s_in, r_out = c.strided ? downsample(*r_in) : r_in;
    auto merged = make_kernel_map(*s_in, *s_out, c.kernel);
    auto probed = make_kernel_map(*r_in, *r_out, c.kernel);
    ASSERT_EQ(merged->volume, probed->volume);
    for (int k = 0; k < merged->volume; ++k) {
      EXPECT_EQ(pairs(*merged, *s_in, *s_out, k), pairs(*probed, *r_in, *r_out, k)) << "kernel " << c.kernel << " offset " << k;
      for (int64_t j = merged->start[k] + 1; j < merged->start[k + 1]; ++j) {
        EXPECT_LT(merged->out_idx[j - 1], merged->out_idx[j]);
        EXPECT_LT(merged->t_in[j - 1], merged->t_in[j]);
      }
      EXPECT_GT(merged->start[k + 1] - merged->start[k], 0) << "offset " << k << " has no pairs: a weak test";
    }
  }
}

TEST(SparseConv, DownsampleCoordinates) {
  CoordSet in({0, 3, -1, 0, 0, 2, -2, 1, 1, 3, -1, 0, 0, -3, 5, 7}, 1);
  auto d = downsample(in);
  EXPECT_EQ(d->stride(), 2);
  // floor(c / 2) * 2, sorted by (batch, x, y, z), duplicates merged.
  EXPECT_EQ(d->coords(), (std::vector<int32_t>{0, -4, 4, 6, 0, 2, -2, 0, 1, 2, -2, 0}));
  auto d2 = downsample(*d);
  EXPECT_EQ(d2->stride(), 4);
  EXPECT_EQ(d2->coords(), (std::vector<int32_t>{0, -4, 4, 4, 0, 0, -4, 0, 1, 0, -4, 0}));
}

TEST(SparseConv, KernelMapInvariants) {
  auto in = std::make_shared<CoordSet>(random_sites(200, 2, -8, 8, 3), 1);
  auto map = make_kernel_map(*in, *in, 3);
  // Submanifold: the centre offset maps every site to itself.
  EXPECT_EQ(map->start[14] - map->start[13], in->size());
  for (int k = 0; k < map->volume; ++k) {
    std::set<int32_t> outs, ins;
    for (int64_t j = map->start[k]; j < map->start[k + 1]; ++j) {
      outs.insert(map->out_idx[j]);
      ins.insert(map->in_idx[j]);
      if (j > map->start[k]) {
        EXPECT_LT(map->out_idx[j - 1], map->out_idx[j]);
        EXPECT_LT(map->t_in[j - 1], map->t_in[j]);
      }
    }
    // Each output gets at most one input per offset and vice versa.
    EXPECT_EQ(static_cast<int64_t>(outs.size()), map->start[k + 1] - map->start[k]);
    EXPECT_EQ(static_cast<int64_t>(ins.size()), map->start[k + 1] - map->start[k]);
    // Offset k and its mirror 26 - k hold the same pairs, transposed.
    EXPECT_EQ(map->start[k + 1] - map->start[k], map->start[27 - k] - map->start[26 - k]);
  }
  // The submanifold map is built from half its offsets by symmetry; a map between two equal
  // but distinct coordinate sets takes the general path (every offset looked up): identical.
  CoordSet copy(in->coords(), 1);
  auto general = make_kernel_map(*in, copy, 3);
  EXPECT_EQ(general->start, map->start);
  EXPECT_EQ(general->in_idx, map->in_idx);
  EXPECT_EQ(general->out_idx, map->out_idx);
  EXPECT_EQ(general->t_in, map->t_in);
  EXPECT_EQ(general->t_out, map->t_out);
}

TEST(SparseConv, BadInput) {
  EXPECT_THROW(CoordSet({0, 1, 2}, 1), Error);
  EXPECT_THROW(CoordSet({0, 1, 2, 3, 0, 1, 2, 3}, 1), Error);  // duplicate
  EXPECT_THROW(CoordSet({0, 1, 2, 3}, 2), Error);              // not on the stride
  EXPECT_THROW(CoordSet({0, 40000, 2, 3}, 1), Error);          // out of range
  CoordSet a({0, 1, 2, 3}, 1);
  EXPECT_THROW(make_kernel_map(a, a, 4), Error);
  auto map = make_kernel_map(a, a, 3);
  EXPECT_THROW(sparse_conv(VarD(TensorD::zeros(Shape{2, 3})), VarD(TensorD::zeros(Shape{27, 3, 1})), map), Error);
  EXPECT_THROW(sparse_conv(VarD(TensorD::zeros(Shape{1, 3})), VarD(TensorD::zeros(Shape{27, 2, 1})), map), Error);
}

TEST(SparseConv, ThreadCountDoesNotChangeResults) {
  auto in = std::make_shared<CoordSet>(random_sites(3000, 2, -20, 20, 9), 1);
  auto map = make_kernel_map(*in, *in, 3);
  Tensor x(Shape{in->size(), 16}), w(Shape{27, 16, 8});
  Rng rng(4);
  for (int64_t i = 0; i < x.numel(); ++i) x[i] = float(rng.uniform(-1, 1));
  for (int64_t i = 0; i < w.numel(); ++i) w[i] = float(rng.uniform(-1, 1));
  auto run = [&](int threads, Tensor& gx, Tensor& gw) {
    set_num_threads(threads);
    ag::Var xv(x.clone(), true), wv(w.clone(), true);
    ag::Var y = sparse_conv(xv, wv, map);
    ag::Var l = ag::sum(ag::mul(y, y));
    l.backward();
    gx = xv.grad();
    gw = wv.grad();
    return y.value();
  };
  Tensor gx1, gw1, gx2, gw2;
  Tensor y1 = run(1, gx1, gw1), y2 = run(2, gx2, gw2);
  set_num_threads(0);
  EXPECT_EQ(y1.vec(), y2.vec());
  EXPECT_EQ(gx1.vec(), gx2.vec());
  EXPECT_EQ(gw1.vec(), gw2.vec());
}

TEST(SparseConvGrad, Submanifold) {
  auto in = std::make_shared<CoordSet>(random_sites(25, 2, -3, 3, 31), 1);
  auto map = make_kernel_map(*in, *in, 3);
  auto f = [&](const std::vector<VarD>& v) { return sparse_conv(v[0], v[1], map); };
  auto r = ag::grad_check(f, {rand_t(Shape{in->size(), 3}, 1), rand_t(Shape{27, 3, 2}, 2)}, 1e-6, 1e-6);
  EXPECT_TRUE(r.ok) << r.max_error << " " << r.worst;
  EXPECT_GT(r.checked, 0);
}

// The per-offset path (more input channels than the stem's gathered path takes).
TEST(SparseConvGrad, ManyInputChannels) {
  auto in = std::make_shared<CoordSet>(random_sites(10, 2, -2, 2, 33), 1);
  for (int kernel : {3, 2}) {
    CoordSetPtr out = kernel == 3 ? in : downsample(*in);
    auto map = make_kernel_map(*in, *out, kernel);
    auto f = [&](const std::vector<VarD>& v) { return sparse_conv(v[0], v[1], map); };
    auto r = ag::grad_check(f, {rand_t(Shape{in->size(), 17}, 7), rand_t(Shape{map->volume, 17, 2}, 8)}, 1e-6, 1e-6);
    EXPECT_TRUE(r.ok) << "kernel " << kernel << ": " << r.max_error << " " << r.worst;
  }
}

TEST(SparseConvGrad, Strided) {
  for (int kernel : {1, 2, 3}) {
    auto in = std::make_shared<CoordSet>(random_sites(25, 2, -3, 3, 40 + kernel), 1);
    auto out = downsample(*in);
    auto map = make_kernel_map(*in, *out, kernel);
    auto f = [&](const std::vector<VarD>& v) { return sparse_conv(v[0], v[1], map); };
    auto r = ag::grad_check(f, {rand_t(Shape{in->size(), 2}, 3), rand_t(Shape{map->volume, 2, 3}, 4)}, 1e-6, 1e-6);
    EXPECT_TRUE(r.ok) << "kernel " << kernel << ": " << r.max_error << " " << r.worst;
  }
}

TEST(SparseConvGrad, SumPool) {
  auto in = std::make_shared<CoordSet>(random_sites(30, 2, -3, 3, 51), 1);
  auto out = downsample(*in);
  auto map = make_kernel_map(*in, *out, 2);
  // Each input lands in exactly one pooled output.
  EXPECT_EQ(map->pairs(), in->size());
  auto f = [&](const std::vector<VarD>& v) { return sparse_sum_pool(v[0], map); };
  auto r = ag::grad_check(f, {rand_t(Shape{in->size(), 3}, 5)}, 1e-6, 1e-6);
  EXPECT_TRUE(r.ok) << r.max_error << " " << r.worst;
  // Forward against a direct sum.
  TensorD x = rand_t(Shape{in->size(), 3}, 6);
  VarD y = sparse_sum_pool(VarD(x), map);
  std::vector<double> ref(out->size() * 3, 0.0);
  for (int64_t i = 0; i < in->size(); ++i) {
    const int32_t* p = in->coord(i);
    auto fl = [](int v) { return v >= 0 ? v / 2 * 2 : -((-v + 1) / 2) * 2; };
    int64_t o = out->find(p[0], fl(p[1]), fl(p[2]), fl(p[3]));
    ASSERT_GE(o, 0);
    for (int c = 0; c < 3; ++c) ref[o * 3 + c] += x[i * 3 + c];
  }
  for (size_t i = 0; i < ref.size(); ++i) EXPECT_NEAR(y.value()[i], ref[i], 1e-12);
}

TEST(SparseBatchNorm, MatchesDefinitionAndEngine) {
  TensorD x = rand_t(Shape{3000, 5}, 61);
  for (int64_t i = 0; i < x.numel(); ++i) x[i] = 3 * x[i] + 0.5 * (i % 5);
  TensorD w = rand_t(Shape{5}, 62), b = rand_t(Shape{5}, 63);
  TensorD rm = TensorD::zeros(Shape{5}), rv = TensorD::full(Shape{5}, 1.0);
  TensorD rm2 = rm.clone(), rv2 = rv.clone();
  VarD y = sparse_batch_norm(VarD(x), VarD(w), VarD(b), rm, rv, true, 0.02, 1e-5, false);
  VarD ref = ag::batch_norm(VarD(x), VarD(w), VarD(b), rm2, rv2, true, 0.02, 1e-5);
  for (int64_t i = 0; i < y.numel(); ++i) ASSERT_NEAR(y.value()[i], ref.value()[i], 1e-9);
  for (int c = 0; c < 5; ++c) {
    EXPECT_NEAR(rm[c], rm2[c], 1e-12);
    EXPECT_NEAR(rv[c], rv2[c], 1e-12);
  }
  VarD yr = sparse_batch_norm(VarD(x), VarD(w), VarD(b), rm, rv, false, 0.02, 1e-5, true);
  VarD refr = ag::relu(ag::batch_norm(VarD(x), VarD(w), VarD(b), rm, rv, false, 0.02, 1e-5));
  for (int64_t i = 0; i < yr.numel(); ++i) ASSERT_NEAR(yr.value()[i], refr.value()[i], 1e-9);
  TensorD one = TensorD::zeros(Shape{1, 5});
  EXPECT_THROW(sparse_batch_norm(VarD(one), VarD(w), VarD(b), rm, rv, true, 0.1, 1e-5, false), Error);
}

TEST(SparseBatchNorm, ThreadCountDoesNotChangeResults) {
  Tensor x(Shape{5000, 16});
  Rng rng(3);
  for (int64_t i = 0; i < x.numel(); ++i) x[i] = float(rng.uniform(-2, 2));
  auto run = [&](int threads, Tensor& gx) {
    set_num_threads(threads);
    Tensor rm = Tensor::zeros(Shape{16}), rv = Tensor::full(Shape{16}, 1.0f);
    ag::Var xv(x.clone(), true), w(Tensor::full(Shape{16}, 1.5f), true), b(Tensor::zeros(Shape{16}), true);
    ag::Var y = sparse_batch_norm(xv, w, b, rm, rv, true, 0.1, 1e-5, true);
    ag::sum(ag::mul(y, y)).backward();
    gx = xv.grad();
    return y.value();
  };
  Tensor g1, g2;
  Tensor y1 = run(1, g1), y2 = run(2, g2);
  set_num_threads(0);
  EXPECT_EQ(y1.vec(), y2.vec());
  EXPECT_EQ(g1.vec(), g2.vec());
}

// Two processes holding x (here) and z (emulated in the sum callback) must normalise exactly
// as one process holding [x; z]: outputs, x's gradient and the running statistics; w's and
// b's gradients stay this process's share.
TEST(SparseBatchNorm, SyncedOverProcessesMatchesTheWholeBatch) {
  const int64_t C = 3, nx = 30, nz = 20;
  TensorD x = rand_t(Shape{nx, C}, 81), z = rand_t(Shape{nz, C}, 82), rx = rand_t(Shape{nx, C}, 83),
          rz = rand_t(Shape{nz, C}, 84), w = rand_t(Shape{C}, 85), b = rand_t(Shape{C}, 86);
  for (int64_t i = 0; i < z.numel(); ++i) z[i] = 2 * z[i] + 1;  // a different distribution
  const double eps = 1e-5;
  // One process with everything.
  TensorD xz(Shape{nx + nz, C}), rxz(Shape{nx + nz, C});
  std::copy_n(x.data(), x.numel(), xz.data());
  std::copy_n(z.data(), z.numel(), xz.data() + x.numel());
  std::copy_n(rx.data(), rx.numel(), rxz.data());
  std::copy_n(rz.data(), rz.numel(), rxz.data() + rx.numel());
  TensorD rm_full = TensorD::zeros(Shape{C}), rv_full = TensorD::full(Shape{C}, 1.0);
  VarD xv_full(xz, true), wv_full(w.clone(), true), bv_full(b.clone(), true);
  VarD y_full = sparse_batch_norm(xv_full, wv_full, bv_full, rm_full, rv_full, true, 0.1, eps, false);
  ag::sum(ag::mul(y_full, VarD(rxz))).backward();
  // The other process's sums, from the definition.
  std::vector<double> mean(C, 0), var(C, 0);
  for (int64_t i = 0; i < nx + nz; ++i)
    for (int64_t c = 0; c < C; ++c) mean[c] += xz[i * C + c] / (nx + nz);
  for (int64_t i = 0; i < nx + nz; ++i)
    for (int64_t c = 0; c < C; ++c) var[c] += std::pow(xz[i * C + c] - mean[c], 2) / (nx + nz);
  int call = 0;
  BatchNormSync sync([&](double* d, int64_t n) {
    if (call == 0) {  // count, feature sums
      ASSERT_EQ(n, C + 1);
      d[0] += nz;
      for (int64_t i = 0; i < nz; ++i)
        for (int64_t c = 0; c < C; ++c) d[1 + c] += z[i * C + c];
    } else if (call == 1) {  // centred squares
      ASSERT_EQ(n, C);
      for (int64_t i = 0; i < nz; ++i)
        for (int64_t c = 0; c < C; ++c) d[c] += std::pow(z[i * C + c] - mean[c], 2);
    } else {  // gradient sums: sum g, sum g * xhat
      ASSERT_EQ(n, 2 * C);
      for (int64_t i = 0; i < nz; ++i)
        for (int64_t c = 0; c < C; ++c) {
          d[c] += rz[i * C + c];
          d[C + c] += rz[i * C + c] * (z[i * C + c] - mean[c]) / std::sqrt(var[c] + eps);
        }
    }
    ++call;
  });
  TensorD rm = TensorD::zeros(Shape{C}), rv = TensorD::full(Shape{C}, 1.0);
  VarD xv(x, true), wv(w.clone(), true), bv(b.clone(), true);
  VarD y = sparse_batch_norm(xv, wv, bv, rm, rv, true, 0.1, eps, false);
  ag::sum(ag::mul(y, VarD(rx))).backward();
  EXPECT_EQ(call, 3);
  for (int64_t i = 0; i < x.numel(); ++i) {
    ASSERT_NEAR(y.value()[i], y_full.value()[i], 1e-12) << i;
    ASSERT_NEAR(xv.grad()[i], xv_full.grad()[i], 1e-12) << i;
  }
  for (int64_t c = 0; c < C; ++c) {
    EXPECT_NEAR(rm[c], rm_full[c], 1e-12);
    EXPECT_NEAR(rv[c], rv_full[c], 1e-12);
    double gw = 0, gb = 0;  // this process's rows only
    for (int64_t i = 0; i < nx; ++i) {
      gw += rx[i * C + c] * (x[i * C + c] - mean[c]) / std::sqrt(var[c] + eps);
      gb += rx[i * C + c];
    }
    EXPECT_NEAR(wv.grad()[c], gw, 1e-10);
    EXPECT_NEAR(bv.grad()[c], gb, 1e-10);
  }
  // A process without a real sample this step: zeros go into the sums, no gradient comes out.
  {
    std::vector<double> seen;
    BatchNormSync stand_in([&](double* d, int64_t n) { seen.insert(seen.end(), d, d + n); d[0] += n == C + 1 ? 5 : 0; },
                           false);
    TensorD rm3 = TensorD::zeros(Shape{C}), rv3 = TensorD::full(Shape{C}, 1.0);
    VarD xs(x, true), ws(w.clone(), true), bs(b.clone(), true);
    ag::sum(ag::mul(sparse_batch_norm(xs, ws, bs, rm3, rv3, true, 0.1, eps, false), VarD(rx))).backward();
    ASSERT_EQ(seen.size(), size_t(C + 1 + C + 2 * C));
    for (double v : seen) EXPECT_EQ(v, 0.0);
    for (int64_t i = 0; i < x.numel(); ++i) ASSERT_EQ(xs.grad()[i], 0.0);
    for (int64_t c = 0; c < C; ++c) EXPECT_EQ(ws.grad()[c], 0.0);
  }
  // Eval mode never synchronises.
  sparse_batch_norm(VarD(x), VarD(w), VarD(b), rm, rv, false, 0.1, eps, false);
  EXPECT_EQ(call, 3);
}

TEST(SparseBatchNormGrad, TrainEvalRelu) {
  for (bool training : {true, false})
    for (bool relu : {false, true}) {
      TensorD rm = rand_t(Shape{4}, 70), rv = TensorD::full(Shape{4}, 0.7);
      auto f = [&](const std::vector<VarD>& v) {
        TensorD m = rm.clone(), s = rv.clone();  // keep the statistics fixed between evaluations
        return sparse_batch_norm(v[0], v[1], v[2], m, s, training, 0.1, 1e-5, relu);
      };
      TensorD x = rand_t(Shape{37, 4}, 71);
      // Keep pre-activation values away from the ReLU kink.
      auto r = ag::grad_check(f, {x, rand_t(Shape{4}, 72), rand_t(Shape{4}, 73)}, 1e-6, 1e-5);
      EXPECT_TRUE(r.ok) << "training " << training << " relu " << relu << ": " << r.max_error << " " << r.worst;
    }
}

}  // namespace
}  // namespace dq::policy
