// run_dq: in-process dq with captured stdout/stderr. Compiled into test binaries that link
// the dq_cli object library (see tests/cli/CMakeLists.txt).
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <mutex>
#include <sstream>

#include "cli/command.h"
#include "tests/testing/testing.h"

namespace dq::testing {
namespace {
std::mutex g_mu;
std::string g_err_file;  // the capture file of the running command's stderr
struct Capture {
  int fd, saved;
  std::string file;
  explicit Capture(int target) : fd(target) {
    char tmpl[] = "/tmp/dq-capture-XXXXXX";
    int t = ::mkstemp(tmpl);
    file = tmpl;
    std::fflush(nullptr);
    saved = ::dup(fd);
    ::dup2(t, fd);
    ::close(t);
  }
  std::string finish() {
    std::fflush(nullptr);
    ::dup2(saved, fd);
    ::close(saved);
    std::ifstream in(file);
    std::stringstream ss;
    ss << in.rdbuf();
    ::unlink(file.c_str());
    return ss.str();
  }
};
}  // namespace

CliResult run_dq(const std::vector<std::string>& args) {
  std::vector<std::string> argv = {"dq"};
  argv.insert(argv.end(), args.begin(), args.end());
  Capture out(STDOUT_FILENO), err(STDERR_FILENO);
  {
    std::lock_guard<std::mutex> lk(g_mu);
    g_err_file = err.file;
  }
  int code = dq::cli::run(argv);
  {
    std::lock_guard<std::mutex> lk(g_mu);
    g_err_file.clear();
  }
  CliResult r;
  r.code = code;
  r.out = out.finish();
  r.err = err.finish();
  return r;
}

std::string run_dq_stderr_so_far() {
  std::lock_guard<std::mutex> lk(g_mu);
  if (g_err_file.empty()) return "";
  std::ifstream in(g_err_file);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace dq::testing
