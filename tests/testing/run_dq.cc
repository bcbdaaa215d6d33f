// run_dq: in-process dq with captured stdout/stderr. Compiled into test binaries that link
// the dq_cli object library (see tests/cli/CMakeLists.txt).
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "cli/command.h"
#include "tests/testing/testing.h"

namespace dq::testing {
namespace {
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
  int code = dq::cli::run(argv);
  CliResult r;
  r.code = code;
  r.out = out.finish();
  r.err = err.finish();
  return r;
}

}  // namespace dq::testing
