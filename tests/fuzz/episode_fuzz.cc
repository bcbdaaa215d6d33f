// Fuzzes the episode reader and validator (lib/data_formats: episode.cc, episode_json.cc,
// validate.cc, internal/record.cc, internal/png.cc). The input is an episode folder packed as
// "@@dq:<path>\n<bytes>" chunks (fuzz_util.h: meta.json, lowdim.bin, annotations.json,
// recovery.json, cameras/<cam>/{color,depth}/<seq>.png, ...), unpacked into a scratch folder;
// then validate() (images decoded), Episode::open() and the accessors a trainer uses (frames,
// images, hand arrays, content hash), and for a recoverable episode recover(). Property: after
// recover() the episode validates clean (what `dq data recover` promises).
#include <algorithm>

#include "core/error.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"
#include "tests/fuzz/fuzz_util.h"

namespace ep = dq::episode;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto dir = dq::fuzz::scratch_dir() / "ep_000000";
  dq::fuzz::unpack_into(dir, dq::fuzz::bytes(data, size));
  ep::ValidationReport report;
  try {
    report = ep::validate(dir, ep::ValidateOptions{.decode_images = true});
  } catch (const dq::Error&) {
    report.problems.push_back({"", "threw", ep::Severity::kFatal});
  }
  try {
    const ep::Episode e = ep::Episode::open(dir);
    (void)e.duration();
    (void)e.hand_states();
    (void)e.hand_actions();
    (void)e.content_hash();
    const int64_t n = std::min<int64_t>(e.num_frames(), 3);
    for (int64_t i = 0; i < n; ++i)
      for (int c = 0; c < static_cast<int>(e.meta().cameras.size()); ++c) {
        try {
          (void)e.images(i, c);
        } catch (const dq::Error&) {
        }
      }
  } catch (const dq::Error&) {
  }
  if (!report.fatal() && !report.clean()) {
    try {
      ep::recover(dir);
    } catch (const dq::Error&) {
      return 0;
    }
    const ep::ValidationReport after = ep::validate(dir);
    if (!after.clean())
      for (const auto& p : after.problems) std::fprintf(stderr, "after recover: %s: %s\n", p.where.c_str(), p.what.c_str());
    DQ_FUZZ_CHECK(after.clean());
  }
  return 0;
}
