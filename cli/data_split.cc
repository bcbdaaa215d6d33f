// dq data split: a train/val split of a dataset, by episode.
#include <algorithm>
#include <cmath>
#include <map>
#include <memory>

#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/provenance.h"
#include "core/rng.h"
#include "data_formats/episode.h"

namespace dq::cli {
namespace {

struct Opts {
  std::string dir, name = "default";
  double val = 0.2;
  uint64_t seed = 0;
  bool force = false, successful_only = false;
};

int run_split(const Opts& o) {
  if (!(o.val >= 0 && o.val < 1)) throw UsageError("--val must be in [0, 1)");
  auto ds = episode::Dataset::open(o.dir);
  std::filesystem::path out = ds.dir() / "splits" / (o.name + ".json");
  if (std::filesystem::exists(out) && !o.force)
    throw Error(out.string(), "split exists (use --force to replace it, or --name for another)");
  // Stratify by task so every task is represented in both parts.
  std::map<std::string, std::vector<std::string>> by_task;
  for (const auto& e : ds.episodes()) {
    if (o.successful_only && e.outcome != "success") continue;
    by_task[e.task].push_back(e.name);
  }
  if (by_task.empty()) throw Error(o.dir, "no episodes to split");
  Rng rng(o.seed);
  std::vector<std::string> train, val;
  for (auto& [task, names] : by_task) {
    for (size_t i = names.size(); i > 1; --i) std::swap(names[i - 1], names[rng.below(i)]);
    size_t n_val = static_cast<size_t>(std::lround(o.val * names.size()));
    if (o.val > 0 && n_val == 0 && names.size() >= 2) n_val = 1;
    val.insert(val.end(), names.begin(), names.begin() + n_val);
    train.insert(train.end(), names.begin() + n_val, names.end());
  }
  std::sort(train.begin(), train.end());
  std::sort(val.begin(), val.end());
  nlohmann::json j = {{"schema", "dq.split"}, {"train", train}, {"val", val}, {"val_fraction", o.val},
                      {"seed", o.seed}, {"successful_only", o.successful_only},
                      {"provenance", make_provenance({{"dataset", o.dir, ds.fingerprint()}})}};
  fs::make_dirs(out.parent_path());
  fs::atomic_write(out, j.dump(2) + "\n");
  log::info("wrote {}: {} train, {} val episodes", out.string(), train.size(), val.size());
  return 0;
}

CommandSpec spec() {
  return {"data split",
          "Split a dataset into train/val by episode (stratified by task)",
          "Writes <dataset>/splits/<name>.json (derived data; the episodes are not touched).\n"
          "Training and export take --split <name>.",
          {"dq data split dataset/ --val 0.2 --seed 1"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("dataset", o->dir, "Dataset directory")->required();
            app.add_option("--val", o->val, "Fraction of episodes for validation")->capture_default_str();
            app.add_option("--seed", o->seed, "Shuffle seed")->capture_default_str();
            app.add_option("--name", o->name, "Split name")->capture_default_str();
            app.add_flag("--successful-only", o->successful_only, "Leave out episodes not marked success");
            app.add_flag("--force", o->force, "Replace an existing split of that name");
            return [o] { return run_split(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
