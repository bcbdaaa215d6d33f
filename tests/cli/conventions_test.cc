// Conventions every subcommand shares: help with an example, exit codes, one-line errors.
#include <gtest/gtest.h>

#include "cli/command.h"
#include "tests/testing/testing.h"

namespace dq::cli {
namespace {

using dq::testing::run_dq;

TEST(Cli, OverviewListsEveryCommand) {
  for (auto args : {std::vector<std::string>{}, std::vector<std::string>{"help"}, std::vector<std::string>{"--help"}}) {
    auto r = run_dq(args);
    EXPECT_EQ(r.code, 0);
    for (const auto& c : commands()) EXPECT_NE(r.out.find(c.name), std::string::npos) << c.name;
  }
}

TEST(Cli, EveryCommandHasHelpWithAnExample) {
  ASSERT_FALSE(commands().empty());
  for (const auto& c : commands()) {
    EXPECT_FALSE(c.summary.empty()) << c.name;
    ASSERT_FALSE(c.examples.empty()) << c.name << " has no example";
    EXPECT_EQ(c.examples[0].rfind("dq " + c.name, 0), 0u) << c.name << ": example does not run it: " << c.examples[0];
    std::vector<std::string> args;
    std::string w;
    for (char ch : c.name + " ") {
      if (ch == ' ') { args.push_back(w); w.clear(); } else w += ch;
    }
    args.push_back("--help");
    auto r = run_dq(args);
    EXPECT_EQ(r.code, 0) << c.name;
    EXPECT_NE(r.out.find("Example"), std::string::npos) << c.name;
    EXPECT_NE(r.out.find(c.examples[0]), std::string::npos) << c.name;
    // `dq help <cmd>` is the same text.
    std::vector<std::string> h = {"help"};
    h.insert(h.end(), args.begin(), args.end() - 1);
    EXPECT_EQ(run_dq(h).out, r.out) << c.name;
  }
}

TEST(Cli, VersionPrintsBuildFacts) {
  auto r = run_dq({"--version"});
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("compiler:"), std::string::npos);
  EXPECT_NE(r.out.find("flags:"), std::string::npos);
  EXPECT_NE(r.out.find("threads:"), std::string::npos);
}

TEST(Cli, BadUsageExitsTwoWithOneLine) {
  for (auto args : {std::vector<std::string>{"no-such-command"}, std::vector<std::string>{"no-such-command", "--help"},
                    std::vector<std::string>{"help", "no-such-command"},
                    std::vector<std::string>{"data", "no-such-command", "--help"},
                    std::vector<std::string>{"data", "validate"},
                    std::vector<std::string>{"data", "info", "--no-such-flag", "x"},
                    std::vector<std::string>{"--threads", "0", "data", "info", "x"}}) {
    auto r = run_dq(args);
    EXPECT_EQ(r.code, 2) << args[0];
    EXPECT_NE(r.err.find(": error: "), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
}

TEST(Cli, RuntimeErrorNamesTheFileInOneLine) {
  auto r = run_dq({"data", "info", "/nonexistent/dataset"});
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.err.rfind("dq data info: error: /nonexistent/dataset: ", 0), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

// A folder that holds no dataset is said to be one thing it is not: an error, not "0 episodes".
TEST(Cli, AFolderThatIsNotADatasetIsRefused) {
  dq::testing::TempDir tmp;
  auto r = run_dq({"data", "info", tmp.path().string()});
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.err.find("not a dq dataset"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

}  // namespace
}  // namespace dq::cli
