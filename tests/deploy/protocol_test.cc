#include "deploy/protocol.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/fs.h"
#include "tests/testing/testing.h"

namespace dq::deploy {
namespace {

const char* kYaml = R"(task: pick_place
trials: 3
seed_start: 50
phases: [grasp, place]
max_steps: 120
policies:
  - {name: DQ-RISE, ckpt: runs/code, ensemble: act}
  - {name: RISE, ckpt: runs/raw}
)";

TEST(Protocol, ParsesAndRefusesBadInput) {
  Protocol p = parse_protocol(kYaml, "p.yaml");
  EXPECT_EQ(p.task, "pick_place");
  EXPECT_EQ(p.seeds, (std::vector<uint64_t>{50, 51, 52}));
  EXPECT_EQ(p.policies[0].ensemble, "act");
  EXPECT_FALSE(p.policies[1].ensemble.has_value());  // unset: the run's deploy default
  EXPECT_EQ(p.max_steps, 120);
  EXPECT_THROW(parse_protocol("task: x\nphases: [a]\n", "p.yaml"), Error);              // no policies
  EXPECT_THROW(parse_protocol(std::string(kYaml) + "bogus: 1\n", "p.yaml"), Error);     // unknown key
  EXPECT_THROW(parse_protocol("task: [unclosed\n", "p.yaml"), Error);                   // YAML syntax
  EXPECT_THROW(parse_protocol("task: x\ntrials: 2\nseeds: [1, 1]\nphases: [a]\npolicies: [{name: a, ckpt: b}]\n", "p"),
               Error);  // repeated seeds
}

TEST(Protocol, InferenceOptionsAreCheckedPerPolicy) {
  const std::string head = "task: x\nphases: [a]\npolicies:\n  - {name: a, ckpt: b";
  Protocol p = parse_protocol(head + ", inference: async, realtime: false}\n", "p.yaml");
  EXPECT_EQ(p.policies[0].inference, "async");
  EXPECT_EQ(p.policies[0].realtime, false);
  EXPECT_THROW(parse_protocol(head + ", inference: fast}\n", "p.yaml"), Error);
  EXPECT_THROW(parse_protocol(head + ", realtime: maybe}\n", "p.yaml"), Error);
  EXPECT_THROW(parse_protocol(head + ", ensmble: act}\n", "p.yaml"), Error);  // misspelt option
  EXPECT_THROW(parse_protocol(head + ", ensemble: mean}\n", "p.yaml"), Error);  // not an ensemble mode
  EXPECT_THROW(parse_protocol(head + ", inference_steps: 2.5}\n", "p.yaml"), Error);  // not whole
  EXPECT_THROW(parse_protocol(head + ", inference_steps: -1}\n", "p.yaml"), Error);
  EXPECT_THROW(parse_protocol(head + ", replan_every: 0}\n", "p.yaml"), Error);
  EXPECT_THROW(parse_protocol("task: x\ntrials: -3\nphases: [a]\npolicies: [{name: a, ckpt: b}]\n", "p.yaml"), Error);
  EXPECT_THROW(parse_protocol("task: x\nseed_start: -1\nphases: [a]\npolicies: [{name: a, ckpt: b}]\n", "p.yaml"),
               Error);  // a negative seed would wrap
  // The error names the file and the key.
  try {
    parse_protocol(head + ", ensmble: act}\n", "p.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "p.yaml");
    EXPECT_NE(std::string(e.what()).find("policies[0].ensmble"), std::string::npos) << e.what();
  }
}

// Reference values computed independently (Python, the Wilson score formula; 0/20 -> 0.1611
// and 17/20 -> [0.6396, 0.9476] agree with published tables).
TEST(Protocol, WilsonInterval) {
  struct C { int k, n; double lo, hi; };
  for (C c : {C{17, 20, 0.639581135259, 0.947631254104}, C{0, 20, 0.0, 0.161125158053}, C{20, 20, 0.838874841947, 1.0},
              C{10, 20, 0.299298008198, 0.700701991802}, C{1, 3, 0.061491944720, 0.792340399198}}) {
    auto ci = wilson_interval(c.k, c.n);
    EXPECT_NEAR(ci.low, c.lo, 1e-9);
    EXPECT_NEAR(ci.high, c.hi, 1e-9);
  }
}

TEST(Protocol, TrialsResumeAndSummaryTable) {
  dq::testing::TempDir tmp;
  Protocol p = parse_protocol(kYaml, "p.yaml");
  write_trial(tmp.path(), {"DQ-RISE", 0, 50, {{"grasp", true}, {"place", true}}, 80});
  write_trial(tmp.path(), {"DQ-RISE", 2, 52, {{"grasp", true}, {"place", false}}, 120});
  write_trial(tmp.path(), {"RISE", 1, 51, {{"grasp", false}, {"place", false}}, 120});
  auto done = read_trials(tmp.path(), p);
  ASSERT_EQ(done.size(), 3u);  // resume skips these three, reruns the other three
  EXPECT_EQ(done[1].trial, 2);
  Summary s = summarize(p, done);
  EXPECT_EQ(s.cells[0][0].successes, 2);
  EXPECT_EQ(s.cells[0][1].trials, 2);
  EXPECT_DOUBLE_EQ(s.average[0], (1.0 + 0.5) / 2);
  std::string md = summary_markdown(s, p.task);
  EXPECT_NE(md.find("| DQ-RISE | 100% (2/2"), std::string::npos) << md;
  EXPECT_NE(md.find("75.00% |"), std::string::npos) << md;
  std::string csv = summary_csv(s);
  EXPECT_NE(csv.find("RISE,grasp,0,1,0.000000"), std::string::npos) << csv;
  // A trial file that does not match the protocol is refused.
  write_trial(tmp.path(), {"RISE", 0, 999, {{"grasp", true}}, 1});
  EXPECT_THROW(read_trials(tmp.path(), p), Error);
}

}  // namespace
}  // namespace dq::deploy
