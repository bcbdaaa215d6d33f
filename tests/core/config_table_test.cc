// core/config_table.h: a struct's one field table writes and reads its JSON; unknown keys and
// wrong types are refused with the dotted key named.
#include "core/config_table.h"

#include <gtest/gtest.h>

#include <optional>

namespace dq::testing_config {

struct Inner {
  int n = 1;
  std::vector<double> v = {1, 2};
};
struct Outer {
  std::string name = "x";
  double lr = 0.5;
  Inner inner;
};
template <class F>
void fields(Inner& s, F&& f) {
  f("n", s.n);
  f("v", s.v);
}
template <class F>
void fields(Outer& s, F&& f) {
  f("name", s.name);
  f("lr", s.lr);
  f("inner", s.inner);
}
struct Listed {
  std::vector<Inner> items;
  std::optional<int> steps;
  uint64_t seed = 0;
};
template <class F>
void fields(Listed& s, F&& f) {
  f("items", s.items);
  f("steps", s.steps);
  f("seed", s.seed);
}

TEST(ConfigTable, WritesAndReadsEveryField) {
  Outer o;
  o.name = "run";
  o.inner.n = 7;
  const nlohmann::json j = config_table::to_json(o);
  EXPECT_EQ(j, nlohmann::json::parse(R"({"name": "run", "lr": 0.5, "inner": {"n": 7, "v": [1.0, 2.0]}})"));
  Outer back;
  config_table::from_json(j, back, "test");
  EXPECT_EQ(back.name, "run");
  EXPECT_EQ(back.inner.n, 7);
  // Absent keys keep their defaults.
  Outer partial;
  config_table::from_json(nlohmann::json::parse(R"({"inner": {"n": 3}})"), partial, "test");
  EXPECT_EQ(partial.inner.n, 3);
  EXPECT_EQ(partial.inner.v, (std::vector<double>{1, 2}));
  EXPECT_EQ(partial.name, "x");
}

std::string error_of(const char* text) {
  Outer o;
  try {
    config_table::from_json(nlohmann::json::parse(text), o, "cfg.yaml");
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "cfg.yaml");
    return e.what();
  }
  return "";
}

TEST(ConfigTable, RefusesUnknownKeysAndWrongTypes) {
  EXPECT_NE(error_of(R"({"inner": {"m": 1}})").find("unknown field 'inner.m'"), std::string::npos);
  EXPECT_NE(error_of(R"({"lrr": 1})").find("unknown field 'lrr'"), std::string::npos);
  EXPECT_NE(error_of(R"({"lr": "fast"})").find("field 'lr'"), std::string::npos);
  EXPECT_NE(error_of(R"({"inner": 3})").find("'inner' must be an object"), std::string::npos);
  EXPECT_NE(error_of(R"([1])").find("expected an object"), std::string::npos);
}

// A list of tables reads element by element (errors name the index); an optional field is
// written only when set; whole-number fields refuse fractions and unsigned ones negatives
// (nlohmann would truncate and wrap them silently).
TEST(ConfigTable, ListsOptionalsAndWholeNumbers) {
  Listed l;
  EXPECT_EQ(config_table::to_json(l), nlohmann::json::parse(R"({"items": [], "seed": 0})"));
  config_table::from_json(nlohmann::json::parse(R"({"items": [{"n": 4}, {"v": [3]}], "steps": 2})"), l, "t.yaml");
  ASSERT_EQ(l.items.size(), 2u);
  EXPECT_EQ(l.items[0].n, 4);
  EXPECT_EQ(l.items[1].n, 1);
  EXPECT_EQ(l.items[1].v, (std::vector<double>{3}));
  EXPECT_EQ(l.steps, 2);
  EXPECT_EQ(config_table::to_json(l)["steps"], 2);
  auto error = [](const char* text) -> std::string {
    Listed x;
    try {
      config_table::from_json(nlohmann::json::parse(text), x, "t.yaml");
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(error(R"({"items": [{"n": 1}, {"m": 1}]})").find("unknown field 'items[1].m'"), std::string::npos);
  EXPECT_NE(error(R"({"items": {"n": 1}})").find("'items' must be a list"), std::string::npos);
  EXPECT_NE(error(R"({"steps": 2.5})").find("field 'steps': 2.5 is not a whole number"), std::string::npos);
  EXPECT_NE(error(R"({"seed": -1})").find("field 'seed': -1 is negative"), std::string::npos);
  EXPECT_NE(error(R"({"items": [{"n": 1.5}]})").find("items[0].n"), std::string::npos);
}

}  // namespace dq::testing_config
