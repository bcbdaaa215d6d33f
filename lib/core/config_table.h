// core: one field table per configuration struct, from which its JSON reading and writing are
// made — so a field is named once, not once per direction.
//
// A struct T declares its table as a function found by argument-dependent lookup:
//   template <class F> void fields(T& t, F&& f) { f("lr", t.lr); f("betas", t.betas); ... }
// A field whose type has its own table becomes a nested JSON object. Then
//   config_table::to_json(t)               -> a JSON object of every field
//   config_table::from_json(j, t, where)   -> reads the fields present in j (others keep their
//                                         defaults); unknown keys and values of the wrong type
//                                         throw dq::Error naming `where` and the dotted key.
#pragma once
#include <algorithm>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace dq::config_table {

namespace detail {
struct Probe {
  template <class V>
  void operator()(const char*, V&) {}
};
}  // namespace detail

template <class T, class = void>
struct has_fields : std::false_type {};
template <class T>
struct has_fields<T, std::void_t<decltype(fields(std::declval<T&>(), std::declval<detail::Probe&>()))>> : std::true_type {};

template <class T>
nlohmann::json to_json(const T& t) {
  nlohmann::json j = nlohmann::json::object();
  fields(const_cast<T&>(t), [&](const char* key, auto& v) {
    using V = std::decay_t<decltype(v)>;
    if constexpr (has_fields<V>::value) j[key] = to_json(v);
    else j[key] = v;
  });
  return j;
}

template <class T>
void from_json(const nlohmann::json& j, T& t, const std::string& where, const std::string& prefix = "") {
  if (!j.is_object())
    throw Error(where, prefix.empty() ? std::string("expected an object")
                                      : fmt::format("'{}' must be an object", prefix.substr(0, prefix.size() - 1)));
  std::vector<std::string> seen;
  fields(t, [&](const char* key, auto& v) {
    using V = std::decay_t<decltype(v)>;
    seen.emplace_back(key);
    auto it = j.find(key);
    if (it == j.end()) return;
    if constexpr (has_fields<V>::value) {
      from_json(*it, v, where, prefix + key + ".");
    } else {
      try {
        v = it->template get<V>();
      } catch (const nlohmann::json::exception& e) {
        throw Error(where, fmt::format("field '{}{}': {}", prefix, key, e.what()));
      }
    }
  });
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find(seen.begin(), seen.end(), it.key()) == seen.end())
      throw Error(where, fmt::format("unknown field '{}{}'", prefix, it.key()));
}

}  // namespace dq::config_table
