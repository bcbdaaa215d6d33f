// core/process_pool: every job's result reaches the parent with its index; a failing job ends
// only its worker, and the count of failed workers says so.
#include "core/process_pool.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <map>
#include <string>

#include "core/error.h"

namespace dq {
namespace {

TEST(ProcessPool, EveryResultArrivesWithItsIndexFromAnotherProcess) {
  const pid_t parent = ::getpid();
  std::map<size_t, std::string> got;
  int failed = run_in_processes(
      3, 10, [&](size_t i) { return std::to_string(i * i) + (::getpid() == parent ? " parent" : " child"); },
      [&](size_t i, const std::string& line) { got[i] = line; });
  EXPECT_EQ(failed, 0);
  ASSERT_EQ(got.size(), 10u);
  for (size_t i = 0; i < 10; ++i) EXPECT_EQ(got[i], std::to_string(i * i) + " child");
}

TEST(ProcessPool, AFailingJobEndsItsWorkerOnly) {
  std::map<size_t, std::string> got;
  // Two workers: worker 0 runs 0, 2, 4, 6; worker 1 runs 1, 3, 5, 7 and fails at 3.
  int failed = run_in_processes(
      2, 8,
      [&](size_t i) -> std::string {
        if (i == 3) throw Error("job 3 failed on purpose");
        return "ok";
      },
      [&](size_t i, const std::string& line) { got[i] = line; });
  EXPECT_EQ(failed, 1);
  for (size_t i : {0, 1, 2, 4, 6}) EXPECT_EQ(got.count(i), 1u) << i;
  for (size_t i : {3, 5, 7}) EXPECT_EQ(got.count(i), 0u) << i;
}

TEST(ProcessPool, AResultWithALineBreakIsAFailureNotASplitLine) {
  std::map<size_t, std::string> got;
  int failed = run_in_processes(
      1, 2, [&](size_t i) { return i == 0 ? std::string("a\nb") : std::string("c"); },
      [&](size_t i, const std::string& line) { got[i] = line; });
  EXPECT_EQ(failed, 1);
  EXPECT_TRUE(got.empty());
}

TEST(ProcessPool, NoJobsNoWorkers) {
  int calls = 0;
  EXPECT_EQ(run_in_processes(4, 0, [&](size_t) { return std::string(); }, [&](size_t, const std::string&) { ++calls; }), 0);
  EXPECT_EQ(calls, 0);
}

}  // namespace
}  // namespace dq
