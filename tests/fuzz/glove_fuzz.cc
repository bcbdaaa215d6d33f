// Fuzzes the gForce glove's byte-stream decoder (lib/hw/glove.cc: GloveParser::feed) with the
// input as the serial stream, and the mapper on every frame it yields. Properties: the counters
// add up, a decoded frame re-encodes (encode_glove_frame) to bytes that decode to the same frame,
// and mapped joint angles are finite and inside the ROHand's ranges.
#include "hw/glove.h"

#include <cmath>

#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  dq::hw::GloveCalibration cal;
  for (int c = 0; c < dq::hw::kGloveChannels; ++c) cal.open[c] = 1000 + 100 * c, cal.fist[c] = c % 2 ? 200 : 60000;
  dq::hw::GloveMapperOptions mo;
  dq::hw::GloveMapper mapper(cal, mo);
  dq::hw::GloveParser parser;
  int64_t frames = 0;
  for (size_t i = 0; i < size; ++i) {
    dq::hw::GloveFrame f;
    if (!parser.feed(data[i], &f)) continue;
    ++frames;
    DQ_FUZZ_CHECK(f.side >= -1 && f.side <= 1);
    dq::hw::GloveParser again;
    int got = 0;
    dq::hw::GloveFrame g;
    for (uint8_t byte : dq::hw::encode_glove_frame(f))
      if (again.feed(byte, &g)) ++got;
    DQ_FUZZ_CHECK(got == 1 && g.side == f.side && g.raw == f.raw);
    const auto q = mapper.map(f);
    for (int c = 0; c < dq::hw::kGloveChannels; ++c) {
      const auto& r = mo.ranges[c];
      const double lo = std::min(r.open_rad, r.bent_rad), hi = std::max(r.open_rad, r.bent_rad);
      DQ_FUZZ_CHECK(std::isfinite(q[c]) && q[c] >= lo - 1e-9 && q[c] <= hi + 1e-9);
    }
  }
  DQ_FUZZ_CHECK(parser.frames() == frames);
  return 0;
}
