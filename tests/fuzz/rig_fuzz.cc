// Fuzzes the rig file reader (lib/hw/rig.cc: parse_rig, its field tables and value checks) and
// workspace_of() on what it accepts.
#include "hw/rig.h"

#include <cmath>

#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const dq::hw::Rig r = dq::hw::parse_rig(dq::fuzz::bytes(data, size), "fuzz_rig.yaml");
    DQ_FUZZ_CHECK(r.backend == "sim" || r.backend == "real");
    DQ_FUZZ_CHECK(r.control_hz > 0 && r.control_hz <= 1000);
    const dq::hw::Workspace w = dq::hw::workspace_of(r);
    for (int k = 0; k < 3; ++k) DQ_FUZZ_CHECK(std::isfinite(w.lo[k]) && std::isfinite(w.hi[k]) && w.lo[k] < w.hi[k]);
  } catch (const dq::Error&) {
  }
  return 0;
}
