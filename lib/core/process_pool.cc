#include "core/process_pool.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "core/log.h"

namespace dq {

namespace {

bool write_all(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    ssize_t n = ::write(fd, s.data() + off, s.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

// The child's life: its jobs in order, each result as "<index> <line>\n" on the pipe.
[[noreturn]] void worker(int w, int workers, size_t num_jobs, const std::function<std::string(size_t)>& run, int fd) {
  int code = 0;
  try {
    for (size_t i = static_cast<size_t>(w); i < num_jobs; i += static_cast<size_t>(workers)) {
      std::string line = run(i);
      if (line.find('\n') != std::string::npos) throw Error(fmt::format("job {}: result has a line break", i));
      if (!write_all(fd, fmt::format("{} {}\n", i, line))) throw Error("lost the pipe to the parent process");
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "%s: error: %s\n", log::prefix().c_str(), e.message().c_str());
    code = 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", log::prefix().c_str(), e.what());
    code = 1;
  }
  ::close(fd);
  std::fflush(nullptr);
  ::_exit(code);
}

}  // namespace

int run_in_processes(int workers, size_t num_jobs, const std::function<std::string(size_t)>& run,
                     const std::function<void(size_t, const std::string&)>& on_result) {
  if (workers < 1 || num_jobs == 0) return 0;
  int fds[2];
  if (::pipe(fds) != 0) throw Error(fmt::format("pipe: {}", std::strerror(errno)));
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    std::fflush(nullptr);  // (or the children would print the parent's buffered output again)
    pid_t pid = ::fork();
    if (pid < 0) {
      int err = errno;
      ::close(fds[1]);
      for (pid_t p : pids) ::waitpid(p, nullptr, 0);
      ::close(fds[0]);
      throw Error(fmt::format("fork: {}", std::strerror(err)));
    }
    if (pid == 0) {
      ::close(fds[0]);
      worker(w, workers, num_jobs, run, fds[1]);
    }
    pids.push_back(pid);
  }
  ::close(fds[1]);
  std::string buf;
  char chunk[4096];
  for (;;) {
    ssize_t n = ::read(fds[0], chunk, sizeof(chunk));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    buf.append(chunk, static_cast<size_t>(n));
    for (size_t nl; (nl = buf.find('\n')) != std::string::npos;) {
      const std::string line = buf.substr(0, nl);
      buf.erase(0, nl + 1);
      const size_t sp = line.find(' ');
      on_result(std::stoul(line.substr(0, sp)), sp == std::string::npos ? std::string() : line.substr(sp + 1));
    }
  }
  ::close(fds[0]);
  int failed = 0;
  for (pid_t p : pids) {
    int st = 0;
    while (::waitpid(p, &st, 0) < 0 && errno == EINTR) {
    }
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) ++failed;
  }
  return failed;
}

}  // namespace dq
