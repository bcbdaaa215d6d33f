// dq seal: seal a run folder's run.json — run_sha256 over its content and the weights' SHA-256
// (lib/core/run_seal.h), which dq deploy, dq eval and dq export require — for a run trained
// before dq sealed its runs, or a run.json changed on purpose. A record of what was sealed, when
// and by which dq goes to RUN/seal_provenance.json.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/provenance.h"
#include "core/run_seal.h"
#include "deploy/policy_runner.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;

struct Opts {
  std::string run;
  bool reseal = false, no_checkpoints = false;
};

int run_seal_command(const Opts& o) {
  const stdfs::path run(o.run);
  std::vector<stdfs::path> dirs = {run};
  if (!o.no_checkpoints && stdfs::is_directory(run / "checkpoints")) {
    std::vector<stdfs::path> ck;
    for (const auto& e : stdfs::directory_iterator(run / "checkpoints"))
      if (e.is_directory() && stdfs::exists(e.path() / "run.json")) ck.push_back(e.path());
    std::sort(ck.begin(), ck.end());
    dirs.insert(dirs.end(), ck.begin(), ck.end());
  }
  std::vector<InputRecord> inputs;
  int sealed = 0;
  for (const auto& d : dirs) {
    const SealRecord r = seal_run_folder(d, o.reseal);
    std::printf("%s: %s\n", r.run_json.c_str(), r.sealed ? "sealed" : "already sealed, unchanged");
    if (!r.sealed) continue;
    ++sealed;
    inputs.push_back({"run.json", r.run_json, r.old_sha256, {{"run_sha256", r.run_sha256}}});
    inputs.push_back({"weights", r.weights, r.weights_sha256});
  }
  deploy::PolicyRunner check(run.string());  // the run loads as dq deploy loads it
  for (size_t i = 1; i < dirs.size(); ++i) read_sealed_run(dirs[i]);
  if (sealed > 0)
    fs::atomic_write(run / "seal_provenance.json",
                     make_provenance(inputs, {{"note", "run.json sealed by dq seal, not by the training"}}).dump(2) + "\n");
  log::info("{} of {} run.json sealed{}", sealed, dirs.size(), sealed ? " (record: " + (run / "seal_provenance.json").string() + ")" : "");
  return 0;
}

CommandSpec spec() {
  return {"seal",
          "Seal a run folder's run.json with its weights' hash, so that dq deploy / eval / export accept it",
          "dq train writes run.json with run_sha256: the SHA-256 of its canonical content (which includes\n"
          "weights_sha256, the weights' SHA-256); dq deploy, dq eval and dq export refuse a run whose\n"
          "run_sha256 is missing or does not match (a changed normalisation, crop, camera or deploy limit\n"
          "changes what reaches the arm). dq seal writes both for RUN/run.json and, unless\n"
          "--no-checkpoints, each RUN/checkpoints/*/run.json: for runs trained before dq sealed them.\n"
          "Check the run first: sealing declares its run.json to be what was trained. Weights that\n"
          "differ from a recorded weights_sha256 are refused; a run.json changed since it was sealed\n"
          "is refused unless --reseal. The run is then loaded as dq deploy loads it, and what was sealed\n"
          "(the old run.json's hash, the new seal, the weights, the dq build, the time) is recorded in\n"
          "RUN/seal_provenance.json. An intact seal is left as it is.",
          {"dq seal out/run", "dq seal --reseal sample_data/policies/pick_place_dqrise"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("run", o->run, "Run folder of dq train or dq export (or a checkpoint folder)")->required();
            app.add_flag("--reseal", o->reseal, "Seal again a run.json changed since it was sealed (deliberately)");
            app.add_flag("--no-checkpoints", o->no_checkpoints, "Only RUN/run.json, not RUN/checkpoints/*/run.json");
            return [o] { return run_seal_command(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
