#include "data_formats/npy.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace dq::npy {
namespace {

// Bytes numpy 1.24 writes for np.save(np.array([7, 8, 9], dtype='<i4')).
std::string numpy_i4_789() {
  std::string h = "{'descr': '<i4', 'fortran_order': False, 'shape': (3,), }";
  h += std::string(117 - h.size(), ' ') + "\n";
  std::string b = std::string("\x93NUMPY\x01\x00", 8) + std::string("\x76\x00", 2) + h;
  b += std::string("\x07\x00\x00\x00\x08\x00\x00\x00\x09\x00\x00\x00", 12);
  return b;
}

TEST(Npy, SerializesExactlyAsNumpy) {
  std::string want = numpy_i4_789();
  ASSERT_EQ(want.size(), 140u);
  EXPECT_EQ(serialize(from_int32({7, 8, 9}, {3})), want);
}

TEST(Npy, ParsesNumpyBytesAndRoundTrips2D) {
  Array a = parse(numpy_i4_789(), "x.npy");
  EXPECT_EQ(a.dtype, "<i4");
  EXPECT_EQ(a.shape, (std::vector<int64_t>{3}));
  EXPECT_EQ(to_doubles(a, ""), (std::vector<double>{7, 8, 9}));
  Array m = from_doubles({1.5, -2, 3.25, 4, 5, 6}, {2, 3});
  Array back = parse(serialize(m), "m.npy");
  EXPECT_EQ(back.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(to_doubles(back, ""), (std::vector<double>{1.5, -2, 3.25, 4, 5, 6}));
}

TEST(Npy, RefusesDamagedOrUnsupported) {
  std::string b = numpy_i4_789();
  EXPECT_THROW(parse(b.substr(0, 130), "t.npy"), Error);  // truncated data
  EXPECT_THROW(parse("hello", "t.npy"), Error);
  std::string fortran = b;
  fortran.replace(fortran.find("False"), 5, "True ");
  EXPECT_THROW(parse(fortran, "t.npy"), Error);
  std::string big = b;
  big.replace(big.find("<i4"), 3, ">i4");
  EXPECT_THROW(parse(big, "t.npy"), Error);
}

// A shape whose element count overflows 64 bits (2^32 x 2^32 x 16 wraps to 0, and so "needed" no
// data), or a dimension past int64: refused naming the file, not read as an empty array.
TEST(Npy, AShapeWhoseCountOverflowsIsRefused) {
  const std::string b = numpy_i4_789();
  for (const std::string shape : {"(4294967296, 4294967296, 16)", "(2, 4611686018427387904)", "(99999999999999999999,)",
                                  "(3, 3)"}) {
    std::string h = b;
    h.replace(h.find("(3,)"), 4, shape);
    h.erase(127, shape.size() - 4);  // padding taken out before the header's '\n': its length stays
    try {
      parse(h, "hostile.npy");
      FAIL() << shape << ": accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), "hostile.npy") << shape;
    }
  }
  std::string empty = b;  // a zero dimension with huge others is an empty array, not an overflow
  empty.replace(empty.find("(3,)"), 4, "(0, 4294967296, 4294967296)");
  empty.erase(127, 23);
  EXPECT_EQ(parse(empty, "ok.npy").size(), 0);
  // The zero last: the other dimensions' product overflows int64 on the way (undefined behaviour,
  // found by tests/fuzz/npy under UBSan: tests/fuzz/corpus/npy/crash_zero_dim_overflow).
  std::string empty_last = b;
  empty_last.replace(empty_last.find("(3,)"), 4, "(4294967296, 4294967296, 0)");
  empty_last.erase(127, 23);
  EXPECT_EQ(parse(empty_last, "ok.npy").size(), 0);
  EXPECT_EQ(parse_header(empty_last.data(), empty_last.size(), "ok.npy").size(), 0);
}

TEST(Npz, IsAStoredZipOfNpyMembers) {
  std::string z = serialize_npz({{"a", from_int32({7, 8, 9}, {3})}});
  // local header signature, member name, the member's bytes, end-of-central-directory.
  EXPECT_EQ(z.substr(0, 4), std::string("PK\x03\x04", 4));
  EXPECT_NE(z.find("a.npy"), std::string::npos);
  EXPECT_NE(z.find(numpy_i4_789()), std::string::npos);
  EXPECT_EQ(z.substr(z.size() - 22, 4), std::string("PK\x05\x06", 4));
}

}  // namespace
}  // namespace dq::npy
