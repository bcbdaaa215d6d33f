// data_formats: safetensors files (https://github.com/huggingface/safetensors, the format
// Python's `safetensors` and PyTorch load): 8-byte little-endian header length N, an N-byte
// JSON header {"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, ...,
// "__metadata__": {str: str}} padded with spaces to a multiple of 8, then the raw
// little-endian tensor bytes (offsets relative to the end of the header).
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace dq::safetensors {

struct Entry {
  std::string dtype;           // "F32", "F64", "F16", "BF16", "I64", "I32", "I16", "I8", "U8", "BOOL"
  std::vector<int64_t> shape;  // [] for a scalar
  std::string data;            // raw little-endian bytes, C order
  int64_t numel() const;
};

struct File {
  std::map<std::string, Entry> tensors;  // by name
  std::map<std::string, std::string> metadata;
};

// Bytes per element of a dtype; throws dq::Error for an unknown one.
size_t dtype_size(const std::string& dtype);

std::string serialize(const File& f);
// Parses and validates (header bounds, JSON, dtypes, shape vs byte count, offsets inside the
// data and not overlapping); `name` is used in error messages.
File parse(const std::string& bytes, const std::string& name);
File load(const std::string& path);
// Atomic write (temp + rename).
void save(const std::string& path, const File& f);

// Helpers for float32 data. to_floats widens F16, BF16 and F64 entries.
Entry from_floats(const float* data, const std::vector<int64_t>& shape);
std::vector<float> to_floats(const Entry& e, const std::string& what);
// IEEE binary16 ("F16") from float32, rounded to nearest even (overflow to infinity).
Entry from_floats_f16(const float* data, const std::vector<int64_t>& shape);
uint16_t float_to_half(float f);
float half_to_float(uint16_t h);

}  // namespace dq::safetensors
