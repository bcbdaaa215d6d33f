// The control loop does not distort what it is given: a demonstration's own recorded commands,
// sent on the same layout through the deploy path (RecordedActions -> ensembling -> safety
// filter -> sim backend), complete the task's phases, with the loop's default settings and
// with the sim recipe's (act ensembling, re-plan every 2 ticks). Before the sim backend ramped
// the joint setpoints as collection does, 5 of 15 such replays succeeded; this separates
// learning failures from control-loop failures.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

using dq::testing::run_dq;
using nlohmann::json;

TEST(Oracle, RecordedDemonstrationsCompleteTheTaskThroughTheDeployPath) {
  dq::testing::TempDir dir("dq-oracle");
  const auto d = dir.path();
  auto r = run_dq({"collect", "--task", "pick_place", "--episodes", "3", "--seed", "0", "--resolution", "64x48",
                   "--out", (d / "data").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  int runs = 0;
  for (int e = 0; e < 3; ++e) {
    const auto ep = d / "data" / fmt::format("ep_{:06d}", e);
    const json ann = json::parse(fs::read_file(ep / "annotations.json"));
    if (ann.value("outcome", "") != "success") continue;  // a failed demonstration proves nothing
    for (const auto& mode : std::vector<std::vector<std::string>>{{}, {"--ensemble", "act", "--replan", "2"}}) {
      std::vector<std::string> args = {"deploy", "--oracle", ep.string(), "--out", (d / "o").string()};
      args.insert(args.end(), mode.begin(), mode.end());
      r = run_dq(args);
      ASSERT_EQ(r.code, 0) << r.err;
      const json rep = json::parse(fs::read_file(d / "o" / "deploy_report.json"));
      ASSERT_TRUE(rep.contains("phases"));
      for (const auto& ph : rep["phases"])
        EXPECT_TRUE(ph.value("success", false)) << "episode " << e << (mode.empty() ? "" : " (act, replan 2)")
                                                << ": phase " << ph.value("phase", ph.value("name", "?"))
                                                << " not reached by the recorded commands";
      ++runs;
    }
  }
  EXPECT_GE(runs, 4);
}

}  // namespace
}  // namespace dq
