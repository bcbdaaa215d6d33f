#include "core/provenance.h"

#include <unistd.h>

#include <ctime>
#include <filesystem>

#include "core/fs.h"
#include "core/version.h"

namespace dq {
namespace {
std::vector<std::string> g_argv;

std::string shell_quote(const std::string& s) {
  if (!s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_./=:,+@%") ==
                        std::string::npos)
    return s;
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  return out + "'";
}
}  // namespace

void set_command_line(const std::vector<std::string>& argv) { g_argv = argv; }
const std::vector<std::string>& command_line() { return g_argv; }

std::string command_line_string() {
  std::string s;
  for (size_t i = 0; i < g_argv.size(); ++i) {
    if (i) s += ' ';
    s += shell_quote(g_argv[i]);
  }
  return s;
}

std::string utc_now_iso8601() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

nlohmann::json make_provenance(const std::vector<InputRecord>& inputs, const nlohmann::json& extra) {
  nlohmann::json j;
  j["command"] = command_line_string();
  j["argv"] = g_argv;
  std::error_code ec;
  j["cwd"] = std::filesystem::current_path(ec).string();
  j["dq_version"] = version();
  j["dq_commit"] = git_describe();
  j["build"] = build_facts();
  j["created_utc"] = utc_now_iso8601();
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  j["host"] = host;
  j["inputs"] = nlohmann::json::array();
  for (const auto& in : inputs) {
    nlohmann::json r = {{"role", in.role}, {"path", in.path}, {"sha256", in.sha256}};
    for (auto it = in.extra.begin(); it != in.extra.end(); ++it) r[it.key()] = it.value();
    j["inputs"].push_back(r);
  }
  for (auto it = extra.begin(); it != extra.end(); ++it) j[it.key()] = it.value();
  return j;
}

void write_provenance(const std::string& out_dir, const std::vector<InputRecord>& inputs,
                      const nlohmann::json& extra) {
  fs::make_dirs(out_dir);
  fs::atomic_write(std::filesystem::path(out_dir) / "provenance.json",
                   make_provenance(inputs, extra).dump(2) + "\n");
}

}  // namespace dq
