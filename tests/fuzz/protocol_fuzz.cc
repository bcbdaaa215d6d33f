// Fuzzes the evaluation protocol reader's parsing (deploy/protocol.h): parse_yaml() and the
// Protocol field table (core/config_table.h) that deploy::parse_protocol() reads a protocol with.
// parse_protocol() itself lives in dq_deploy, which needs the whole policy stack (dq_policy,
// dq_perception, ...); the checks it adds after the table (counts, repeated names) are not run
// here. See docs/fuzzing.md.
#include "deploy/protocol.h"

#include "core/config.h"
#include "core/config_table.h"
#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const nlohmann::json root = dq::config::parse_yaml(dq::fuzz::bytes(data, size), "fuzz_protocol.yaml");
    if (!root.is_object()) return 0;
    dq::deploy::Protocol p;
    dq::config_table::from_json(root, p, "fuzz_protocol.yaml");
    // The table written back (as the trial files and summaries name the protocol).
    (void)dq::config_table::to_json(p).dump();
  } catch (const dq::Error&) {
  }
  return 0;
}
