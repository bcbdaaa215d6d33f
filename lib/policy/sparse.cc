#include "policy/sparse.h"

#include <algorithm>
#include <array>
#include <numeric>

#include <fmt/format.h>

#include "core/error.h"
#include "core/parallel.h"

namespace dq::policy {
namespace {
constexpr int32_t kMaxCoord = (1 << 15) - 1;
inline uint64_t pack(int32_t b, int32_t x, int32_t y, int32_t z) {
  return (uint64_t(uint16_t(b)) << 48) | (uint64_t(uint16_t(x + 32768)) << 32) | (uint64_t(uint16_t(y + 32768)) << 16) |
         uint64_t(uint16_t(z + 32768));
}
inline uint64_t mix(uint64_t k) {
  k ^= k >> 33;
  k *= 0xff51afd7ed558ccdULL;
  k ^= k >> 33;
  k *= 0xc4ceb9fe1a85ec53ULL;
  k ^= k >> 33;
  return k;
}
constexpr uint64_t kEmpty = ~uint64_t(0);
inline int32_t floor_to(int32_t v, int32_t m) {
  int32_t q = v >= 0 ? v / m : -((-v + m - 1) / m);
  return q * m;
}
}  // namespace

CoordSet::CoordSet(std::vector<int32_t> coords, int stride) : c_(std::move(coords)), stride_(stride) {
  if (c_.size() % 4) throw Error(fmt::format("sparse: coordinate array of {} values is not n x 4", c_.size()));
  if (stride < 1) throw Error(fmt::format("sparse: tensor stride must be >= 1, got {}", stride));
  n_ = static_cast<int64_t>(c_.size() / 4);
  if (n_ > INT32_MAX / 2) throw Error(fmt::format("sparse: too many sites ({})", n_));
  keys_.resize(static_cast<size_t>(n_));
  for (int64_t i = 0; i < n_; ++i) {
    const int32_t* p = coord(i);
    if (p[0] < 0 || p[0] > 65535)
      throw Error(fmt::format("sparse: site {} has batch index {} outside [0, 65535]", i, p[0]));
    for (int a = 1; a < 4; ++a) {
      if (p[a] < -kMaxCoord || p[a] > kMaxCoord)
        throw Error(fmt::format("sparse: site {} coordinate {} outside [-{}, {}]", i, p[a], kMaxCoord, kMaxCoord));
      if (p[a] % stride)
        throw Error(fmt::format("sparse: site {} coordinate {} is not a multiple of the tensor stride {}", i, p[a],
                                stride));
    }
    const uint64_t k = pack(p[0], p[1], p[2], p[3]);
    keys_[static_cast<size_t>(i)] = k;
    if (i > 0 && !(keys_[static_cast<size_t>(i) - 1] < k)) sorted_ = false;
  }
  // Strictly increasing keys cannot repeat a site; otherwise the hash finds duplicates now.
  if (!sorted_) std::call_once(hash_once_, [this] { build_hash(); });
}

void CoordSet::build_hash() const {
  uint64_t cap = 16;
  while (cap < uint64_t(2 * n_)) cap <<= 1;
  slots_.assign(cap, Slot{kEmpty, -1});
  mask_ = cap - 1;
  for (int64_t i = 0; i < n_; ++i) {
    const uint64_t k = keys_[static_cast<size_t>(i)];
    for (uint64_t h = mix(k) & mask_;; h = (h + 1) & mask_) {
      if (slots_[h].key == kEmpty) {
        slots_[h] = Slot{k, static_cast<int32_t>(i)};
        break;
      }
      if (slots_[h].key == k) {
        const int32_t* p = coord(i);
        throw Error(fmt::format("sparse: duplicate site ({}, {}, {}, {}) at rows {} and {}", p[0], p[1], p[2], p[3],
                                slots_[h].row, i));
      }
    }
  }
}

int64_t CoordSet::find(int32_t b, int32_t x, int32_t y, int32_t z) const {
  if (x < -kMaxCoord || x > kMaxCoord || y < -kMaxCoord || y > kMaxCoord || z < -kMaxCoord || z > kMaxCoord) return -1;
  std::call_once(hash_once_, [this] { build_hash(); });
  uint64_t k = pack(b, x, y, z);
  for (uint64_t h = mix(k) & mask_;; h = (h + 1) & mask_) {
    const Slot& sl = slots_[h];
    if (sl.key == k) return sl.row;
    if (sl.key == kEmpty) return -1;
  }
}

std::vector<int64_t> CoordSet::batch_counts() const {
  std::vector<int64_t> n;
  for (int64_t i = 0; i < n_; ++i) {
    int32_t b = c_[4 * i];
    if (b >= static_cast<int32_t>(n.size())) n.resize(b + 1, 0);
    ++n[b];
  }
  return n;
}

CoordSetPtr downsample(const CoordSet& in) {
  int32_t s2 = 2 * in.stride();
  std::vector<std::array<int32_t, 4>> v(in.size());
  for (int64_t i = 0; i < in.size(); ++i) {
    const int32_t* p = in.coord(i);
    v[i] = {p[0], floor_to(p[1], s2), floor_to(p[2], s2), floor_to(p[3], s2)};
  }
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  std::vector<int32_t> c;
  c.reserve(4 * v.size());
  for (auto& a : v) c.insert(c.end(), a.begin(), a.end());
  return std::make_shared<CoordSet>(std::move(c), s2);
}

KernelMapPtr make_kernel_map(const CoordSet& in, const CoordSet& out, int kernel) {
  if (kernel < 1 || kernel > 3) throw Error(fmt::format("sparse: kernel size must be 1, 2 or 3, got {}", kernel));
  if (out.stride() != in.stride() && out.stride() != 2 * in.stride())
    throw Error(fmt::format("sparse: output stride {} must equal or double the input stride {}", out.stride(),
                            in.stride()));
  auto m = std::make_shared<KernelMap>();
  m->kernel = kernel;
  m->volume = kernel * kernel * kernel;
  m->n_in = in.size();
  m->n_out = out.size();
  int lo = kernel == 3 ? -1 : 0;
  int32_t s = in.stride();
  m->start.assign(m->volume + 1, 0);
  std::vector<std::vector<int32_t>> ins(m->volume), outs(m->volume);
  // A submanifold map (in = out, kernel 3) is symmetric: the pairs of offset -d are those of d
  // swapped, and the centre is the identity. Only the first half is looked up; the mirrored
  // offsets (k' = 26 - k) are filled from it below.
  const bool symmetric = &in == &out && kernel == 3;
  const int centre = m->volume / 2;
  auto mirrored = [&](int64_t k) { return symmetric && k > centre; };
  const int64_t computed = symmetric ? centre + 1 : m->volume;  // offsets [0, computed) are built
  // Both sets sorted: for each offset the output keys shifted by it are still sorted (adding
  // one vector to every site keeps the lexicographic order), so one merge with the input keys
  // finds every pair, in increasing output row and increasing input row at once (no probes, no
  // sort of the transposed order).
  if (in.sorted() && out.sorted()) {
    const int64_t ni = in.size(), no = out.size();
    parallel_for(m->volume, 1, [&](int64_t k0, int64_t k1) {
      for (int64_t k = k0; k < k1; ++k) {
        auto& ik = ins[k];
        auto& ok = outs[k];
        const int32_t dx = (lo + int(k / (kernel * kernel))) * s, dy = (lo + int(k / kernel % kernel)) * s,
                      dz = (lo + int(k % kernel)) * s;
        ik.reserve(static_cast<size_t>(std::min(ni, no)));
        ok.reserve(static_cast<size_t>(std::min(ni, no)));
        int64_t p = 0;
        for (int64_t o = 0; o < no && p < ni; ++o) {
          const int32_t* c = out.coord(o);
          const int32_t x = c[1] + dx, y = c[2] + dy, z = c[3] + dz;
          if (x < -kMaxCoord || x > kMaxCoord || y < -kMaxCoord || y > kMaxCoord || z < -kMaxCoord || z > kMaxCoord)
            continue;
          const uint64_t q = pack(c[0], x, y, z);
          while (p < ni && in.key(p) < q) ++p;
          if (p < ni && in.key(p) == q) {
            ik.push_back(static_cast<int32_t>(p));
            ok.push_back(static_cast<int32_t>(o));
          }
        }
      }
    });
    for (int k = 0; k < m->volume; ++k) m->start[k + 1] = m->start[k] + static_cast<int64_t>(ins[k].size());
    const int64_t total = m->start.back();
    m->in_idx.resize(total);
    m->out_idx.resize(total);
    parallel_for(m->volume, 1, [&](int64_t k0, int64_t k1) {
      for (int64_t k = k0; k < k1; ++k) {
        std::copy(ins[k].begin(), ins[k].end(), m->in_idx.begin() + m->start[k]);
        std::copy(outs[k].begin(), outs[k].end(), m->out_idx.begin() + m->start[k]);
      }
    });
    m->t_in = m->in_idx;  // already sorted by input row within each offset
    m->t_out = m->out_idx;
    return m;
  }
  // Offsets are independent: each is built (and its transposed order sorted) by one task.
  parallel_for(computed, 1, [&](int64_t k0, int64_t k1) {
    for (int64_t k = k0; k < k1; ++k) {
      auto& ik = ins[k];
      auto& ok = outs[k];
      if (symmetric && k == centre) {
        ik.resize(out.size());
        std::iota(ik.begin(), ik.end(), 0);
        ok = ik;
        continue;
      }
      int dx = lo + int(k / (kernel * kernel)), dy = lo + int(k / kernel % kernel), dz = lo + int(k % kernel);
      ik.reserve(out.size());
      ok.reserve(out.size());
      for (int64_t o = 0; o < out.size(); ++o) {
        const int32_t* p = out.coord(o);
        int64_t i = in.find(p[0], p[1] + dx * s, p[2] + dy * s, p[3] + dz * s);
        if (i >= 0) {
          ik.push_back(static_cast<int32_t>(i));
          ok.push_back(static_cast<int32_t>(o));
        }
      }
    }
  });
  auto size_of = [&](int64_t k) {
    return static_cast<int64_t>(mirrored(k) ? ins[m->volume - 1 - k].size() : ins[k].size());
  };
  for (int k = 0; k < m->volume; ++k) m->start[k + 1] = m->start[k] + size_of(k);
  m->in_idx.resize(m->start.back());
  m->out_idx.resize(m->start.back());
  m->t_in.resize(m->start.back());
  m->t_out.resize(m->start.back());
  parallel_for(computed, 1, [&](int64_t k0, int64_t k1) {
    std::vector<int32_t> perm;
    for (int64_t k = k0; k < k1; ++k) {
      int64_t b = m->start[k], n = static_cast<int64_t>(ins[k].size());
      std::copy(ins[k].begin(), ins[k].end(), m->in_idx.begin() + b);
      std::copy(outs[k].begin(), outs[k].end(), m->out_idx.begin() + b);
      perm.resize(n);
      std::iota(perm.begin(), perm.end(), 0);
      std::sort(perm.begin(), perm.end(), [&](int32_t a, int32_t c) { return ins[k][a] < ins[k][c]; });
      for (int64_t j = 0; j < n; ++j) {
        m->t_in[b + j] = ins[k][perm[j]];
        m->t_out[b + j] = outs[k][perm[j]];
      }
    }
  });
  if (symmetric)
    parallel_for(m->volume - 1 - centre, 1, [&](int64_t j0, int64_t j1) {
      for (int64_t j = j0; j < j1; ++j) {
        const int64_t k = centre + 1 + j, src = m->volume - 1 - k, b = m->start[k], bs = m->start[src];
        const int64_t n = m->start[k + 1] - b;
        // Offset -d's pairs sorted by output row are offset d's sorted by input row, swapped.
        std::copy_n(m->t_out.begin() + bs, n, m->in_idx.begin() + b);
        std::copy_n(m->t_in.begin() + bs, n, m->out_idx.begin() + b);
        std::copy_n(m->out_idx.begin() + bs, n, m->t_in.begin() + b);
        std::copy_n(m->in_idx.begin() + bs, n, m->t_out.begin() + b);
      }
    });
  return m;
}

CoordSetPtr SparseContext::downsample(const CoordSetPtr& in) {
  auto it = down_.find(in.get());
  if (it != down_.end()) return it->second;
  keep_.push_back(in);
  auto d = policy::downsample(*in);
  down_[in.get()] = d;
  return d;
}

KernelMapPtr SparseContext::kernel_map(const CoordSetPtr& in, const CoordSetPtr& out, int kernel) {
  auto key = std::make_tuple(in.get(), out.get(), kernel);
  auto it = maps_.find(key);
  if (it != maps_.end()) return it->second;
  keep_.push_back(in);
  keep_.push_back(out);
  auto m = make_kernel_map(*in, *out, kernel);
  maps_[key] = m;
  return m;
}

}  // namespace dq::policy
