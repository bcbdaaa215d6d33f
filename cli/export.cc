// dq export: a trained policy as a self-contained folder to deploy elsewhere (the robot PC, a
// sample policy): the deploy weights (optionally in half precision, half the size), their
// config, run.json with the new weights' hash, the quantizer copy, and the training's record.
#include <filesystem>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/provenance.h"
#include "core/run_seal.h"
#include "policy/run_manifest.h"
#include "data_formats/safetensors.h"
#include "deploy/policy_runner.h"
#include "policy/policy.h"

namespace dq::cli {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;

struct Opts {
  std::string run, out;
  bool half = false, force = false;
};

// The first of `names` found in dir, dir/.. and dir/../.. (a checkpoint folder's run).
stdfs::path find_up(const stdfs::path& dir, const std::string& name) {
  for (stdfs::path d : {dir, dir / "..", dir / ".." / ".."})
    if (stdfs::exists(d / name)) return (d / name).lexically_normal();
  return {};
}

int run_export(const Opts& o) {
  const stdfs::path src(o.run), out(o.out);
  const stdfs::path rj = src / "run.json";
  if (!stdfs::exists(rj)) throw Error(rj.string(), "not a dq train run or checkpoint (no run.json)");
  if (stdfs::exists(out) && !stdfs::is_empty(out) && !o.force)
    throw Error(out.string(), "output folder exists and is not empty (use --force to replace it)");
  deploy::PolicyRunner check(src.string());  // the source loads (seal, hashes, quantizer, config)
  policy::RunManifest run = policy::read_run_manifest(src.string());
  const stdfs::path weights = src / run.weights;
  if (o.force && stdfs::exists(out)) stdfs::remove_all(out);
  fs::make_dirs(out);
  // Weights: copied, or every F32 tensor rounded to F16 (the loader widens it back).
  auto f = safetensors::load(weights.string());
  if (o.half)
    for (auto& [name, e] : f.tensors)
      if (e.dtype == "F32") {
        const auto v = safetensors::to_floats(e, weights.string() + ": " + name);
        e = safetensors::from_floats_f16(v.data(), e.shape);
      }
  const stdfs::path w = out / "policy.safetensors";
  safetensors::save(w.string(), f);
  fs::atomic_write(out / "policy.json", fs::read_file(policy::config_path_for(weights.string())));
  run.weights = "policy.safetensors";
  run.weights_sha256 = sha256_file(w.string());
  run.weights_dtype = o.half ? "F16" : "F32";
  if (run.quant_copy) {
    const stdfs::path q = src / *run.quant_copy / "reindex.json";
    fs::make_dirs(out / "quant");
    fs::atomic_write(out / "quant" / "reindex.json", fs::read_file(q));
    run.quant_copy = "quant";
  }
  policy::write_run_manifest(out.string(), run);  // the new weights' hash, sealed again
  // The training's record, where the run has it.
  for (const auto& [name, as] : std::vector<std::pair<std::string, std::string>>{
           {"train_config.json", "train_config.json"}, {"loss.csv", "loss.csv"}, {"timing.csv", "timing.csv"},
           {"provenance.json", "train_provenance.json"}}) {
    const stdfs::path p = find_up(src, name);
    if (!p.empty()) fs::atomic_write(out / as, fs::read_file(p));
  }
  write_provenance(out.string(), {{"policy", src.string(), sha256_file(weights.string())}},
                   {{"weights_dtype", o.half ? "F16" : "F32"}});
  deploy::PolicyRunner exported(out.string());  // and the export loads too
  log::info("exported {} to {} ({} weights, {:.1f} MB)", src.string(), out.string(), o.half ? "F16" : "F32",
            static_cast<double>(stdfs::file_size(w)) / 1e6);
  return 0;
}

CommandSpec spec() {
  return {"export",
          "Package a trained policy as a self-contained folder (optionally half-precision weights)",
          "Copies what dq deploy / dq eval need from a run folder or one of its checkpoints\n"
          "(RUN/checkpoints/epoch_N): the deploy weights and their config, run.json (normalisation,\n"
          "cloud settings, trained cameras, run-time defaults) with the new weights' SHA-256, sealed\n"
          "again (run_sha256), the quantizer's re-index, and the training's config, loss curve and\n"
          "provenance. A source without a valid seal is refused (dq seal). --half stores\n"
          "the weights as IEEE half (F16), half the size; they are widened to float32 on load (the\n"
          "UNet already runs in half precision at inference). Both folders are loaded as a check.",
          {"dq export out/run -o policies/pick_place --half"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("run", o->run, "Run folder of dq train, or RUN/checkpoints/epoch_N")->required();
            app.add_option("-o,--out", o->out, "Output folder")->required();
            app.add_flag("--half", o->half, "Store the weights in half precision (F16)");
            app.add_flag("--force", o->force, "Replace an existing output folder");
            return [o] { return run_export(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
