// Fuzzes the .npy reader (lib/data_formats/npy.cc): parse(), parse_header(), to_doubles(), and
// the round trip serialize(parse(x)) == a re-parseable file holding the same array.
#include "data_formats/npy.h"

#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string in = dq::fuzz::bytes(data, size);
  try {
    const auto h = dq::npy::parse_header(in.data(), in.size(), "fuzz.npy");
    DQ_FUZZ_CHECK(h.data_offset <= in.size());
  } catch (const dq::Error&) {
  }
  try {
    const dq::npy::Array a = dq::npy::parse(in, "fuzz.npy");
    DQ_FUZZ_CHECK(a.data.size() == static_cast<size_t>(a.size()) * a.item_size());
    try {
      const auto v = dq::npy::to_doubles(a, "fuzz.npy");
      DQ_FUZZ_CHECK(static_cast<int64_t>(v.size()) == a.size());
    } catch (const dq::Error&) {
    }
    const dq::npy::Array b = dq::npy::parse(dq::npy::serialize(a), "round trip");
    DQ_FUZZ_CHECK(b.dtype == a.dtype && b.shape == a.shape && b.data == a.data);
  } catch (const dq::Error&) {
  }
  return 0;
}
