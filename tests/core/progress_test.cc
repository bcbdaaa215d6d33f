// Progress in non-TTY mode (as in CI and logs): periodic lines with count, rate and ETA.
#include "core/progress.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/log.h"

namespace dq {
namespace {

std::string capture_stderr(const std::function<void()>& fn) {
  char tmpl[] = "/tmp/dq-progress-XXXXXX";
  int fd = ::mkstemp(tmpl);
  std::fflush(stderr);
  int saved = ::dup(STDERR_FILENO);
  ::dup2(fd, STDERR_FILENO);
  fn();
  std::fflush(stderr);
  ::dup2(saved, STDERR_FILENO);
  ::close(saved);
  ::close(fd);
  std::ifstream in(tmpl);
  std::stringstream ss;
  ss << in.rdbuf();
  ::unlink(tmpl);
  return ss.str();
}

TEST(Progress, LogLinesWithRateEtaAndStatus) {
  ::setenv("DQ_PROGRESS_INTERVAL", "0", 1);
  log::set_level(log::Level::kNormal);
  log::set_prefix("dq test");
  std::string out = capture_stderr([] {
    Progress p("training", 4, "epochs");
    for (int i = 0; i < 3; ++i) {
      p.set_status("loss 0.5");
      p.advance();
    }
    p.advance();
    p.finish();
  });
  EXPECT_NE(out.find("dq test: training  25% 1/4 epochs"), std::string::npos) << out;
  EXPECT_NE(out.find("ETA"), std::string::npos) << out;
  EXPECT_NE(out.find("loss 0.5"), std::string::npos) << out;
  EXPECT_NE(out.find("training: 4 epochs in"), std::string::npos) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos);  // no TTY redraws in a log
}

TEST(Progress, QuietPrintsNothingAndErrorsSkipTheSummary) {
  log::set_level(log::Level::kQuiet);
  EXPECT_EQ(capture_stderr([] {
              Progress p("x", 10);
              p.advance(10);
            }),
            "");
  log::set_level(log::Level::kNormal);
  ::setenv("DQ_PROGRESS_INTERVAL", "1000", 1);
  std::string out = capture_stderr([] {
    try {
      Progress p("y", 10);
      p.advance();
      throw std::runtime_error("fail");
    } catch (const std::exception&) {
    }
  });
  EXPECT_EQ(out, "");
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(format_duration(3.25), "3.2s");
  EXPECT_EQ(format_duration(125), "2:05");
  EXPECT_EQ(format_duration(3723), "1:02:03");
}

}  // namespace
}  // namespace dq
