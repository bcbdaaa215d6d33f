// dq CLI: how a subcommand is declared. One file per subcommand defines a CommandSpec
// (name, one-line summary, description, examples, options) and registers it with
// DQ_REGISTER_COMMAND; `dq`, `dq help` and `dq <cmd> --help` are generated from these.
//
// Conventions every subcommand follows (see docs/commands.md, "Conventions shared by every command"):
//   exit 0 success, 1 runtime failure, 2 bad usage (commands may document others, e.g.
//   `dq data validate`); errors are thrown (dq::Error / dq::UsageError) and printed by the
//   edge as one line: "dq <cmd>: error: <file>: <what is wrong>".
#pragma once
#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace dq::cli {

// Runs the command after parsing; returns the exit code.
using Runner = std::function<int()>;

struct CommandSpec {
  std::string name;      // "quantize", or "data info" for a nested subcommand
  std::string summary;   // one line, shown in `dq help`
  std::string description;
  std::vector<std::string> examples;  // full command lines
  // Adds the command's options to `app` (binding them to variables it owns, e.g. in a
  // shared_ptr captured by the returned runner) and returns the runner.
  std::function<Runner(CLI::App& app)> define;
};

bool register_command(CommandSpec spec);

// Option checks for real numbers with a short message ("--lr: must be > 0, got 0"); CLI11's
// own PositiveNumber prints the whole double range.
extern const CLI::Validator positive;
extern const CLI::Validator non_negative;
const std::vector<CommandSpec>& commands();

// Runs dq with the given argv (argv[0] = "dq"), in-process; returns the exit code.
// Used by main() and by tests.
int run(const std::vector<std::string>& argv);

// Exit codes shared by all commands.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

}  // namespace dq::cli

#define DQ_CONCAT_INNER(a, b) a##b
#define DQ_CONCAT(a, b) DQ_CONCAT_INNER(a, b)
// In a subcommand's .cc: DQ_REGISTER_COMMAND(make_spec());
#define DQ_REGISTER_COMMAND(spec_expr) \
  static const bool DQ_CONCAT(dq_registered_, __LINE__) = ::dq::cli::register_command(spec_expr)
