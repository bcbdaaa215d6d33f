#include "data_formats/npy.h"

#include <algorithm>
#include <cstring>
#include <string_view>
#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::npy {
namespace {

size_t dtype_size(const std::string& d) {
  if (d.size() < 3) return 0;
  char kind = d[1];
  if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b') return 0;
  try {
    return std::stoul(d.substr(2));
  } catch (...) {
    return 0;
  }
}

// Value of 'key' in the header dict literal: returns the raw text after "'key':".
std::string dict_value(const std::string& h, const std::string& key, const std::string& name) {
  auto p = h.find("'" + key + "'");
  if (p == std::string::npos) throw Error(name, "npy header has no '" + key + "'");
  p = h.find(':', p);
  if (p == std::string::npos) throw Error(name, "malformed npy header");
  ++p;
  while (p < h.size() && h[p] == ' ') ++p;
  return h.substr(p);
}

// A zero dimension makes an empty array whatever the others are, and parse_header() bounds only
// the product of the nonzero ones: their product alone may overflow (found by tests/fuzz/npy).
int64_t shape_size(const std::vector<int64_t>& shape) {
  if (std::find(shape.begin(), shape.end(), 0) != shape.end()) return 0;
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

}  // namespace

int64_t Array::size() const { return shape_size(shape); }
size_t Array::item_size() const { return dtype_size(dtype); }

Header parse_header(const char* data, size_t size, const std::string& name) {
  const std::string_view b(data, size);
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0) throw Error(name, "not a .npy file (bad magic)");
  int major = static_cast<uint8_t>(b[6]);
  size_t hlen, hstart;
  if (major == 1) {
    hlen = static_cast<uint8_t>(b[8]) | (static_cast<uint8_t>(b[9]) << 8);
    hstart = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) throw Error(name, "truncated .npy header");
    hlen = 0;
    for (int i = 0; i < 4; ++i) hlen |= static_cast<size_t>(static_cast<uint8_t>(b[8 + i])) << (8 * i);
    hstart = 12;
  } else {
    throw Error(name, fmt::format("unsupported .npy format version {}", major));
  }
  if (hstart + hlen > b.size()) throw Error(name, "truncated .npy header");
  std::string h(b.substr(hstart, hlen));
  Header a;
  std::string d = dict_value(h, "descr", name);
  if (d.empty() || d[0] != '\'') throw Error(name, "npy descr is not a simple dtype (structured arrays unsupported)");
  a.dtype = d.substr(1, d.find('\'', 1) - 1);
  if (a.dtype.size() >= 1 && a.dtype[0] == '>') throw Error(name, "big-endian .npy arrays are not supported");
  if (a.dtype.size() >= 1 && a.dtype[0] == '=') a.dtype[0] = '<';
  if (!dtype_size(a.dtype)) throw Error(name, "unsupported npy dtype '" + a.dtype + "'");
  std::string fo = dict_value(h, "fortran_order", name);
  if (fo.rfind("True", 0) == 0) throw Error(name, "Fortran-ordered .npy arrays are not supported");
  std::string sh = dict_value(h, "shape", name);
  auto lp = sh.find('('), rp = sh.find(')');
  if (lp == std::string::npos || rp == std::string::npos) throw Error(name, "malformed npy shape");
  std::string inner = sh.substr(lp + 1, rp - lp - 1);
  size_t pos = 0;
  while (pos < inner.size()) {
    while (pos < inner.size() && (inner[pos] == ' ' || inner[pos] == ',')) ++pos;
    if (pos >= inner.size()) break;
    size_t end = pos;
    while (end < inner.size() && std::isdigit(static_cast<unsigned char>(inner[end]))) ++end;
    if (end == pos) throw Error(name, "malformed npy shape '" + inner + "'");
    if (end - pos > 18) throw Error(name, fmt::format("npy shape '{}': a dimension out of range", inner.substr(0, 80)));
    a.shape.push_back(std::stoll(inner.substr(pos, end - pos)));
    pos = end;
  }
  a.data_offset = hstart + hlen;
  // The element count, checked as it is multiplied (a hostile shape would overflow it and pass):
  // the nonzero dimensions' product times the item size must fit the bytes after the header.
  const uint64_t have = b.size() - a.data_offset;
  uint64_t need = dtype_size(a.dtype);
  const bool empty = std::find(a.shape.begin(), a.shape.end(), 0) != a.shape.end();
  for (int64_t d : a.shape) {
    if (empty) break;  // no elements, whatever the other dimensions
    if (static_cast<uint64_t>(d) > have / need)
      throw Error(name, fmt::format("npy shape ({}) of {} needs more than the {} bytes of data", inner.substr(0, 80), a.dtype, have));
    need *= static_cast<uint64_t>(d);
  }
  if (empty) need = 0;
  if (have < need) throw Error(name, fmt::format("truncated .npy data: need {} bytes, have {}", need, have));
  return a;
}

int64_t Header::size() const { return shape_size(shape); }

Array parse(const std::string& b, const std::string& name) {
  Header h = parse_header(b.data(), b.size(), name);
  Array a;
  a.dtype = h.dtype;
  a.shape = h.shape;
  size_t need = static_cast<size_t>(a.size()) * a.item_size();
  a.data.assign(b.begin() + h.data_offset, b.begin() + h.data_offset + need);
  return a;
}

Array load(const std::string& path) { return parse(fs::read_file(path), path); }

std::string serialize(const Array& a) {
  // numpy writes "()" for 0-D, "(3,)" for 1-D and "(2, 3)" for 2-D.
  std::string shape = "(";
  for (size_t i = 0; i < a.shape.size(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape[i]);
  if (a.shape.size() == 1) shape += ",";
  shape += ")";
  std::string h = "{'descr': '" + a.dtype + "', 'fortran_order': False, 'shape': " + shape + ", }";
  size_t total = 10 + h.size() + 1;
  size_t pad = (64 - total % 64) % 64;
  h += std::string(pad, ' ') + "\n";
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  out += static_cast<char>(h.size() & 0xff);
  out += static_cast<char>((h.size() >> 8) & 0xff);
  out += h;
  out.append(reinterpret_cast<const char*>(a.data.data()), a.data.size());
  return out;
}

void save(const std::string& path, const Array& a) { fs::atomic_write(path, serialize(a), false); }

std::vector<double> to_doubles(const Array& a, const std::string& name) {
  std::vector<double> v(static_cast<size_t>(a.size()));
  const uint8_t* p = a.data.data();
  char kind = a.dtype[1];
  size_t sz = a.item_size();
  for (size_t i = 0; i < v.size(); ++i, p += sz) {
    if (kind == 'f' && sz == 4) { float f; std::memcpy(&f, p, 4); v[i] = f; }
    else if (kind == 'f' && sz == 8) { std::memcpy(&v[i], p, 8); }
    else if (kind == 'i' && sz == 1) { v[i] = static_cast<int8_t>(*p); }
    else if (kind == 'i' && sz == 2) { int16_t x; std::memcpy(&x, p, 2); v[i] = x; }
    else if (kind == 'i' && sz == 4) { int32_t x; std::memcpy(&x, p, 4); v[i] = x; }
    else if (kind == 'i' && sz == 8) { int64_t x; std::memcpy(&x, p, 8); v[i] = static_cast<double>(x); }
    else if ((kind == 'u' || kind == 'b') && sz == 1) { v[i] = *p; }
    else if (kind == 'u' && sz == 2) { uint16_t x; std::memcpy(&x, p, 2); v[i] = x; }
    else if (kind == 'u' && sz == 4) { uint32_t x; std::memcpy(&x, p, 4); v[i] = x; }
    else if (kind == 'u' && sz == 8) { uint64_t x; std::memcpy(&x, p, 8); v[i] = static_cast<double>(x); }
    else throw Error(name, "cannot convert npy dtype '" + a.dtype + "' to numbers");
  }
  return v;
}

template <class T>
static Array from_vec(const std::vector<T>& v, std::vector<int64_t> shape, const char* dtype) {
  Array a;
  a.dtype = dtype;
  a.shape = std::move(shape);
  DQ_CHECK(static_cast<size_t>(a.size()) == v.size());
  a.data.resize(v.size() * sizeof(T));
  std::memcpy(a.data.data(), v.data(), a.data.size());
  return a;
}

Array from_doubles(const std::vector<double>& v, std::vector<int64_t> shape) { return from_vec(v, std::move(shape), "<f8"); }
Array from_floats(const std::vector<float>& v, std::vector<int64_t> shape) { return from_vec(v, std::move(shape), "<f4"); }
Array from_int32(const std::vector<int32_t>& v, std::vector<int64_t> shape) { return from_vec(v, std::move(shape), "<i4"); }

}  // namespace dq::npy

#include "core/hash.h"

namespace dq::npy {
namespace {
void le16(std::string& s, uint32_t v) { s += static_cast<char>(v & 0xff); s += static_cast<char>((v >> 8) & 0xff); }
void le32(std::string& s, uint32_t v) { le16(s, v & 0xffff); le16(s, v >> 16); }
}  // namespace

std::string serialize_npz(const std::vector<std::pair<std::string, Array>>& arrays) {
  std::string out, central;
  // DOS date/time of 1980-01-01 00:00 keeps archives reproducible.
  const uint32_t dos_time = 0, dos_date = (0 << 9) | (1 << 5) | 1;
  for (const auto& [name, arr] : arrays) {
    std::string data = serialize(arr);
    std::string fname = name + ".npy";
    if (out.size() + data.size() > 0xFFFF0000ull) throw Error(name, "archive would exceed 4 GiB (ZIP64 unsupported)");
    uint32_t crc = crc32(data.data(), data.size());
    uint32_t offset = static_cast<uint32_t>(out.size());
    le32(out, 0x04034b50); le16(out, 20); le16(out, 0); le16(out, 0);  // stored
    le16(out, dos_time); le16(out, dos_date);
    le32(out, crc); le32(out, static_cast<uint32_t>(data.size())); le32(out, static_cast<uint32_t>(data.size()));
    le16(out, static_cast<uint32_t>(fname.size())); le16(out, 0);
    out += fname;
    out += data;
    le32(central, 0x02014b50); le16(central, 20); le16(central, 20); le16(central, 0); le16(central, 0);
    le16(central, dos_time); le16(central, dos_date);
    le32(central, crc); le32(central, static_cast<uint32_t>(data.size())); le32(central, static_cast<uint32_t>(data.size()));
    le16(central, static_cast<uint32_t>(fname.size())); le16(central, 0); le16(central, 0); le16(central, 0); le16(central, 0);
    le32(central, 0); le32(central, offset);
    central += fname;
  }
  uint32_t cd_offset = static_cast<uint32_t>(out.size());
  out += central;
  le32(out, 0x06054b50); le16(out, 0); le16(out, 0);
  le16(out, static_cast<uint32_t>(arrays.size())); le16(out, static_cast<uint32_t>(arrays.size()));
  le32(out, static_cast<uint32_t>(central.size())); le32(out, cd_offset); le16(out, 0);
  return out;
}

void save_npz(const std::string& path, const std::vector<std::pair<std::string, Array>>& arrays) {
  fs::atomic_write(path, serialize_npz(arrays), false);
}

}  // namespace dq::npy
