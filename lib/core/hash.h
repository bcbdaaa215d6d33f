// dq/core: content hashes. SHA-256 for provenance (what a result was derived from), computed
// by OpenSSL (libcrypto's EVP interface, SHA-NI/AVX2 code paths where the CPU has them);
// CRC-32 (zlib's polynomial, as Python's zlib.crc32) for record integrity.
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace dq {

// Incremental SHA-256. Movable, not copyable; digest()/hex() finalise (no update after).
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(Sha256&& o) noexcept;
  Sha256& operator=(Sha256&& o) noexcept;
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void update(const void* data, size_t n);
  void update(std::string_view s) { update(s.data(), s.size()); }
  std::array<uint8_t, 32> digest();  // finalises
  std::string hex();                 // finalises; lowercase hex

 private:
  void* ctx_;  // EVP_MD_CTX*, kept out of this header
};

std::string sha256_hex(std::string_view data);
// Hex SHA-256 of a file's bytes; throws dq::Error naming the file if it cannot be read.
std::string sha256_file(const std::string& path);

uint32_t crc32(const void* data, size_t n, uint32_t seed = 0);

}  // namespace dq
