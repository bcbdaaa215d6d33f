#include "core/hash.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <string>

#include "core/error.h"

namespace dq {
namespace {

// FIPS 180-2 test vectors.
TEST(Sha256, KnownVectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  Sha256 h;
  std::string a(1000, 'a');
  for (int i = 0; i < 1000; ++i) h.update(a);
  EXPECT_EQ(h.hex(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

// Chunking does not change the digest (updates of every size from 0 to 200 bytes over a 1 MB
// message), a moved hasher carries its state, and the file hash equals the string hash.
TEST(Sha256, ChunkedMovedAndFileAgree) {
  std::string msg;
  for (int i = 0; i < (1 << 20); ++i) msg += static_cast<char>((i * 131) ^ (i >> 7));
  const std::string whole = sha256_hex(msg);
  Sha256 h;
  size_t at = 0;
  for (size_t step = 0; at < msg.size(); step = (step + 1) % 201) {
    size_t n = std::min(step, msg.size() - at);
    h.update(msg.data() + at, n);
    at += n;
  }
  Sha256 moved(std::move(h));
  EXPECT_EQ(moved.hex(), whole);
  // python3 -c "import hashlib;print(hashlib.sha256(b'a'*1000000).hexdigest())"
  std::string path = ::testing::TempDir() + "/dq_sha256_test.bin";
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_TRUE(f);
    std::string a(1000000, 'a');
    std::fwrite(a.data(), 1, a.size(), f);
    std::fclose(f);
  }
  EXPECT_EQ(sha256_file(path), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  std::remove(path.c_str());
  EXPECT_THROW(sha256_file(path), Error);
}

TEST(Crc32, MatchesZlibReference) {
  // zlib.crc32(b"123456789") == 0xCBF43926
  EXPECT_EQ(crc32("123456789", 9), 0xCBF43926u);
}

}  // namespace
}  // namespace dq
