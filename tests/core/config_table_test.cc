// core/config_table.h: a struct's one field table writes and reads its JSON; unknown keys and
// wrong types are refused with the dotted key named.
#include "core/config_table.h"

#include <gtest/gtest.h>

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

}  // namespace dq::testing_config
