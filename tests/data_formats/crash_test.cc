// SIGKILLs a writer process at random points, many times, and checks that recovery makes
// every episode valid again losing at most the one frame being written.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>

#include "core/rng.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"
#include "tests/testing/testing.h"

namespace dq::episode {
namespace {

namespace stdfs = std::filesystem;

// Starts the child, lets it run for `delay_us`, kills it; returns frames it reported committed.
// With `after_first_frame` the delay starts once the child has committed its first frame, so the
// kill lands mid-episode however slowly a loaded machine starts the child (under a parallel build
// the episode's creation alone could take longer than the whole delay).
int64_t run_and_kill(const stdfs::path& dir, int64_t delay_us, bool after_first_frame) {
  int pipefd[2];
  if (::pipe(pipefd) != 0) return -1;
  pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(pipefd[1], STDOUT_FILENO);
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    ::execl(DQ_WRITER_CHILD, DQ_WRITER_CHILD, dir.c_str(), "100000", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(pipefd[1]);
  int64_t committed = 0;
  std::string buf;
  auto drain = [&](int timeout_ms) {
    pollfd p{pipefd[0], POLLIN, 0};
    while (::poll(&p, 1, timeout_ms) > 0) {
      char tmp[4096];
      ssize_t r = ::read(pipefd[0], tmp, sizeof tmp);
      if (r <= 0) break;
      buf.append(tmp, static_cast<size_t>(r));
      timeout_ms = 0;
    }
  };
  // Wait until the child is running, then let it write for delay_us.
  while (buf.find('\n') == std::string::npos) {
    size_t before = buf.size();
    drain(5000);
    if (buf.size() == before) break;  // child died or hung
  }
  auto last_count = [&] {
    const size_t end = buf.rfind('\n');
    if (end == std::string::npos) return int64_t{0};
    const size_t begin = buf.rfind('\n', end - 1);
    return static_cast<int64_t>(std::stoll(buf.substr(begin == std::string::npos ? 0 : begin + 1, end)));
  };
  if (after_first_frame) {
    const auto t0 = std::chrono::steady_clock::now();
    while (last_count() < 1 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10)) drain(1);
  }
  auto start = std::chrono::steady_clock::now();
  while (std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - start).count() < delay_us)
    drain(0);
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  drain(0);  // lines written before the kill
  ::close(pipefd[0]);
  size_t end = buf.rfind('\n');
  if (end != std::string::npos) {
    size_t begin = buf.rfind('\n', end - 1);
    committed = std::stoll(buf.substr(begin == std::string::npos ? 0 : begin + 1, end));
  }
  return committed;
}

TEST(Crash, SigkillAtRandomPointsLosesAtMostOneFrame) {
  dq::testing::TempDir tmp;
  Rng rng(20261212);
  const int kRuns = 40;
  int with_frames = 0, with_loss = 0;
  for (int run = 0; run < kRuns; ++run) {
    stdfs::path ep = tmp / ("ep_" + std::to_string(run));
    // Mostly short runs (tens of frames) with some kills during start-up.
    int64_t delay = run % 8 == 0 ? static_cast<int64_t>(rng.below(2000)) : 2000 + static_cast<int64_t>(rng.below(60000));
    int64_t committed = run_and_kill(ep, delay, /*after_first_frame=*/run % 8 != 0);
    ASSERT_GE(committed, 0);
    if (!stdfs::exists(ep / "meta.json")) {
      // Killed before the episode existed: nothing was recorded, nothing can be lost.
      EXPECT_EQ(committed, 0) << "run " << run;
      continue;
    }
    ValidationReport v = validate(ep);
    EXPECT_FALSE(v.fatal()) << "run " << run << ": " << v.problems[0].where << ": " << v.problems[0].what;
    RecoveryReport r = recover(ep);
    EXPECT_LE(r.frames_lost, 1) << "run " << run;
    EXPECT_GE(r.frames_kept, committed) << "run " << run;
    EXPECT_LE(r.frames_kept, committed + 1) << "run " << run;
    EXPECT_TRUE(validate(ep).clean()) << "run " << run;
    Episode e = Episode::open(ep);
    EXPECT_EQ(e.num_frames(), r.frames_kept);
    for (int64_t i = 0; i < e.num_frames(); ++i) EXPECT_EQ(e.frame(i).seq, i);
    if (e.num_frames() > 0) {
      ++with_frames;
      EXPECT_NO_THROW(e.images(e.num_frames() - 1, 1));
    }
    with_loss += r.frames_lost > 0;
  }
  // The test must have exercised kills mid-episode, not only at start-up.
  EXPECT_GE(with_frames, kRuns / 2);
  std::printf("%d runs, %d with frames, %d lost the frame being written\n", kRuns, with_frames, with_loss);
}

}  // namespace
}  // namespace dq::episode
