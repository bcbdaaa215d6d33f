#include "perception/voxel.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::perception {
namespace {

constexpr int64_t kBias = int64_t{1} << 20;
constexpr uint64_t kEmpty = ~uint64_t{0};

inline uint64_t pack(int64_t x, int64_t y, int64_t z) {
  return (static_cast<uint64_t>(x + kBias) << 42) | (static_cast<uint64_t>(y + kBias) << 21) |
         static_cast<uint64_t>(z + kBias);
}

inline uint64_t mix(uint64_t k) {
  k ^= k >> 33;
  k *= 0xff51afd7ed558ccdULL;
  k ^= k >> 33;
  return k;
}

}  // namespace

void VoxelScratch::reserve(int64_t max_points) {
  size_t cap = 1024;
  while (cap < 2 * static_cast<size_t>(max_points) + 2) cap *= 2;
  keys.reserve(cap);
  slot_of.reserve(cap);
  slot_key.reserve(static_cast<size_t>(max_points));
  sums.reserve(6 * static_cast<size_t>(max_points));
  counts.reserve(static_cast<size_t>(max_points));
  order.reserve(static_cast<size_t>(max_points));
}

void VoxelArrays::reserve(int64_t max_voxels) {
  coords.reserve(3 * static_cast<size_t>(max_voxels));
  xyz.reserve(3 * static_cast<size_t>(max_voxels));
  rgb.reserve(3 * static_cast<size_t>(max_voxels));
}

void voxelize_into(const float* xyz, const float* rgb, int64_t n, float voxel_size, VoxelScratch* sc, VoxelArrays* out) {
  if (!(voxel_size > 0)) throw UsageError(fmt::format("voxel size must be positive, got {}", voxel_size));
  // Open-addressing table from packed voxel key to slot, grown at half load; sums per slot.
  // (Sized to the occupied voxels, not the points, so it stays in cache.) The table starts at
  // the size the previous call ended with, so a steady stream of similar clouds never regrows.
  size_t cap = std::max<size_t>(1024, sc->table);
  auto& keys = sc->keys;
  auto& slot_of = sc->slot_of;
  auto& slot_key = sc->slot_key;
  auto& sums = sc->sums;
  auto& counts = sc->counts;
  keys.assign(cap, kEmpty);
  slot_of.assign(cap, -1);
  slot_key.clear();
  sums.clear();
  counts.clear();
  auto grow = [&] {
    cap *= 2;
    keys.assign(cap, kEmpty);
    slot_of.assign(cap, -1);
    for (size_t s = 0; s < slot_key.size(); ++s) {
      size_t h = mix(slot_key[s]) & (cap - 1);
      while (keys[h] != kEmpty) h = (h + 1) & (cap - 1);
      keys[h] = slot_key[s];
      slot_of[h] = static_cast<int32_t>(s);
    }
  };
  const float inv = 1.0f / voxel_size;
  for (int64_t i = 0; i < n; ++i) {
    const float* p = xyz + 3 * i;
    float fx = std::floor(p[0] * inv), fy = std::floor(p[1] * inv), fz = std::floor(p[2] * inv);
    if (!(std::abs(fx) < kBias && std::abs(fy) < kBias && std::abs(fz) < kBias))
      throw Error(fmt::format("point {} ({}, {}, {}) is outside the voxel grid's range or not finite", i, p[0], p[1], p[2]));
    uint64_t key = pack(static_cast<int64_t>(fx), static_cast<int64_t>(fy), static_cast<int64_t>(fz));
    size_t h = mix(key) & (cap - 1);
    while (keys[h] != kEmpty && keys[h] != key) h = (h + 1) & (cap - 1);
    if (keys[h] == kEmpty) {
      if (2 * (slot_key.size() + 1) > cap) {
        grow();
        h = mix(key) & (cap - 1);
        while (keys[h] != kEmpty) h = (h + 1) & (cap - 1);
      }
      keys[h] = key;
      slot_of[h] = static_cast<int32_t>(slot_key.size());
      slot_key.push_back(key);
      sums.insert(sums.end(), 6, 0.0f);
      counts.push_back(0);
    }
    int32_t s = slot_of[h];
    float* a = &sums[6 * static_cast<size_t>(s)];
    const float* c = rgb + 3 * i;
    a[0] += p[0]; a[1] += p[1]; a[2] += p[2];
    a[3] += c[0]; a[4] += c[1]; a[5] += c[2];
    counts[s]++;
  }
  sc->table = cap;
  // Sort voxels by key = lexicographic (x, y, z).
  auto& order = sc->order;
  order.resize(slot_key.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int32_t>(i);
  std::sort(order.begin(), order.end(), [&](int32_t a, int32_t b) { return slot_key[a] < slot_key[b]; });
  const size_t m = order.size();
  out->coords.resize(3 * m);
  out->xyz.resize(3 * m);
  out->rgb.resize(3 * m);
  for (size_t j = 0; j < m; ++j) {
    int32_t s = order[j];
    uint64_t key = slot_key[s];
    out->coords[3 * j + 0] = static_cast<int32_t>(static_cast<int64_t>(key >> 42) - kBias);
    out->coords[3 * j + 1] = static_cast<int32_t>(static_cast<int64_t>((key >> 21) & ((1u << 21) - 1)) - kBias);
    out->coords[3 * j + 2] = static_cast<int32_t>(static_cast<int64_t>(key & ((1u << 21) - 1)) - kBias);
    const float* a = &sums[6 * static_cast<size_t>(s)];
    const float c = static_cast<float>(counts[s]);
    for (int k = 0; k < 3; ++k) {
      out->xyz[3 * j + k] = a[k] / c;
      out->rgb[3 * j + k] = a[3 + k] / c;
    }
  }
}

VoxelCloud voxelize(const PointCloud& cloud, float voxel_size) {
  VoxelScratch scratch;
  VoxelArrays v;
  voxelize_into(cloud.xyz.data(), cloud.rgb.data(), cloud.size(), voxel_size, &scratch, &v);
  VoxelCloud out;
  const int64_t m = v.size();
  out.coords = Eigen::Map<const Coords>(v.coords.data(), m, 3);
  out.xyz = Eigen::Map<const Points>(v.xyz.data(), m, 3);
  out.rgb = Eigen::Map<const Points>(v.rgb.data(), m, 3);
  return out;
}

}  // namespace dq::perception
