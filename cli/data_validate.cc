// dq data validate: check episodes against the format (EPISODE.md) without changing them.
#include <cstdio>
#include <memory>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/log.h"
#include "data_formats/validate.h"

namespace dq::cli {
namespace {

struct Opts {
  std::vector<std::string> paths;
  bool decode = false;
  int max_problems = 20;
};

int run_validate(const Opts& o) {
  int worst = episode::kValidateClean;
  int64_t n_eps = 0, n_clean = 0, n_rec = 0, n_fatal = 0, frames = 0;
  for (const auto& p : o.paths) {
    for (const auto& dir : episode::find_episode_dirs(p)) {
      auto r = episode::validate(dir, {o.decode});
      ++n_eps;
      frames += r.frames_ok;
      const char* verdict = r.clean() ? "valid" : r.fatal() ? "FATAL" : "recoverable";
      if (r.clean()) ++n_clean;
      else if (r.fatal()) { ++n_fatal; worst = episode::kValidateFatal; }
      else { ++n_rec; worst = std::max(worst, episode::kValidateRecoverable); }
      if (!r.clean() || log::level() >= log::Level::kVerbose)
        std::printf("%s: %s (%lld frames ok)\n", dir.string().c_str(), verdict, static_cast<long long>(r.frames_ok));
      int shown = 0;
      for (const auto& pr : r.problems) {
        if (shown++ == o.max_problems) {
          std::printf("  ... %zu more problems\n", r.problems.size() - o.max_problems);
          break;
        }
        std::printf("  %s: %s [%s]\n", pr.where.c_str(), pr.what.c_str(),
                    pr.severity == episode::Severity::kFatal ? "fatal" : "recoverable");
      }
    }
  }
  std::printf("%lld episodes: %lld valid, %lld recoverable, %lld fatal; %lld good frames\n",
              static_cast<long long>(n_eps), static_cast<long long>(n_clean), static_cast<long long>(n_rec),
              static_cast<long long>(n_fatal), static_cast<long long>(frames));
  if (worst == episode::kValidateRecoverable) log::info("run 'dq data recover' on the recoverable episodes");
  return worst;
}

CommandSpec spec() {
  return {
      "data validate",
      "Check episodes: schema, CRCs, timestamps, images, shapes, NaN/inf",
      "Reads each episode (or every episode of a dataset) and reports every problem with its\n"
      "file and byte offset. Nothing is changed. Exit codes: 0 all valid, 3 some episode is\n"
      "recoverable (run 'dq data recover'), 4 some episode is fatally damaged, 1 error, 2 usage.",
      {"dq data validate sample_data/pick_place", "dq data validate --decode-images dataset/ep_000003"},
      [](CLI::App& app) {
        auto o = std::make_shared<Opts>();
        app.add_option("paths", o->paths, "Episode or dataset directories")->required();
        app.add_flag("--decode-images", o->decode, "Fully decode every PNG (slower; default checks headers)");
        app.add_option("--max-problems", o->max_problems, "Problems listed per episode")->capture_default_str();
        return [o] { return run_validate(*o); };
      }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
