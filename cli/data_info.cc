// dq data info: a summary table of a dataset.
#include <cstdio>
#include <map>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "core/progress.h"
#include "data_formats/episode.h"

namespace dq::cli {
namespace {

struct Opts {
  std::string dir;
  bool json = false, per_episode = false;
};

int run_info(const Opts& o) {
  auto ds = episode::Dataset::open(o.dir);
  const auto& eps = ds.episodes();
  struct TaskStat { int64_t episodes = 0, frames = 0, success = 0, failure = 0, other = 0; double duration = 0; };
  std::map<std::string, TaskStat> tasks;
  TaskStat total;
  std::map<int, int64_t> cams;
  for (const auto& e : eps) {
    for (TaskStat* t : {&tasks[e.task], &total}) {
      t->episodes++;
      t->frames += e.frames;
      t->duration += e.duration;
      if (e.outcome == "success") t->success++;
      else if (e.outcome == "failure") t->failure++;
      else t->other++;
    }
    cams[e.cameras]++;
  }
  if (o.json) {
    nlohmann::json j;
    j["dataset"] = o.dir;
    j["episodes"] = total.episodes;
    j["frames"] = total.frames;
    j["duration_s"] = total.duration;
    for (const auto& [name, t] : tasks)
      j["tasks"][name] = {{"episodes", t.episodes}, {"frames", t.frames}, {"duration_s", t.duration},
                          {"success", t.success}, {"failure", t.failure}, {"other", t.other}};
    if (o.per_episode)
      for (const auto& e : eps)
        j["per_episode"].push_back({{"name", e.name}, {"task", e.task}, {"frames", e.frames}, {"duration_s", e.duration},
                                    {"cameras", e.cameras}, {"outcome", e.outcome}, {"source", e.source}});
    std::printf("%s\n", j.dump(2).c_str());
    return 0;
  }
  std::printf("dataset %s: %lld episodes, %lld frames, %s recorded\n", o.dir.c_str(),
              static_cast<long long>(total.episodes), static_cast<long long>(total.frames),
              format_duration(total.duration).c_str());
  std::string camline;
  for (const auto& [n, c] : cams) camline += fmt::format("{}{} episodes with {} cameras", camline.empty() ? "" : ", ", c, n);
  if (!camline.empty()) std::printf("cameras: %s\n", camline.c_str());
  std::printf("\n%-20s %8s %9s %10s %8s %8s %8s %8s\n", "task", "episodes", "frames", "duration", "success", "failure",
              "other", "success%");
  auto row = [](const std::string& name, const TaskStat& t) {
    int64_t judged = t.success + t.failure;
    std::string pct = judged ? fmt::format("{:.1f}", 100.0 * t.success / judged) : "-";
    std::printf("%-20s %8lld %9lld %10s %8lld %8lld %8lld %8s\n", name.c_str(), static_cast<long long>(t.episodes),
                static_cast<long long>(t.frames), format_duration(t.duration).c_str(), static_cast<long long>(t.success),
                static_cast<long long>(t.failure), static_cast<long long>(t.other), pct.c_str());
  };
  for (const auto& [name, t] : tasks) row(name, t);
  if (tasks.size() > 1) row("(all)", total);
  if (o.per_episode) {
    std::printf("\n%-14s %-16s %7s %9s %7s %-9s %s\n", "episode", "task", "frames", "duration", "cameras", "outcome", "source");
    for (const auto& e : eps)
      std::printf("%-14s %-16s %7lld %9s %7d %-9s %s\n", e.name.c_str(), e.task.c_str(), static_cast<long long>(e.frames),
                  format_duration(e.duration).c_str(), e.cameras, e.outcome.c_str(), e.source.c_str());
  }
  return 0;
}

CommandSpec spec() {
  return {"data info",
          "Summary table of a dataset: episodes, frames, duration, cameras, tasks, success",
          "'other' counts episodes whose outcome is unknown/aborted or that were never closed;\n"
          "success% is over the episodes judged success or failure.",
          {"dq data info sample_data/pick_place", "dq data info --episodes --json dataset/"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("dataset", o->dir, "Dataset directory")->required();
            app.add_flag("--json", o->json, "Print JSON instead of a table");
            app.add_flag("-e,--episodes", o->per_episode, "Also list every episode");
            return [o] { return run_info(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
