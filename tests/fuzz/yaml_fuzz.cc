// Fuzzes dq's YAML reader (lib/core/config.cc) that every config file goes through: parse_yaml()
// with its alias-expansion bounds, then apply_overrides() with the input's lines that look like
// `key.sub=value` overrides, and check_keys() of the document against itself.
#include "core/config.h"

#include <sstream>

#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string in = dq::fuzz::bytes(data, size);
  nlohmann::json j;
  try {
    j = dq::config::parse_yaml(in, "fuzz.yaml");
  } catch (const dq::Error&) {
    return 0;
  }
  try {
    dq::config::check_keys(j, j, "fuzz.yaml");
  } catch (const dq::Error&) {
  }
  std::istringstream lines(in);
  std::string line;
  for (int n = 0; n < 4 && std::getline(lines, line);) {
    if (line.find('=') == std::string::npos) continue;
    ++n;
    nlohmann::json k = j;
    try {
      dq::config::apply_overrides(k, {line}, false);
    } catch (const dq::UsageError&) {
    } catch (const dq::Error&) {
    }
  }
  return 0;
}
