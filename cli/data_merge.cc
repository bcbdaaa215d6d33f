// dq data merge: several datasets into one new dataset (inputs untouched).
#include <cstdio>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;

struct Opts {
  std::vector<std::string> inputs;
  std::string out;
  bool copy = false;
};

// Hard-links (or copies) every file of an episode tree. Raw files are immutable, so a
// hard link is as safe as a copy and costs no space.
void link_tree(const stdfs::path& src, const stdfs::path& dst, bool copy) {
  for (auto it = stdfs::recursive_directory_iterator(src); it != stdfs::recursive_directory_iterator(); ++it) {
    stdfs::path rel = stdfs::relative(it->path(), src);
    if (it->is_directory()) {
      fs::make_dirs(dst / rel);
      continue;
    }
    std::error_code ec;
    if (!copy) stdfs::create_hard_link(it->path(), dst / rel, ec);
    if (copy || ec) {
      stdfs::copy_file(it->path(), dst / rel, ec);
      if (ec) throw Error((dst / rel).string(), "cannot copy: " + ec.message());
    }
  }
}

int run_merge(const Opts& o) {
  if (stdfs::exists(o.out) && !stdfs::is_empty(o.out)) throw Error(o.out, "output exists and is not empty");
  std::vector<std::pair<stdfs::path, std::string>> eps;  // source dir, dataset input
  std::vector<InputRecord> inputs;
  for (const auto& in : o.inputs) {
    auto ds = episode::Dataset::open(in);
    inputs.push_back({"dataset", in, ds.fingerprint()});
    for (size_t i = 0; i < ds.episodes().size(); ++i) {
      auto v = episode::validate(ds.episode_dir(i));
      if (v.fatal()) throw Error(ds.episode_dir(i).string(), "fatally damaged episode (dq data validate); not merged");
      if (!v.clean()) log::warn("{}: has recoverable problems; merged as is (run dq data recover)", ds.episode_dir(i).string());
      eps.push_back({ds.episode_dir(i), in});
    }
  }
  fs::make_dirs(o.out);
  nlohmann::json mapping = nlohmann::json::array();
  Progress prog("merge", static_cast<int64_t>(eps.size()), "episodes");
  for (size_t i = 0; i < eps.size(); ++i) {
    std::string name = fmt::format("ep_{:06d}", i);
    link_tree(eps[i].first, stdfs::path(o.out) / name, o.copy);
    mapping.push_back({{"episode", name}, {"from", eps[i].first.string()}});
    prog.advance();
  }
  prog.finish();
  episode::Dataset::write_index(o.out);
  write_provenance(o.out, inputs, {{"episodes", mapping}});
  log::info("merged {} episodes from {} datasets into {}", eps.size(), o.inputs.size(), o.out);
  return 0;
}

CommandSpec spec() {
  return {"data merge",
          "Merge datasets into a new dataset (episodes renumbered, inputs untouched)",
          "Files are hard-linked when input and output share a file system (recordings are\n"
          "immutable, so this is safe and takes no space), else copied. The output records where\n"
          "every episode came from in provenance.json.",
          {"dq data merge day1/ day2/ -o all/"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("inputs", o->inputs, "Dataset directories")->required();
            app.add_option("-o,--out", o->out, "New dataset directory")->required();
            app.add_flag("--copy", o->copy, "Copy files instead of hard-linking");
            return [o] { return run_merge(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
