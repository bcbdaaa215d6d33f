// core: one field table per configuration struct, from which its JSON reading and writing are
// made — so a field is named once, not once per direction.
//
// A struct T declares its table as a function found by argument-dependent lookup:
//   template <class F> void fields(T& t, F&& f) { f("lr", t.lr); f("betas", t.betas); ... }
// A field whose type has its own table becomes a nested JSON object, a std::vector of such
// types an array of objects, and a std::optional field is left out while unset (absent keys
// leave it unset). A type with its own JSON reader and writer joins a table through two functions
// found by argument-dependent lookup (enums and types whose format predates the tables):
//   nlohmann::json table_to_json(const V&);
//   void table_from_json(const nlohmann::json&, V&, const std::string& where);  // throws dq::Error
// and so does a std::vector of such types. Then
//   config_table::to_json(t)               -> a JSON object of every field
//   config_table::from_json(j, t, where)   -> reads the fields present in j (others keep their
//                                         defaults); unknown keys and values of the wrong type
//                                         throw dq::Error naming `where` and the dotted key.
#pragma once
#include <algorithm>
#include <optional>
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

template <class V, class = void>
struct has_codec : std::false_type {};
template <class V>
struct has_codec<V, std::void_t<decltype(table_to_json(std::declval<const V&>()))>> : std::true_type {};
template <class V>
struct is_codec_vector : std::false_type {};
template <class V>
struct is_codec_vector<std::vector<V>> : has_codec<V> {};

template <class V>
struct is_optional : std::false_type {};
template <class V>
struct is_optional<std::optional<V>> : std::true_type {};
template <class V>
struct is_table_vector : std::false_type {};
template <class V>
struct is_table_vector<std::vector<V>> : has_fields<V> {};

template <class T>
nlohmann::json to_json(const T& t);

namespace detail {
template <class V>
nlohmann::json value_to_json(const V& v) {
  if constexpr (has_codec<V>::value) {
    return table_to_json(v);
  } else if constexpr (is_codec_vector<V>::value) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& e : v) a.push_back(table_to_json(e));
    return a;
  } else if constexpr (has_fields<V>::value) {
    return to_json(v);
  } else if constexpr (is_table_vector<V>::value) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& e : v) a.push_back(to_json(e));
    return a;
  } else {
    return nlohmann::json(v);
  }
}

template <class V>
void value_from_json(const nlohmann::json& j, V& v, const std::string& where, const std::string& key);
}  // namespace detail

template <class T>
nlohmann::json to_json(const T& t) {
  nlohmann::json j = nlohmann::json::object();
  fields(const_cast<T&>(t), [&](const char* key, auto& v) {
    using V = std::decay_t<decltype(v)>;
    if constexpr (is_optional<V>::value) {
      if (v) j[key] = detail::value_to_json(*v);
    } else {
      j[key] = detail::value_to_json(v);
    }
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
    if constexpr (is_optional<V>::value) {
      typename V::value_type u{};
      detail::value_from_json(*it, u, where, prefix + key);
      v = std::move(u);
    } else {
      detail::value_from_json(*it, v, where, prefix + key);
    }
  });
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find(seen.begin(), seen.end(), it.key()) == seen.end())
      throw Error(where, fmt::format("unknown field '{}{}'", prefix, it.key()));
}

namespace detail {
template <class V>
void value_from_json(const nlohmann::json& j, V& v, const std::string& where, const std::string& key) {
  if constexpr (has_codec<V>::value) {
    table_from_json(j, v, where);
  } else if constexpr (is_codec_vector<V>::value) {
    if (!j.is_array()) throw Error(where, fmt::format("'{}' must be a list", key));
    v.clear();
    for (size_t i = 0; i < j.size(); ++i) {
      v.emplace_back();
      table_from_json(j[i], v.back(), fmt::format("{}: {}[{}]", where, key, i));
    }
  } else if constexpr (has_fields<V>::value) {
    from_json(j, v, where, key + ".");
  } else if constexpr (is_table_vector<V>::value) {
    if (!j.is_array()) throw Error(where, fmt::format("'{}' must be a list", key));
    v.clear();
    for (size_t i = 0; i < j.size(); ++i) {
      v.emplace_back();
      from_json(j[i], v.back(), where, fmt::format("{}[{}].", key, i));
    }
  } else {
    if constexpr (std::is_integral_v<V> && !std::is_same_v<V, bool>) {
      // nlohmann converts 2.5 to 2 and -1 to 2^64 - 1 without a word: refuse both.
      if (j.is_number_float()) throw Error(where, fmt::format("field '{}': {} is not a whole number", key, j.dump()));
      if (std::is_unsigned_v<V> && j.is_number_integer() && !j.is_number_unsigned() && j.template get<int64_t>() < 0)
        throw Error(where, fmt::format("field '{}': {} is negative", key, j.dump()));
    }
    try {
      v = j.template get<V>();
    } catch (const nlohmann::json::exception& e) {
      throw Error(where, fmt::format("field '{}': {}", key, e.what()));
    }
  }
}
}  // namespace detail

}  // namespace dq::config_table
