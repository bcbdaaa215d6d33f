// dq data index: rebuild a dataset's index.json from the episodes on disk.
#include <cstdio>
#include <memory>

#include "cli/command.h"
#include "core/log.h"
#include "data_formats/episode.h"

namespace dq::cli {
namespace {

CommandSpec spec() {
  return {"data index",
          "Rebuild a dataset's index.json from its episodes",
          "The index is a cache of per-episode summaries (task, frames, outcome); readers check\n"
          "it against the files and ignore a stale one, so this is only needed for speed.",
          {"dq data index dataset/"},
          [](CLI::App& app) {
            auto dir = std::make_shared<std::string>();
            app.add_option("dataset", *dir, "Dataset directory")->required()->check(CLI::ExistingDirectory);
            return [dir] {
              episode::Dataset::write_index(*dir);
              log::info("wrote {}/index.json ({} episodes)", *dir, episode::Dataset::open(*dir).episodes().size());
              return 0;
            };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
