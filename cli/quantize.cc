// dq quantize: train the residual VQ-VAE on raw hand states (paper §III-B, §IV-A) and write
// the quantizer folder: model, K decoded hand states, per-frame codes, report, provenance.
#include <memory>

#include <fmt/format.h>

#include "cli/command.h"
#include "core/log.h"
#include "trainers/quantize.h"

namespace dq::cli {
namespace {

struct Opts : trainers::QuantizeOptions {
  bool no_reseed = false;
};

int run_quantize(Opts o) {
  o.train.reseed_dead = !o.no_reseed;
  const trainers::QuantizeResult r = trainers::quantize_hand_states(o);
  log::info("{} of {} codes used; recon MSE {:.4g} vs k-means bound {:.4g} ({:.2f}x); wrote {}", r.codes_used,
            r.num_states, r.recon_mse, r.kmeans_mse, r.ratio, o.out);
  if (r.codes_used < r.num_states)
    log::warn("{} of {} codes are never used by the data", r.num_states - r.codes_used, r.num_states);
  return 0;
}

CommandSpec spec() {
  return {"quantize",
          "Train the residual VQ-VAE hand-state quantizer (K = codes^layers hand states)",
          "Input: a dq dataset (hand state of every frame of every selected episode), one episode, or a\n"
          "plain N x D .npy / .csv of hand states. States are normalised per joint (joints that never move\n"
          "stay constant); codebooks start from k-means++ on the data (--init); dead codes and unused code\n"
          "combinations are re-seeded; every --eval-every epochs the model is scored on all the data (codes\n"
          "used, then MSE through the codes) and the best parameters are the result.\n"
          "Writes to the output folder: model.safetensors + model.json (normalisation, hyperparameters),\n"
          "codebook.npy/.json (the K decoded hand states), codes.npy (code of every input frame),\n"
          "report.txt/.json/.png (recon MSE per joint, code usage, k-means K-point bound, loss curve),\n"
          "provenance.json. Next: dq reindex.",
          {"dq quantize sample_data/pick_place -o out/quant", "dq quantize states.npy -o out/quant --epochs 300 --codes 4 --layers 2"},
          [](CLI::App& app) {
            auto o = std::make_shared<Opts>();
            app.add_option("input", o->input, "Dataset dir, episode dir, .npy or .csv of hand states")->required();
            app.add_option("-o,--out", o->out, "Output folder")->required();
            app.add_option("--task", o->sel.task, "Only episodes of this task");
            app.add_option("--split", o->sel.split, "Only episodes of this split (see dq data split)");
            app.add_option("--part", o->sel.part, "Part of the split: train or val")->capture_default_str();
            app.add_option("--field", o->sel.field, "Episode field: state (measured) or action (commanded)")->capture_default_str();
            app.add_option("--dim", o->dim, "Expected joints per state (0: any)")->capture_default_str();
            app.add_option("--layers", o->model.layers, "Residual layers L")->capture_default_str()->check(CLI::Range(1, 8));
            app.add_option("--codes", o->model.codes, "Codes per layer C (K = C^L)")->capture_default_str()->check(CLI::Range(1, 4096));
            app.add_option("--latent", o->model.latent_dim, "Latent dimension")->capture_default_str()->check(CLI::PositiveNumber);
            app.add_option("--hidden", o->model.hidden, "Hidden width of encoder and decoder")->capture_default_str()->check(CLI::PositiveNumber);
            app.add_option("--depth", o->model.depth, "Hidden layers of encoder and decoder")->capture_default_str()->check(CLI::Range(0, 16));
            app.add_option("--activation", o->model.activation, "relu, gelu, mish, silu, tanh")->capture_default_str();
            app.add_option("--beta", o->model.beta, "Codebook loss weight")->capture_default_str()->check(non_negative);
            app.add_option("--gamma", o->model.gamma, "Commitment loss weight")->capture_default_str()->check(non_negative);
            app.add_option("--lr", o->train.lr, "Adam learning rate")->capture_default_str()->check(positive);
            app.add_option("--batch", o->train.batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
            app.add_option("--epochs", o->train.epochs, "Epochs")->capture_default_str()->check(CLI::NonNegativeNumber);
            app.add_option("--seed", o->seed, "Random seed")->capture_default_str();
            app.add_option("--init", o->train.init, "Codebook init: kmeans-states, kmeans or random")->capture_default_str();
            app.add_option("--warm-steps", o->train.warm_steps, "Warm-start steps of kmeans-states init")->capture_default_str();
            app.add_option("--eval-every", o->train.eval_every, "Score on all data every N epochs, keep the best (0: keep the last)")
                ->capture_default_str();
            app.add_option("--kmeans-restarts", o->kmeans_restarts, "k-means runs for the report's bound")->capture_default_str();
            app.add_flag("--no-reseed", o->no_reseed, "Do not re-seed dead codes");
            app.add_flag("--force", o->force, "Replace an existing quantizer in the output folder");
            return [o] { return run_quantize(*o); };
          }};
}

DQ_REGISTER_COMMAND(spec());

}  // namespace
}  // namespace dq::cli
