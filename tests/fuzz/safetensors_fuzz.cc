// Fuzzes the safetensors reader (lib/data_formats/safetensors.cc): parse(), numel(), to_floats(),
// and the round trip parse(serialize(parse(x))).
#include "data_formats/safetensors.h"

#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string in = dq::fuzz::bytes(data, size);
  try {
    const dq::safetensors::File f = dq::safetensors::parse(in, "fuzz.safetensors");
    for (const auto& [name, e] : f.tensors) {
      DQ_FUZZ_CHECK(e.data.size() == static_cast<size_t>(e.numel()) * dq::safetensors::dtype_size(e.dtype));
      try {
        const auto v = dq::safetensors::to_floats(e, name);
        DQ_FUZZ_CHECK(static_cast<int64_t>(v.size()) == e.numel());
      } catch (const dq::Error&) {
      }
    }
    const dq::safetensors::File g = dq::safetensors::parse(dq::safetensors::serialize(f), "round trip");
    DQ_FUZZ_CHECK(g.tensors.size() == f.tensors.size() && g.metadata == f.metadata);
    for (const auto& [name, e] : f.tensors) {
      const auto& o = g.tensors.at(name);
      DQ_FUZZ_CHECK(o.dtype == e.dtype && o.shape == e.shape && o.data == e.data);
    }
  } catch (const dq::Error&) {
  }
  return 0;
}
