// The restricted unpickler (data_formats/pickle.h) against hostile pickles: an 8-byte length that
// overflows the position, a list that holds itself through the memo, tuples nested 200,000 deep
// (read and destroyed without recursing), and a shared value doubled 60 times — each refused
// in one dq::Error naming the file; plain data still reads.
#include "data_formats/pickle.h"

#include <gtest/gtest.h>

#include <string>

#include "core/error.h"
#include "core/fs.h"
#include "tests/testing/testing.h"

namespace dq::pickle {
namespace {

using namespace std::string_literals;

std::string le8(uint64_t v) {
  std::string s;
  for (int i = 0; i < 8; ++i) s += static_cast<char>((v >> (8 * i)) & 0xff);
  return s;
}

std::string refused(const std::string& bytes) {
  try {
    parse(bytes, "hostile.pkl");
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "hostile.pkl");
    return e.what();
  }
  return "accepted";
}

TEST(Pickle, PlainDataStillReads) {
  // [1, 2.5, "ab"] as protocol 2: PROTO 2, EMPTY_LIST, MARK, K 1, G 2.5, X "ab", APPENDS, STOP.
  std::string b = "\x80\x02]q\x00(K\x01G"s;
  b += std::string("\x40\x04\x00\x00\x00\x00\x00\x00", 8);
  b += "X" + std::string("\x02\x00\x00\x00", 4) + "abe.";
  const auto v = parse(b, "ok.pkl");
  ASSERT_EQ(v->kind, Value::Kind::kList);
  ASSERT_EQ(v->items.size(), 3u);
  EXPECT_EQ(v->items[0]->i, 1);
  EXPECT_DOUBLE_EQ(v->items[1]->f, 2.5);
  EXPECT_EQ(v->items[2]->s, "ab");
}

// BINUNICODE8 / BINBYTES8 with a length near 2^64: position + length wraps around (it looped).
TEST(Pickle, ALengthThatOverflowsIsRefused) {
  for (const char op : {'\x8d', '\x8e', '\x96'})
    for (uint64_t n : {~uint64_t{0}, ~uint64_t{0} - 5, uint64_t{1} << 63}) {
      const std::string b = std::string("\x80\x04", 2) + op + le8(n) + "abc.";
      EXPECT_NE(refused(b).find("truncated pickle"), std::string::npos) << std::hex << n;
    }
}

// EMPTY_LIST, MEMOIZE, BINGET 0, APPEND: a list that contains itself (reading its numbers
// recursed without end and crashed).
TEST(Pickle, AListThatHoldsItselfIsRefused) {
  EXPECT_NE(refused("\x80\x04]\x94h\x00" "a."s).find("contains itself"), std::string::npos);
  // Through a second list: a = [b], b = [a].
  EXPECT_NE(refused("\x80\x04]\x94]\x94h\x00" "aa."s).find("contains itself"), std::string::npos);
}

// 200,000 MARKs and as many TUPLEs nest a tuple 200,000 deep: refused past 64 levels, and
// neither the refusal nor destroying what was read recurses (destroying it overflowed the stack).
TEST(Pickle, DeepNestingIsRefusedWithoutRecursing) {
  const int n = 200000;
  const std::string deep = "\x80\x04" + std::string(n, '(') + std::string(n, 't');
  EXPECT_NE(refused(deep + ".").find("deeper than 64"), std::string::npos);
  // The same, failing before STOP (an opcode this reader does not take): what was read is dropped.
  EXPECT_NE(refused(deep + "0.").find("unsupported pickle opcode"), std::string::npos);
  // 40 levels read fine.
  EXPECT_EQ(parse("\x80\x04" + std::string(40, '(') + std::string(40, 't') + ".", "ok.pkl")->kind, Value::Kind::kTuple);
}

// A tuple of two of the previous one, 60 times, through the memo: 600 bytes that expand to 2^61 values.
TEST(Pickle, ASharedValueDoubledSixtyTimesIsRefused) {
  std::string b = "\x80\x04(]\x94";  // MARK, memo 0: []
  for (int i = 1; i <= 60; ++i) {
    b += "(h";
    b += static_cast<char>(i - 1);
    b += "h";
    b += static_cast<char>(i - 1);
    b += "t\x94";  // (prev, prev), memo i
  }
  EXPECT_NE(refused(b + "t.").find("expands to more than"), std::string::npos);
}

// A .npy of format version 2 or 3 has a 4-byte header length at bytes 8..11; a 10- or 11-byte file
// was read past its end (seen by tests/fuzz/pickle under _GLIBCXX_ASSERTIONS; without them the
// stray bytes happened to give a length that was then refused: this test passes either way).
TEST(Pickle, ATruncatedVersion2NpyHeaderIsRefused) {
  dq::testing::TempDir tmp;
  for (const std::string b : {"\x93NUMPY\x02\x00\x00\x00"s, "\x93NUMPY\x03\x00\x00\x00\x00"s, "\x93NUMPY\x07\x00\x00\x00\x00\x00"s}) {
    const std::string path = (tmp / "short.npy").string();
    fs::atomic_write(path, b);
    try {
      load_npy_any(path);
      ADD_FAILURE() << b.size() << " bytes accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), path);
    }
  }
}

}  // namespace
}  // namespace dq::pickle
