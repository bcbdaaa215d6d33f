// dq/core: content hashes. SHA-256 for provenance (what a result was derived from),
// CRC-32 (zlib's polynomial, as Python's zlib.crc32) for record integrity.
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace dq {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, size_t n);
  void update(std::string_view s) { update(s.data(), s.size()); }
  std::array<uint8_t, 32> digest();  // finalises
  std::string hex();                 // finalises; lowercase hex

 private:
  void block(const uint8_t* p);
  uint32_t h_[8];
  uint8_t buf_[64];
  size_t buf_len_ = 0;
  uint64_t total_ = 0;
};

std::string sha256_hex(std::string_view data);
// Hex SHA-256 of a file's bytes; throws dq::Error naming the file if it cannot be read.
std::string sha256_file(const std::string& path);

uint32_t crc32(const void* data, size_t n, uint32_t seed = 0);

}  // namespace dq
