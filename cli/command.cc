#include "cli/command.h"

#include <algorithm>
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <sstream>

#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/provenance.h"
#include "core/version.h"

namespace dq::cli {
namespace {

std::vector<CommandSpec>& registry() {
  static std::vector<CommandSpec> r;
  return r;
}

std::vector<std::string> split_words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

std::string overview() {
  std::ostringstream o;
  o << "dq " << version() << " — DQ-RISE: dexterous manipulation with quantized hand state.\n\n"
    << "Usage: dq [--quiet|--verbose] [--threads N] <command> [options]\n"
    << "       dq help [<command>]    dq <command> --help    dq --version\n\n"
    << "Commands:\n";
  auto cmds = commands();
  std::sort(cmds.begin(), cmds.end(), [](auto& a, auto& b) { return a.name < b.name; });
  size_t w = 0;
  for (auto& c : cmds) w = std::max(w, c.name.size());
  for (auto& c : cmds) o << "  " << c.name << std::string(w + 2 - c.name.size(), ' ') << c.summary << "\n";
  o << "\nExamples:\n";
  for (auto& c : cmds)
    if (!c.examples.empty()) o << "  " << c.examples.front() << "\n";
  o << "\nExit codes: 0 success, 1 runtime failure, 2 bad usage (see each command's --help).\n";
  return o.str();
}

struct Built {
  std::unique_ptr<CLI::App> app;
  std::map<CLI::App*, std::pair<const CommandSpec*, Runner>> leaves;
};

Built build(int& threads, bool& quiet, bool& verbose, bool& show_version) {
  Built b;
  b.app = std::make_unique<CLI::App>("dq — DQ-RISE toolkit", "dq");
  auto* app = b.app.get();
  app->set_help_flag("-h,--help", "Show help");
  app->add_flag("-q,--quiet", quiet, "Print only errors and warnings");
  app->add_flag("-v,--verbose", verbose, "Print more detail");
  app->add_option("--threads", threads, "Worker threads (default: env DQ_THREADS, else all cores)")
      ->check(CLI::Range(1, 4096));
  app->add_flag("--version", show_version, "Print version and build facts");
  app->fallthrough();  // global flags may appear after the subcommand too
  for (const auto& spec : commands()) {
    auto words = split_words(spec.name);
    CLI::App* parent = app;
    for (size_t i = 0; i + 1 < words.size(); ++i) {
      CLI::App* g = nullptr;
      try {
        g = parent->get_subcommand(words[i]);
      } catch (const CLI::OptionNotFound&) {
      }
      if (!g) {
        g = parent->add_subcommand(words[i], words[i] + " tools (dq " + words[i] + " --help)");
        g->require_subcommand(1);
        g->fallthrough();
      }
      parent = g;
    }
    CLI::App* sub = parent->add_subcommand(words.back(), spec.summary);
    sub->fallthrough();
    std::string footer = spec.description.empty() ? "" : "\n" + spec.description + "\n";
    if (!spec.examples.empty()) {
      footer += "\nExample" + std::string(spec.examples.size() > 1 ? "s" : "") + ":\n";
      for (auto& e : spec.examples) footer += "  " + e + "\n";
    }
    sub->footer(footer);
    Runner r = spec.define(*sub);
    b.leaves[sub] = {&spec, std::move(r)};
  }
  return b;
}

}  // namespace

namespace {
CLI::Validator number_check(bool (*ok)(double), const char* what) {
  return CLI::Validator(
      [ok, what](std::string& v) -> std::string {
        double x = 0;
        try {
          size_t used = 0;
          x = std::stod(v, &used);
          if (used != v.size()) return std::string("not a number: ") + v;
        } catch (const std::exception&) {
          return std::string("not a number: ") + v;
        }
        return ok(x) ? std::string() : std::string("must be ") + what + ", got " + v;
      },
      what);
}
}  // namespace

const CLI::Validator positive = number_check([](double x) { return x > 0; }, "> 0");
const CLI::Validator non_negative = number_check([](double x) { return x >= 0; }, ">= 0");

bool register_command(CommandSpec spec) {
  registry().push_back(std::move(spec));
  return true;
}

const std::vector<CommandSpec>& commands() { return registry(); }

int run(const std::vector<std::string>& argv_in) {
  set_command_line(argv_in);
  std::vector<std::string> args(argv_in.begin() + (argv_in.empty() ? 0 : 1), argv_in.end());
  log::set_prefix("dq");
  log::set_level(log::Level::kNormal);

  // `dq help [cmd...]` is `dq [cmd...] --help`.
  if (!args.empty() && args[0] == "help") {
    args.erase(args.begin());
    args.push_back("--help");
  }
  if (args.empty()) {
    std::fputs(overview().c_str(), stdout);
    return kExitOk;
  }

  int threads = 0;
  bool quiet = false, verbose = false, show_version = false;
  Built b = build(threads, quiet, verbose, show_version);
  if (args.size() == 1 && (args[0] == "-h" || args[0] == "--help")) {
    std::fputs(overview().c_str(), stdout);
    return kExitOk;
  }

  // A command word that names no command is an error even with --help (which CLI11 would
  // answer with the general help): walk the leading words down the command groups.
  {
    CLI::App* cur = b.app.get();
    std::string where = "dq";
    for (const auto& a : args) {
      if (a.empty() || a[0] == '-' || cur->get_subcommands({}).empty()) break;
      CLI::App* next = nullptr;
      try {
        next = cur->get_subcommand(a);
      } catch (const CLI::OptionNotFound&) {
      }
      if (!next) {
        std::fprintf(stderr, "%s: error: unknown command '%s' (try '%s --help')\n", where.c_str(), a.c_str(),
                     where.c_str());
        return kExitUsage;
      }
      where += " " + a;
      cur = next;
    }
  }
  std::vector<std::string> rev(args.rbegin(), args.rend());
  try {
    b.app->parse(rev);
  } catch (const CLI::CallForHelp& e) {
    return b.app->exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return b.app->exit(e);
  } catch (const CLI::ParseError& e) {
    // Find the deepest subcommand named, for the error prefix.
    std::string where = "dq";
    CLI::App* cur = b.app.get();
    size_t used = 0;
    for (const auto& a : args) {
      CLI::App* next = nullptr;
      try {
        next = cur->get_subcommand(a);
      } catch (...) {
      }
      if (!next) break;
      where += " " + a;
      cur = next;
      ++used;
    }
    if (show_version) {
      std::printf("%s\n", build_facts().c_str());
      return kExitOk;
    }
    if (!cur->get_subcommands({}).empty()) {  // a command group: `dq data`, `dq data bogus`
      if (used < args.size() && !args[used].empty() && args[used][0] != '-') {
        std::fprintf(stderr, "%s: error: unknown command '%s' (try '%s --help')\n", where.c_str(),
                     args[used].c_str(), where.c_str());
      } else if (used == args.size() && used > 0) {
        std::fputs(cur->help().c_str(), stdout);
      } else {
        std::fprintf(stderr, "%s: error: %s (try '%s --help')\n", where.c_str(), e.what(), where.c_str());
      }
      return kExitUsage;
    }
    std::fprintf(stderr, "%s: error: %s (try '%s --help')\n", where.c_str(), e.what(), where.c_str());
    return kExitUsage;
  }
  if (threads > 0) set_num_threads(threads);
  if (show_version) {
    std::printf("%s\n", build_facts().c_str());
    return kExitOk;
  }
  log::set_level(quiet ? log::Level::kQuiet : verbose ? log::Level::kVerbose : log::Level::kNormal);

  // Find the selected leaf.
  CLI::App* cur = b.app.get();
  std::string name = "dq";
  for (;;) {
    auto subs = cur->get_subcommands();
    if (subs.empty()) break;
    cur = subs.front();
    name += " " + cur->get_name();
  }
  auto it = b.leaves.find(cur);
  if (it == b.leaves.end()) {
    std::fputs(overview().c_str(), stdout);
    return kExitOk;
  }
  log::set_prefix(name);
  try {
    return it->second.second();
  } catch (const dq::UsageError& e) {
    std::fprintf(stderr, "%s: error: %s (try '%s --help')\n", name.c_str(), e.what(), name.c_str());
    return kExitUsage;
  } catch (const dq::Error& e) {
    std::fprintf(stderr, "%s: error: %s\n", name.c_str(), e.message().c_str());
    return kExitFailure;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: error: out of memory\n", name.c_str());
    return kExitFailure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", name.c_str(), e.what());
    return kExitFailure;
  }
}

}  // namespace dq::cli
