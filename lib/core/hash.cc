#include "core/hash.h"

#include <openssl/err.h>
#include <openssl/evp.h>
#include <zlib.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <vector>

#include "core/error.h"

namespace dq {
namespace {
EVP_MD_CTX* ctx_of(void* p) { return static_cast<EVP_MD_CTX*>(p); }
[[noreturn]] void openssl_failed(const char* what) {
  throw Error(std::string("sha256: OpenSSL ") + what + " failed (error " + std::to_string(ERR_get_error()) + ")");
}
}  // namespace

Sha256::Sha256() : ctx_(EVP_MD_CTX_new()) {
  if (!ctx_) openssl_failed("EVP_MD_CTX_new");
  if (EVP_DigestInit_ex(ctx_of(ctx_), EVP_sha256(), nullptr) != 1) {
    EVP_MD_CTX_free(ctx_of(ctx_));
    openssl_failed("EVP_DigestInit_ex");
  }
}

Sha256::~Sha256() { EVP_MD_CTX_free(ctx_of(ctx_)); }

Sha256::Sha256(Sha256&& o) noexcept : ctx_(o.ctx_) { o.ctx_ = nullptr; }

Sha256& Sha256::operator=(Sha256&& o) noexcept {
  if (this != &o) {
    EVP_MD_CTX_free(ctx_of(ctx_));
    ctx_ = o.ctx_;
    o.ctx_ = nullptr;
  }
  return *this;
}

void Sha256::update(const void* data, size_t n) {
  if (!ctx_) throw Error("sha256: update on a moved-from hasher");
  if (n && EVP_DigestUpdate(ctx_of(ctx_), data, n) != 1) openssl_failed("EVP_DigestUpdate");
}

std::array<uint8_t, 32> Sha256::digest() {
  if (!ctx_) throw Error("sha256: digest of a moved-from hasher");
  std::array<uint8_t, 32> out;
  unsigned int len = 0;
  if (EVP_DigestFinal_ex(ctx_of(ctx_), out.data(), &len) != 1 || len != out.size()) openssl_failed("EVP_DigestFinal_ex");
  return out;
}

std::string Sha256::hex() {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (uint8_t b : digest()) { s += d[b >> 4]; s += d[b & 15]; }
  return s;
}

std::string sha256_hex(std::string_view data) {
  Sha256 h;
  h.update(data);
  return h.hex();
}

std::string sha256_file(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw Error(path, std::string("cannot open: ") + std::strerror(errno));
  Sha256 h;
  std::vector<char> buf(1 << 20);
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), f)) > 0) h.update(buf.data(), n);
  bool bad = std::ferror(f);
  std::fclose(f);
  if (bad) throw Error(path, "read error");
  return h.hex();
}

uint32_t crc32(const void* data, size_t n, uint32_t seed) {
  return static_cast<uint32_t>(::crc32(seed, static_cast<const Bytef*>(data), static_cast<uInt>(n)));
}

}  // namespace dq
