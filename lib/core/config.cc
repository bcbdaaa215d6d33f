#include "core/config.h"

#include <cerrno>
#include <cstdlib>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::config {

using nlohmann::json;

namespace {

// YAML aliases share a node wherever they are used, and turning the document into JSON copies
// it each time: nine aliases of nine aliases of ... (a 512-byte file) expand to gigabytes. The
// expansion is bounded: at most kMaxValues values, kMaxBytes bytes of scalars and kMaxDepth
// levels, else the file is refused naming the bound.
constexpr int64_t kMaxValues = 500000;
constexpr int64_t kMaxBytes = 64 << 20;
constexpr int kMaxDepth = 128;

struct Budget {
  const std::string& where;
  int64_t values = 0, bytes = 0;
  void spend(int64_t n_bytes, int depth) {
    if (++values > kMaxValues || (bytes += n_bytes) > kMaxBytes)
      throw Error(where, fmt::format("the YAML expands to more than {} values or {} MiB (aliases of aliases?); refusing it",
                                     kMaxValues, kMaxBytes >> 20));
    if (depth > kMaxDepth) throw Error(where, fmt::format("the YAML nests deeper than {} levels; refusing it", kMaxDepth));
  }
};

// YAML text is Unicode, but yaml-cpp hands on whatever bytes a scalar holds; JSON strings must be
// UTF-8 (nlohmann throws on dumping anything else, e.g. when a protocol's policy name is written
// into a trial file after the trials ran). Refused here, naming the line.
bool valid_utf8(const std::string& s) {
  for (size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    const size_t n = (c >> 5) == 0x6 ? 1 : (c >> 4) == 0xE ? 2 : (c >> 3) == 0x1E ? 3 : 0;
    if (n == 0 || s.size() - i <= n) return false;
    uint32_t cp = c & (0x3F >> n);
    for (size_t k = 1; k <= n; ++k) {
      const auto d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (d & 0x3F);
    }
    static constexpr uint32_t kMin[] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;  // overlong, beyond, surrogate
    i += n + 1;
  }
  return true;
}

const std::string& text_of(const YAML::Node& n, const std::string& where) {
  if (!valid_utf8(n.Scalar())) throw Error(fmt::format("{}:{}", where, n.Mark().line + 1), "invalid UTF-8 in a string");
  return n.Scalar();
}

json to_json(const YAML::Node& n, Budget& budget, int depth) {
  budget.spend(n.IsScalar() ? static_cast<int64_t>(n.Scalar().size()) : 0, depth);
  if (n.IsMap()) {
    json j = json::object();
    for (const auto& kv : n) {
      budget.spend(kv.first.IsScalar() ? static_cast<int64_t>(kv.first.Scalar().size()) : 0, depth + 1);
      if (kv.first.IsScalar()) text_of(kv.first, budget.where);
      j[kv.first.as<std::string>()] = to_json(kv.second, budget, depth + 1);
    }
    return j;
  }
  if (n.IsSequence()) {
    json j = json::array();
    for (const auto& v : n) j.push_back(to_json(v, budget, depth + 1));
    return j;
  }
  if (n.IsScalar()) {
    const std::string& s = text_of(n, budget.where);
    if (n.Tag() == "!" || n.Tag() == "tag:yaml.org,2002:str") return s;  // quoted: a string
    if (s == "true" || s == "True") return true;
    if (s == "false" || s == "False") return false;
    if (s == "null" || s == "~") return nullptr;
    // std::stoll then std::stod, without their exceptions (a thrown invalid_argument per word made
    // a document at the alias bound take seconds): no digits or out of range -> the text itself.
    const char* c = s.c_str();
    const char* const end = c + s.size();
    char* stop = nullptr;
    errno = 0;
    const long long i = std::strtoll(c, &stop, 10);
    if (stop == c || errno == ERANGE) return s;
    if (stop == end) return i;
    errno = 0;
    const double d = std::strtod(c, &stop);
    if (stop == c || errno == ERANGE) return s;
    if (stop == end) return d;
    return s;
  }
  return nullptr;
}

}  // namespace

json parse_yaml(const std::string& text, const std::string& where) {
  try {
    Budget budget{where};
    return to_json(YAML::Load(text), budget, 0);
  } catch (const YAML::Exception& e) {
    throw Error(fmt::format("{}:{}", where, e.mark.line + 1), "invalid YAML: " + e.msg);
  }
}

json load_yaml(const std::string& path) { return parse_yaml(fs::read_file(path), path); }

void apply_overrides(json& j, const std::vector<std::string>& overrides, bool must_exist) {
  for (const auto& o : overrides) {
    auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0) throw UsageError("override must be key=value (got '" + o + "')");
    std::string key = o.substr(0, eq);
    json value = parse_yaml(o.substr(eq + 1), "override " + key);
    json* cur = &j;
    size_t start = 0;
    for (;;) {
      size_t dot = key.find('.', start);
      std::string part = key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
      if (cur->is_null() && !must_exist) *cur = json::object();
      if (!cur->is_object()) throw UsageError("override " + key + ": '" + part + "' is not inside a section");
      if (must_exist && !cur->contains(part)) throw UsageError("override " + key + ": unknown key '" + part + "'");
      cur = &(*cur)[part];
      if (dot == std::string::npos) break;
      start = dot + 1;
    }
    *cur = value;
  }
}

void check_keys(const json& j, const json& schema, const std::string& where, const std::string& prefix) {
  if (!j.is_object() || !schema.is_object()) return;
  for (auto it = j.begin(); it != j.end(); ++it) {
    std::string name = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (!schema.contains(it.key())) throw Error(where, "unknown key '" + name + "'");
    if (it.value().is_object() && schema[it.key()].is_object() && !schema[it.key()].empty())
      check_keys(it.value(), schema[it.key()], where, name);
  }
}

}  // namespace dq::config
