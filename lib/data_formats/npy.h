// data_formats: NumPy .npy files (format version 1.0/2.0), little-endian, C order.
// Read and written without numpy; what np.load / np.save produce and accept.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace dq::npy {

struct Array {
  std::string dtype;            // numpy descr: "<f4", "<f8", "<i4", "<i8", "|u1", "<u2", "<u4", "|b1"
  std::vector<int64_t> shape;
  std::vector<uint8_t> data;    // raw little-endian bytes, C order
  int64_t size() const;         // number of elements
  size_t item_size() const;
};

// Parses .npy bytes; `name` is used in error messages (dq::Error(name, ...)).
Array parse(const std::string& bytes, const std::string& name);

// The header of .npy bytes (for reading the data in place, e.g. from a mapped file): dtype,
// shape, and where the data starts; checks that the buffer holds all of it.
struct Header {
  std::string dtype;
  std::vector<int64_t> shape;
  size_t data_offset = 0;
  int64_t size() const;  // number of elements
};
Header parse_header(const char* bytes, size_t size, const std::string& name);
Array load(const std::string& path);
std::string serialize(const Array& a);
// Atomic write (temp + rename).
void save(const std::string& path, const Array& a);

// Converting helpers: any numeric dtype to double / to a typed array.
std::vector<double> to_doubles(const Array& a, const std::string& name);
Array from_doubles(const std::vector<double>& v, std::vector<int64_t> shape);   // "<f8"
Array from_floats(const std::vector<float>& v, std::vector<int64_t> shape);     // "<f4"
Array from_int32(const std::vector<int32_t>& v, std::vector<int64_t> shape);    // "<i4"

}  // namespace dq::npy

namespace dq::npy {
// A .npz archive (what np.savez writes: an uncompressed ZIP of "<name>.npy" members).
// Archives over 4 GiB are refused (no ZIP64).
std::string serialize_npz(const std::vector<std::pair<std::string, Array>>& arrays);
void save_npz(const std::string& path, const std::vector<std::pair<std::string, Array>>& arrays);
}  // namespace dq::npy
