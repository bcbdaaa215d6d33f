#include "core/log.h"

#include <cstdio>
#include <mutex>

namespace dq::log {
namespace {
Level g_level = Level::kNormal;
std::string g_prefix = "dq";
std::mutex g_mu;
void emit(const std::string& s) {
  std::lock_guard<std::mutex> lock(g_mu);
  std::fputs(s.c_str(), stderr);
  std::fputc('\n', stderr);
}
}  // namespace

void set_level(Level l) { g_level = l; }
Level level() { return g_level; }
void set_prefix(std::string p) { g_prefix = std::move(p); }
const std::string& prefix() { return g_prefix; }
void write_info(const std::string& line) { emit(g_prefix + ": " + line); }
void write_verbose(const std::string& line) { emit(g_prefix + ": " + line); }
void write_warn(const std::string& line) { emit(g_prefix + ": warning: " + line); }

}  // namespace dq::log
