// dq/core: version and build facts, for `dq --version` and provenance records.
#pragma once
#include <string>

namespace dq {

const char* version();       // "0.1.0"
const char* git_describe();  // commit the binary was built from ("…-dirty" if modified)
// Multi-line description: version, commit, compiler, flags, build type, thread count.
std::string build_facts();

}  // namespace dq
