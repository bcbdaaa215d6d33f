// dq data recover: make damaged episodes valid again, saying exactly what was lost.
#include <cstdio>
#include <memory>

#include "cli/command.h"
#include "core/log.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"

namespace dq::cli {
namespace {

struct Opts {
  std::vector<std::string> paths;
  bool dry_run = false;
};

int run_recover(const Opts& o) {
  int64_t lost_total = 0, fixed = 0, fatal = 0;
  for (const auto& p : o.paths) {
    std::filesystem::path dataset_dir;
    auto dirs = episode::find_episode_dirs(p);
    if (dirs.size() > 1 || dirs.front() != std::filesystem::path(p)) dataset_dir = p;
    for (const auto& dir : dirs) {
      auto v = episode::validate(dir);
      if (v.clean()) {
        log::verbose("{}: valid, nothing to do", dir.string());
        continue;
      }
      if (v.fatal()) {
        ++fatal;
        for (const auto& pr : v.problems)
          if (pr.severity == episode::Severity::kFatal)
            std::printf("%s: cannot recover: %s: %s\n", dir.string().c_str(), pr.where.c_str(), pr.what.c_str());
        continue;
      }
      if (o.dry_run) {
        std::printf("%s: recoverable, %zu problems (dry run, nothing changed)\n", dir.string().c_str(), v.problems.size());
        continue;
      }
      auto r = episode::recover(dir);
      ++fixed;
      lost_total += r.frames_lost;
      std::printf("%s: recovered: %lld frames kept, %lld lost", dir.string().c_str(),
                  static_cast<long long>(r.frames_kept), static_cast<long long>(r.frames_lost));
      if (!r.lost_seqs.empty()) {
        std::printf(" (frames");
        for (size_t i = 0; i < r.lost_seqs.size() && i < 10; ++i) std::printf(" %lld", static_cast<long long>(r.lost_seqs[i]));
        std::printf("%s)", r.lost_seqs.size() > 10 ? " ..." : "");
      }
      std::printf("\n");
      for (const auto& a : r.actions) std::printf("  %s\n", a.c_str());
    }
    if (!dataset_dir.empty() && fixed && !o.dry_run) episode::Dataset::write_index(dataset_dir);
  }
  std::printf("%lld episodes recovered, %lld frames lost, %lld not recoverable\n", static_cast<long long>(fixed),
              static_cast<long long>(lost_total), static_cast<long long>(fatal));
  return fatal ? episode::kValidateFatal : 0;
}

CommandSpec spec() {
  return {"data recover",
          "Make damaged episodes valid again and report what was lost",
          "For each recoverable episode: moves a torn trailing record, temp files and images\n"
          "without a committed frame under <episode>/recovered/<time>/ (no byte is deleted),\n"
          "lists bad frames in recovery.json so readers skip them, and closes an episode whose\n"
          "writer died with outcome 'unknown'. Prints the frames lost. Exit 0 when every episode\n"
          "is valid afterwards, 4 if some episode is fatally damaged.",
          {"dq data recover dataset/", "dq data recover --dry-run dataset/ep_000012"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("paths", o->paths, "Episode or dataset directories")->required();
            app.add_flag("-n,--dry-run", o->dry_run, "Only say what would be done");
            return [o] { return run_recover(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
