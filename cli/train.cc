// dq train: train the RISE policy with one of the paper's four hand-action schemes.
#include <cstdio>
#include <filesystem>
#include <memory>

#include <fmt/format.h>

#include "cli/cloud_dump.h"
#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "trainers/data_parallel.h"
#include "trainers/policy_trainer.h"

namespace dq::cli {
namespace {

struct Opts {
  trainers::TrainOptions t;
  int epochs = 0, batch = 0;
  double lr = 0;
  bool print_config = false;
  int dump_clouds = 0;  // --dump-clouds N
};

int run_train(Opts& o) {
  if (o.epochs > 0) o.t.overrides.push_back("train.epochs=" + std::to_string(o.epochs));
  if (o.batch > 0) o.t.overrides.push_back("train.batch_size=" + std::to_string(o.batch));
  if (o.lr > 0) o.t.overrides.push_back("train.lr=" + std::to_string(o.lr));
  if (o.print_config) {
    std::printf("%s\n", trainers::resolve_train_config(o.t).dump(2).c_str());
    return 0;
  }
  if (o.t.resume.empty() && o.t.data.empty()) throw UsageError("--data is required (or --resume RUN)");
  // --dump-clouds N: the first N training samples of this process as the network gets them,
  // into RUN/clouds/ (made at the first batch: the run folder must not exist before).
  std::unique_ptr<CloudDumper> dumper;
  if (o.dump_clouds > 0) {
    const std::string run = o.t.resume.empty() ? o.t.out : o.t.resume;
    if (run.empty()) throw UsageError("--dump-clouds needs --out RUN (the clouds go to RUN/clouds/)");
    o.t.on_batch = [&o, &dumper, run](const policy::Batch& b, int epoch) {
      if (!dumper) {
        const std::filesystem::path tc = std::filesystem::path(run) / "train_config.json";
        const auto d = nlohmann::json::parse(fs::read_file(tc)).at("config").at("data");
        perception::Box box;
        for (int k = 0; k < 3; ++k) box.min[k] = d.at("workspace_min")[k], box.max[k] = d.at("workspace_max")[k];
        dumper = std::make_unique<CloudDumper>(std::filesystem::path(run) / "clouds", box,
                                               "dq train sample (augmented policy input)");
      }
      for (const auto& c : b.clouds) {
        if (dumper->count() >= o.dump_clouds) break;
        dumper->dump(c, fmt::format("sample_{:04d}", dumper->count()), {{"epoch", epoch}});
      }
      if (dumper->count() < o.dump_clouds) return true;
      log::info("wrote {} training clouds to {}", dumper->count(), dumper->dir().string());
      return false;
    };
  }
  // Under mpirun an error on one rank would leave the others waiting in a collective call:
  // report it with the rank and end the whole job.
  const auto& comm = trainers::Comm::world();
  trainers::TrainSummary s;
  try {
    s = trainers::train_policy(o.t);
  } catch (const std::exception& e) {
    if (!comm.distributed()) throw;
    std::fprintf(stderr, "%s: error: rank %d of %d: %s\n", log::prefix().c_str(), comm.rank(), comm.size(), e.what());
    std::fflush(stderr);
    comm.abort(1);
  }
  log::info("trained {} epochs: loss {:.4f} -> {:.4f}{}, {:.1f} samples/s", s.epochs_run, s.first_loss, s.last_loss,
            s.last_val > 0 ? fmt::format(", validation {:.4f}", s.last_val) : std::string(), s.samples_per_second);
  return 0;
}

CommandSpec spec() {
  return {"train",
          "Train the RISE diffusion policy (schemes: code, raw, separate, classify)",
          "Point clouds of the episodes' cameras (merged in the base frame, cropped, voxelised, cached as\n"
          "derived data) -> sparse ResNet encoder -> transformer -> diffusion head(s) predicting a chunk of\n"
          "arm actions (TCP xyz + 6-D rotation) with the hand part of the scheme:\n"
          "  code      DQ-RISE: arm + the re-indexed hand code in one diffusion (needs --quant after dq reindex)\n"
          "  raw       RISE: arm + the 6 hand joints in one diffusion\n"
          "  separate  RISE-S: arm and hand from two diffusion heads\n"
          "  classify  DQ-RISE-C: arm diffusion, then a classifier over the K codes (needs --quant)\n"
          "--config small (CPU budget) or default (the RISE sizes), or a YAML file like\n"
          "trainers/configs/small.yaml; --set section.key=value overrides any key (see --print-config).\n"
          "Writes RUN/policy.safetensors + run.json (what dq deploy loads), loss.csv/png, checkpoints/;\n"
          "--resume RUN continues from the last checkpoint with the same loss curve.\n"
          "Under mpirun the ranks split every batch and sum gradients (MPI data parallelism): N ranks with\n"
          "batch B follow one process with batch B; rank 0 writes the run folder.",
          {"dq train --data sample_data/pick_place --quant out/quant --hand code --out out/run --epochs 20",
           "dq train --resume out/run --epochs 40",
           "mpirun -np 2 dq train --data sample_data/pick_place --hand raw --out out/run_mpi --epochs 20"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("--data", o->t.data, "Dataset directory");
            app.add_option("--quant", o->t.quant, "Quantizer folder (dq quantize + dq reindex), for code/classify");
            app.add_option("--hand", o->t.hand, "Hand scheme: code, raw, separate, classify")->capture_default_str();
            app.add_option("-o,--out", o->t.out, "Run folder to create");
            app.add_option("--resume", o->t.resume, "Continue this run folder from its last checkpoint");
            app.add_option("--config", o->t.config, "small, default, or a YAML file")->capture_default_str();
            app.add_option("--set", o->t.overrides, "Override a config key: section.key=value (repeatable)");
            app.add_option("--split", o->t.split, "Split name (dq data split) for train/val; default: hold out data.val_fraction");
            app.add_option("--task", o->t.task, "Only episodes of this task");
            app.add_option("--epochs", o->epochs, "Shortcut for --set train.epochs=N");
            app.add_option("--batch-size", o->batch, "Shortcut for --set train.batch_size=N");
            app.add_option("--lr", o->lr, "Shortcut for --set train.lr=X");
            app.add_flag("--print-config", o->print_config, "Print the resolved configuration and exit");
            auto* dump = app.add_option("--dump-clouds", o->dump_clouds,
                           "Write the first N training samples' clouds as the network gets them (augmented, voxelised, "
                           "base frame, with colours) to RUN/clouds/sample_<k>.ply, with workspace_box.ply and clouds.json");
            app.add_option("--stop-after", o->t.stop_after_epochs, "Stop (checkpointed) after N epochs of this process; --resume continues");
            app.add_flag("--profile", o->t.profile,
                         "Time every op (forward, backward) and stage (data, forward, backward, optimiser) of every step; "
                         "writes RUN/profile.md");
            return [o, dump] {
              if (dump->count() && o->dump_clouds <= 0) throw UsageError("--dump-clouds N: N must be >= 1 (the samples to write)");
              return run_train(*o);
            };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
