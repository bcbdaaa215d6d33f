// Fuzzes the restricted unpickler (lib/data_formats/pickle.cc): parse() of a pickle stream, or,
// for input starting with the .npy magic, load_npy_any() of it as a file (an object .npy holds a
// pickle after its header); then the accessors a reader uses on the result.
#include "data_formats/pickle.h"

#include <cstring>

#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

void use(const dq::pickle::ValuePtr& v) {
  DQ_FUZZ_CHECK(v != nullptr);
  try {
    (void)v->numbers("fuzz");
  } catch (const dq::Error&) {
  }
  try {
    (void)v->array_shape();
  } catch (const dq::Error&) {
  }
  (void)v->get("extrinsics");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string in = dq::fuzz::bytes(data, size);
  try {
    if (in.size() >= 6 && std::memcmp(in.data(), "\x93NUMPY", 6) == 0) {
      const auto path = dq::fuzz::scratch_dir() / "input.npy";
      dq::fuzz::write_file(path, in);
      use(dq::pickle::load_npy_any(path.string()));
    } else {
      use(dq::pickle::parse(in, "fuzz.pkl"));
    }
  } catch (const dq::Error&) {
  }
  return 0;
}
