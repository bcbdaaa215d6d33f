#include "data_formats/safetensors.h"

#include <algorithm>
#include <cstring>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dq::safetensors {

int64_t Entry::numel() const {
  // A zero dimension: no elements, however large the others (parse() bounds only the product of
  // the nonzero dimensions, which alone may overflow; found by tests/fuzz/safetensors).
  if (std::find(shape.begin(), shape.end(), 0) != shape.end()) return 0;
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

size_t dtype_size(const std::string& d) {
  if (d == "F64" || d == "I64" || d == "U64") return 8;
  if (d == "F32" || d == "I32" || d == "U32") return 4;
  if (d == "F16" || d == "BF16" || d == "I16" || d == "U16") return 2;
  if (d == "I8" || d == "U8" || d == "BOOL" || d == "F8_E4M3" || d == "F8_E5M2") return 1;
  throw Error(fmt::format("safetensors: unknown dtype '{}'", d));
}

std::string serialize(const File& f) {
  nlohmann::ordered_json h = nlohmann::ordered_json::object();
  if (!f.metadata.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (auto& [k, v] : f.metadata) m[k] = v;
    h["__metadata__"] = m;
  }
  uint64_t off = 0;
  for (auto& [name, e] : f.tensors) {
    size_t want = static_cast<size_t>(e.numel()) * dtype_size(e.dtype);
    if (e.data.size() != want)
      throw Error(fmt::format("safetensors: tensor '{}' has {} bytes, its shape and dtype need {}", name,
                              e.data.size(), want));
    h[name] = {{"dtype", e.dtype}, {"shape", e.shape}, {"data_offsets", {off, off + e.data.size()}}};
    off += e.data.size();
  }
  std::string header = h.dump();
  while (header.size() % 8) header += ' ';
  std::string out(8, '\0');
  uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  out += header;
  out.reserve(out.size() + off);
  for (auto& [name, e] : f.tensors) out += e.data;
  return out;
}

File parse(const std::string& bytes, const std::string& name) {
  if (bytes.size() < 8) throw Error(name, fmt::format("not a safetensors file: {} bytes, no header length", bytes.size()));
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= static_cast<uint64_t>(static_cast<uint8_t>(bytes[i])) << (8 * i);
  if (n > bytes.size() - 8 || n > (uint64_t(100) << 20))
    throw Error(name, fmt::format("safetensors header length {} exceeds the file ({} bytes)", n, bytes.size()));
  nlohmann::json h;
  try {
    h = nlohmann::json::parse(bytes.begin() + 8, bytes.begin() + 8 + static_cast<int64_t>(n));
  } catch (const std::exception& e) {
    throw Error(name, std::string("safetensors header is not valid JSON: ") + e.what());
  }
  if (!h.is_object()) throw Error(name, "safetensors header is not a JSON object");
  File f;
  uint64_t data_size = bytes.size() - 8 - n;
  const char* data = bytes.data() + 8 + n;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  for (auto it = h.begin(); it != h.end(); ++it) {
    if (it.key() == "__metadata__") {
      if (!it->is_object()) throw Error(name, "safetensors __metadata__ is not an object");
      for (auto m = it->begin(); m != it->end(); ++m) {
        if (!m->is_string()) throw Error(name, fmt::format("safetensors metadata '{}' is not a string", m.key()));
        f.metadata[m.key()] = m->get<std::string>();
      }
      continue;
    }
    const auto& t = *it;
    try {
      Entry e;
      e.dtype = t.at("dtype").get<std::string>();
      // Whole numbers only: nlohmann would truncate 2.5 to 2, and converting a float beyond the
      // integer's range (a dimension written as 4.6e19) is undefined (found by tests/fuzz/safetensors).
      for (const char* key : {"shape", "data_offsets"})
        for (const auto& d : t.at(key))
          if (!d.is_number_unsigned())
            throw Error(name, fmt::format("tensor '{}': {} must list whole numbers >= 0, not {}", it.key(), key, d.dump()));
      e.shape = t.at("shape").get<std::vector<int64_t>>();
      auto off = t.at("data_offsets").get<std::vector<uint64_t>>();
      if (off.size() != 2 || off[0] > off[1] || off[1] > data_size)
        throw Error(name, fmt::format("tensor '{}': data_offsets outside the data ({} bytes)", it.key(), data_size));
      for (int64_t d : e.shape)
        if (d < 0) throw Error(name, fmt::format("tensor '{}': negative dimension", it.key()));
      // The element count, checked as it is multiplied (a hostile shape would overflow it): the
      // nonzero dimensions' product times the item size must fit the data.
      uint64_t want = dtype_size(e.dtype);
      const bool empty = std::find(e.shape.begin(), e.shape.end(), 0) != e.shape.end();
      for (int64_t d : e.shape) {
        if (empty) break;  // no elements, whatever the other dimensions
        if (static_cast<uint64_t>(d) > data_size / want)
          throw Error(name, fmt::format("tensor '{}': shape {} of {} needs more than the {} bytes of data", it.key(),
                                        nlohmann::json(e.shape).dump(), e.dtype, data_size));
        want *= static_cast<uint64_t>(d);
      }
      if (empty) want = 0;
      if (off[1] - off[0] != want)
        throw Error(name, fmt::format("tensor '{}': {} bytes for shape {} of {} (needs {})", it.key(), off[1] - off[0],
                                      nlohmann::json(e.shape).dump(), e.dtype, want));
      e.data.assign(data + off[0], data + off[1]);
      ranges.push_back({off[0], off[1]});
      f.tensors[it.key()] = std::move(e);
    } catch (const nlohmann::json::exception& ex) {
      throw Error(name, fmt::format("tensor '{}': malformed header entry: {}", it.key(), ex.what()));
    }
  }
  std::sort(ranges.begin(), ranges.end());
  for (size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i].first < ranges[i - 1].second) throw Error(name, "safetensors tensors overlap in the data");
  return f;
}

File load(const std::string& path) { return parse(fs::read_file(path), path); }

void save(const std::string& path, const File& f) { fs::atomic_write(path, serialize(f)); }

Entry from_floats(const float* data, const std::vector<int64_t>& shape) {
  Entry e;
  e.dtype = "F32";
  e.shape = shape;
  e.data.resize(static_cast<size_t>(e.numel()) * 4);
  std::memcpy(e.data.data(), data, e.data.size());  // little-endian host
  return e;
}

uint16_t float_to_half(float f) {
  uint32_t x;
  std::memcpy(&x, &f, 4);
  const uint32_t sign = (x >> 16) & 0x8000u;
  const uint32_t exp = (x >> 23) & 0xFFu;
  uint32_t mant = x & 0x7FFFFFu;
  if (exp == 0xFF) return static_cast<uint16_t>(sign | 0x7C00u | (mant ? 0x200u : 0));  // inf / NaN
  int e = static_cast<int>(exp) - 127 + 15;
  if (e >= 31) return static_cast<uint16_t>(sign | 0x7C00u);  // overflow -> inf
  if (e <= 0) {  // subnormal half (or zero)
    if (e < -10) return static_cast<uint16_t>(sign);
    mant |= 0x800000u;
    const int shift = 14 - e;
    uint32_t h = mant >> shift;
    const uint32_t rem = mant & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rem > half || (rem == half && (h & 1u))) ++h;
    return static_cast<uint16_t>(sign | h);
  }
  uint32_t h = (static_cast<uint32_t>(e) << 10) | (mant >> 13);
  const uint32_t rem = mant & 0x1FFFu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1u))) ++h;  // may carry into the exponent (correct)
  return static_cast<uint16_t>(sign | h);
}

float half_to_float(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  uint32_t exp = (h >> 10) & 0x1Fu, mant = h & 0x3FFu, x;
  if (exp == 0) {
    if (mant == 0) {
      x = sign;
    } else {  // subnormal: normalise
      int e = -1;
      do {
        mant <<= 1;
        ++e;
      } while (!(mant & 0x400u));
      x = sign | (static_cast<uint32_t>(127 - 15 - e) << 23) | ((mant & 0x3FFu) << 13);
    }
  } else if (exp == 31) {
    x = sign | 0x7F800000u | (mant << 13);
  } else {
    x = sign | ((exp - 15 + 127) << 23) | (mant << 13);
  }
  float f;
  std::memcpy(&f, &x, 4);
  return f;
}

Entry from_floats_f16(const float* data, const std::vector<int64_t>& shape) {
  Entry e;
  e.dtype = "F16";
  e.shape = shape;
  const size_t n = static_cast<size_t>(e.numel());
  e.data.resize(n * 2);
  for (size_t i = 0; i < n; ++i) {
    const uint16_t h = float_to_half(data[i]);
    e.data[2 * i] = static_cast<char>(h & 0xFF);
    e.data[2 * i + 1] = static_cast<char>(h >> 8);
  }
  return e;
}

std::vector<float> to_floats(const Entry& e, const std::string& what) {
  std::vector<float> v(static_cast<size_t>(e.numel()));
  const auto u16 = [&](size_t i) {
    return static_cast<uint16_t>(static_cast<uint8_t>(e.data[2 * i]) | (static_cast<uint8_t>(e.data[2 * i + 1]) << 8));
  };
  if (e.dtype == "F32") {
    if (!v.empty()) std::memcpy(v.data(), e.data.data(), v.size() * 4);  // an empty vector's data() may be null
  } else if (e.dtype == "F16") {
    for (size_t i = 0; i < v.size(); ++i) v[i] = half_to_float(u16(i));
  } else if (e.dtype == "BF16") {
    for (size_t i = 0; i < v.size(); ++i) {
      const uint32_t x = static_cast<uint32_t>(u16(i)) << 16;
      std::memcpy(&v[i], &x, 4);
    }
  } else if (e.dtype == "F64") {
    for (size_t i = 0; i < v.size(); ++i) {
      double d;
      std::memcpy(&d, e.data.data() + 8 * i, 8);
      v[i] = static_cast<float>(d);
    }
  } else {
    throw Error(fmt::format("{}: dtype {} where F32 was expected", what, e.dtype));
  }
  return v;
}

}  // namespace dq::safetensors
