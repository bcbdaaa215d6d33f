// dq/core: configuration files. YAML documents are read into JSON values (numbers, bools,
// strings, lists, maps), so every stage validates one representation; `key.sub=value`
// overrides from the command line are applied to that JSON.
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace dq::config {

// Parses YAML text (`where` names it in errors, with the line number). Aliases are expanded, within
// bounds: a document that expands to more than 500,000 values, 64 MiB of scalars or 128 levels
// (a "billion laughs" of aliases of aliases) is refused with dq::Error(where, ...).
nlohmann::json parse_yaml(const std::string& text, const std::string& where);
nlohmann::json load_yaml(const std::string& path);

// Applies "a.b.c=value" overrides (value parsed as YAML: 3, 0.5, true, [1, 2], text).
// Throws dq::UsageError for a malformed override or, when must_exist, a key not in `j`.
void apply_overrides(nlohmann::json& j, const std::vector<std::string>& overrides, bool must_exist = true);

// Throws dq::Error(where, ...) naming the first key of `j` (recursively, as a.b.c) that is not
// in `schema` (a JSON of the same shape holding every allowed key).
void check_keys(const nlohmann::json& j, const nlohmann::json& schema, const std::string& where,
                const std::string& prefix = "");

}  // namespace dq::config
