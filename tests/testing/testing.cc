#include "tests/testing/testing.h"

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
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

StdinFrom::StdinFrom(int fd) : saved_(dup(STDIN_FILENO)) {
  dup2(fd, STDIN_FILENO);
  clearerr(stdin);
}

StdinFrom::StdinFrom(const std::string& path) : saved_(dup(STDIN_FILENO)) {
  const int fd = open(path.c_str(), O_RDONLY);
  if (fd >= 0) {
    dup2(fd, STDIN_FILENO);
    close(fd);
  }
  clearerr(stdin);
}

StdinFrom::~StdinFrom() {
  if (saved_ < 0) return;
  dup2(saved_, STDIN_FILENO);
  close(saved_);
  clearerr(stdin);
}

std::filesystem::path source_path(const std::string& rel) {
  return std::filesystem::path(DQ_SOURCE_DIR) / rel;
}

}  // namespace dq::testing
