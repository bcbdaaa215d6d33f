// Shared test helpers: temporary directories, running dq in-process, source paths.
#pragma once
#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

namespace dq::testing {

// A fresh empty directory under the system temp dir, removed when the object dies
// (kept if env DQ_KEEP_TEST_DIRS is set, for debugging).
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "dq");
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& s) const { return path_ / s; }

 private:
  std::filesystem::path path_;
};

// Path of a file in the source tree (e.g. "sample_data").
std::filesystem::path source_path(const std::string& rel);

// Standard input taken from an open file descriptor (e.g. a pipe, a pseudo-terminal) or from a
// path (default /dev/null: no terminal, nothing to read) for the object's life, then restored.
class StdinFrom {
 public:
  explicit StdinFrom(int fd);
  explicit StdinFrom(const std::string& path = "/dev/null");
  ~StdinFrom();
  StdinFrom(const StdinFrom&) = delete;
  StdinFrom& operator=(const StdinFrom&) = delete;

 private:
  int saved_ = -1;
};

struct CliResult {
  int code;
  std::string out, err;
};
// Runs `dq args...` in-process (dq::cli::run), capturing stdout and stderr.
// Only for test binaries that link the dq_cli object library.
CliResult run_dq(const std::vector<std::string>& args);
// What the dq command running in this process (run_dq, on another thread) has written to stderr
// so far — its terminal, as the operator sees it; "" when none runs.
std::string run_dq_stderr_so_far();

// Polls f every 5 ms until it holds or `seconds` pass; returns its last value.
template <class F>
bool wait_for(F f, double seconds = 2.0) {
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(seconds)) {
    if (f()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return f();
}

}  // namespace dq::testing
