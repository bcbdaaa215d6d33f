// run_dq: in-process dq with captured stdout/stderr. Compiled into test binaries that link
// the dq_cli object library (see tests/cli/CMakeLists.txt).
#include <unistd.h>

#include <cctype>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

#include "cli/command.h"
#include "tests/testing/testing.h"
#include "tests/testing/xr_client.h"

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

// xr_client.h's helpers that read the terminal of the dq command running in this process.
// The newest pairing URL (http://localhost:PORT/#pair=CODE) the dq command running in this
// process (run_dq) has printed on its terminal, waiting up to `seconds` for one; "" if none.
std::string pairing_url_on_terminal(int port, double seconds) {
  const std::string key = fmt::format("http://localhost:{}/#pair=", port);
  std::string url;
  wait_for(
      [&] {
        const std::string err = run_dq_stderr_so_far();
        const size_t at = err.rfind(key);
        if (at == std::string::npos) return false;
        size_t end = at + key.size();
        while (end < err.size() && (std::isalnum(static_cast<unsigned char>(err[end])) || err[end] == '-')) ++end;
        url = err.substr(at, end - at);
        return true;
      },
      seconds);
  return url;
}

// Connects to the server of the dq command running in this process as the operator's page
// does: with *session if it holds one (the page reconnecting), else paired first with the code
// its terminal shows (the session then kept in *session). Throws std::runtime_error if no
// pairing URL was printed or pairing was refused.
std::unique_ptr<XrClient> connect_as_page(int port, std::string* session, double seconds) {
  std::string mine;
  if (!session) session = &mine;
  if (session->empty()) {
    const std::string url = pairing_url_on_terminal(port, seconds);
    if (url.empty()) throw std::runtime_error(fmt::format("no pairing URL for port {} on the terminal", port));
    int status = 0;
    *session = xr_pair(port, url.substr(url.find("#pair=") + 6), &status);
    if (session->empty()) throw std::runtime_error(fmt::format("pairing on port {} refused (HTTP {})", port, status));
  }
  return connect_paired(port, *session);
}

}  // namespace dq::testing
