// dq/core: logging to stderr, with one process-wide verbosity set by --quiet/--verbose.
#pragma once
#include <fmt/format.h>
#include <string>

namespace dq::log {

enum class Level { kQuiet = 0, kNormal = 1, kVerbose = 2 };
void set_level(Level level);
Level level();
// The prefix of every line, "dq <cmd>" (set by the CLI before a subcommand runs).
void set_prefix(std::string prefix);
const std::string& prefix();

void write_info(const std::string& line);     // shown unless --quiet
void write_verbose(const std::string& line);  // shown with --verbose
void write_warn(const std::string& line);     // always shown, "warning:"

template <class... A> void info(fmt::format_string<A...> f, A&&... a) {
  if (level() >= Level::kNormal) write_info(fmt::format(f, std::forward<A>(a)...));
}
template <class... A> void verbose(fmt::format_string<A...> f, A&&... a) {
  if (level() >= Level::kVerbose) write_verbose(fmt::format(f, std::forward<A>(a)...));
}
template <class... A> void warn(fmt::format_string<A...> f, A&&... a) {
  write_warn(fmt::format(f, std::forward<A>(a)...));
}

}  // namespace dq::log
