// core/config: YAML into JSON, `--set a.b=value` overrides, and the unknown-key check.
#include "core/config.h"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::config {
namespace {

using nlohmann::json;

TEST(Config, YamlScalarsListsAndMaps) {
  json j = parse_yaml("train:\n  lr: 0.0003\n  epochs: 40\n  ema: true\n  name: sim\ndata:\n  axes: [1, 1, 0]\n", "t.yaml");
  EXPECT_DOUBLE_EQ(j["train"]["lr"].get<double>(), 3e-4);
  EXPECT_EQ(j["train"]["epochs"].get<int>(), 40);
  EXPECT_TRUE(j["train"]["ema"].get<bool>());
  EXPECT_EQ(j["train"]["name"].get<std::string>(), "sim");
  EXPECT_EQ(j["data"]["axes"], json::array({1, 1, 0}));
}

TEST(Config, BadYamlNamesTheFile) {
  try {
    parse_yaml("a: [1, 2\n", "bad.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("bad.yaml"), std::string::npos) << e.message();
  }
}

// A "billion laughs": nine aliases of nine aliases, nine levels deep — a rig.yaml of a few hundred
// bytes that expanded to gigabytes (and aborted) — is refused naming the file; the same aliases a
// few times over still read.
TEST(Config, AliasExpansionIsBounded) {
  std::string y = "a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n";
  for (int i = 1; i <= 9; ++i) {
    y += fmt::format("a{}: &a{} [", i, i);
    for (int k = 0; k < 9; ++k) y += fmt::format("{}*a{}", k ? ", " : "", i - 1);
    y += "]\n";
  }
  EXPECT_LT(y.size(), 600u);
  try {
    parse_yaml(y, "rig.yaml");
    FAIL() << "accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "rig.yaml");
    EXPECT_NE(std::string(e.what()).find("expands to more than"), std::string::npos) << e.what();
  }
  const json ok = parse_yaml("base: &b {lr: 0.1, epochs: 3}\nrun1: *b\nrun2: *b\n", "ok.yaml");
  EXPECT_EQ(ok["run2"]["epochs"].get<int>(), 3);
  std::string deep = "x: " + std::string(200, '[') + std::string(200, ']') + "\n";
  EXPECT_THROW(parse_yaml(deep, "deep.yaml"), Error);
}

// Scalars are typed as std::stoll then std::stod typed them (the parser no longer throws and
// catches per word): whole numbers, then numbers strtod reads to the end (hex floats too), else
// the text — including what overflows, underflows or has no leading digits.
TEST(Config, ScalarsAreTypedAsBefore) {
  const json j = parse_yaml(
      "i: 12\nn: -7\nf: -1.5e300\ne: 1e5\nh: 0x1F\nbig: 123456789012345678901234567890\ntiny: 1e-400\n"
      "dot: .5\nword: lol\nmixed: 12abc\ninf: inf\nhuge: 1e999\n",
      "scalars.yaml");
  EXPECT_TRUE(j["i"].is_number_integer() && j["i"].get<int64_t>() == 12);
  EXPECT_EQ(j["n"].get<int64_t>(), -7);
  EXPECT_TRUE(j["f"].is_number_float() && j["f"].get<double>() == -1.5e300);
  EXPECT_TRUE(j["e"].is_number_float() && j["e"].get<double>() == 1e5);
  EXPECT_TRUE(j["h"].is_number_float() && j["h"].get<double>() == 31.0);
  for (const char* k : {"big", "tiny", "dot", "word", "mixed", "inf", "huge"}) EXPECT_TRUE(j[k].is_string()) << k;
  EXPECT_EQ(j["big"].get<std::string>(), "123456789012345678901234567890");
}

// Found by the protocol fuzz harness (tests/fuzz/corpus/protocol/crash_invalid_utf8): a string that
// is not UTF-8 was read into the JSON, and writing that JSON out later threw nlohmann's type_error
// (dq eval writes the policy name into every trial file).
TEST(Config, AStringThatIsNotUtf8IsRefusedNamingTheLine) {
  for (const std::string& y : {std::string("task: t\npolicies:\n  - {name: A, ckpt: run\xf3/a}\n"),
                              std::string("task: t\n\"k\xc0\xaf\": 1\n"), std::string("s: \xed\xa0\x80\n")}) {
    try {
      parse_yaml(y, "protocol.yaml");
      ADD_FAILURE() << "accepted: " << y;
    } catch (const Error& e) {
      EXPECT_EQ(e.where().rfind("protocol.yaml:", 0), 0u) << e.where();
      EXPECT_NE(std::string(e.what()).find("invalid UTF-8"), std::string::npos) << e.what();
    }
  }
  const json ok = parse_yaml("name: \"caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\xa4\x96\"\n", "ok.yaml");
  EXPECT_EQ(ok["name"].get<std::string>(), "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\xa4\x96");
  EXPECT_NO_THROW((void)ok.dump());
}

TEST(Config, OverridesParseTheirValueAsYaml) {
  json j = parse_yaml("train:\n  lr: 0.1\n  epochs: 4\n  name: a\ndata:\n  axes: [1, 1, 1]\n", "t");
  apply_overrides(j, {"train.lr=0.5", "train.epochs=7", "train.name=b c", "data.axes=[0, 0, 1]"});
  EXPECT_DOUBLE_EQ(j["train"]["lr"].get<double>(), 0.5);
  EXPECT_EQ(j["train"]["epochs"].get<int>(), 7);
  EXPECT_EQ(j["train"]["name"].get<std::string>(), "b c");
  EXPECT_EQ(j["data"]["axes"], json::array({0, 0, 1}));
}

TEST(Config, UnknownOrMalformedOverridesAreUsageErrors) {
  json j = parse_yaml("train:\n  lr: 0.1\n", "t");
  EXPECT_THROW(apply_overrides(j, {"train.lrr=0.5"}), UsageError);
  EXPECT_THROW(apply_overrides(j, {"train.lr"}), UsageError);
  EXPECT_THROW(apply_overrides(j, {"=3"}), UsageError);
  apply_overrides(j, {"train.new_key=1"}, /*must_exist=*/false);
  EXPECT_EQ(j["train"]["new_key"].get<int>(), 1);
}

TEST(Config, CheckKeysNamesTheFirstUnknownKeyWithItsPath) {
  json schema = parse_yaml("train:\n  lr: 0\n  epochs: 0\n", "s");
  check_keys(parse_yaml("train:\n  lr: 1\n", "c"), schema, "c.yaml");
  try {
    check_keys(parse_yaml("train:\n  lr: 1\n  epoch: 3\n", "c"), schema, "c.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(e.message().find("train.epoch"), std::string::npos) << e.message();
    EXPECT_NE(e.message().find("c.yaml"), std::string::npos) << e.message();
  }
}

}  // namespace
}  // namespace dq::config
