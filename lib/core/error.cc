#include "core/error.h"

#include <cstdio>
#include <cstdlib>

namespace dq {

std::string Error::message() const {
  if (where_.empty()) return what();
  return where_ + ": " + what();
}

void invariant_failed(const char* expr, const char* file, int line) {
  std::fprintf(stderr, "dq: internal error: %s:%d: check failed: %s\n", file, line, expr);
  std::abort();
}

}  // namespace dq
