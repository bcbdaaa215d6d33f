#include "tests/testing/testing.h"

#include <unistd.h>

#include <cstdlib>
#include <random>

namespace dq::testing {

TempDir::TempDir(const std::string& tag) {
  std::random_device rd;
  auto base = std::filesystem::temp_directory_path();
  for (;;) {
    path_ = base / (tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(rd()));
    if (std::filesystem::create_directory(path_)) break;
  }
}

TempDir::~TempDir() {
  if (std::getenv("DQ_KEEP_TEST_DIRS")) return;
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::filesystem::path source_path(const std::string& rel) {
  return std::filesystem::path(DQ_SOURCE_DIR) / rel;
}

}  // namespace dq::testing
