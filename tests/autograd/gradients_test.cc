// The op table (autograd/op_list.h) against what the engine records and what the gradient tests
// check. Linked into one binary with the gradient tests (elementwise, shape, nn_ops): after all of
// them ran, every listed op must have passed a finite-difference grad_check, and every op name
// the sources record must be listed — a new op without a gradient test fails here.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "autograd/gradcheck.h"
#include "autograd/op_list.h"

namespace dq::ag {
namespace {

// Op names passed as string literals to make_result(...) or to the unary-op helper in
// lib/autograd/*.cc (the names NodeT::op takes).
std::set<std::string> recorded_in_sources() {
  std::set<std::string> names;
  const std::regex call(R"((make_result|unary)\s*\()");
  const std::regex literal(R"re("([a-z_0-9()]+)")re");
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(DQ_SOURCE_DIR) / "lib" / "autograd")) {
    if (e.path().extension() != ".cc") continue;
    std::ifstream f(e.path());
    std::stringstream ss;
    ss << f.rdbuf();
    const std::string s = ss.str();
    for (auto it = std::sregex_iterator(s.begin(), s.end(), call); it != std::sregex_iterator(); ++it) {
      const size_t from = static_cast<size_t>(it->position() + it->length());
      // The call's own arguments: up to its closing parenthesis (string literals skipped).
      size_t end = from;
      for (int depth = 1; end < s.size() && depth > 0; ++end) {
        if (s[end] == '"') end = s.find('"', end + 1);
        else if (s[end] == '(') ++depth;
        else if (s[end] == ')') --depth;
      }
      const std::string args = s.substr(from, end - from);
      for (auto l = std::sregex_iterator(args.begin(), args.end(), literal); l != std::sregex_iterator(); ++l)
        names.insert((*l)[1]);
    }
  }
  return names;
}

TEST(OpTable, EveryOpTheSourcesRecordIsListed) {
  const auto names = recorded_in_sources();
  ASSERT_GT(names.size(), 30u) << "the source scan found too few ops (did the op helpers change?)";
  for (const auto& n : names) EXPECT_TRUE(is_listed_op(n)) << "op '" << n << "' is recorded but not in autograd/op_list.h";
  for (const char* n : kOpNames) EXPECT_TRUE(names.count(n)) << "listed op '" << n << "' is recorded nowhere";
}

// After every test of this binary: each listed op passed a grad_check.
class EveryListedOpIsGradChecked : public ::testing::Environment {
 public:
  void TearDown() override {
    if (::testing::GTEST_FLAG(filter) != "*") return;  // a filtered run does not run every check
    const auto& checked = grad_checked_ops();
    for (const char* n : kOpNames)
      EXPECT_TRUE(checked.count(n)) << "op '" << n << "' has no passing finite-difference gradient test";
    for (const auto& n : checked) EXPECT_TRUE(is_listed_op(n)) << "grad-checked op '" << n << "' is not listed";
  }
};
const auto* const kEnv = ::testing::AddGlobalTestEnvironment(new EveryListedOpIsGradChecked);

}  // namespace
}  // namespace dq::ag
