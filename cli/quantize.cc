// dq quantize: train the residual VQ-VAE on raw hand states (paper §III-B, §IV-A) and write
// the quantizer folder: model, K decoded hand states, per-frame codes, report, provenance.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "cli/command.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "core/rng.h"
#include "data_formats/npy.h"
#include "nn/checkpoint.h"
#include "quant/kmeans.h"
#include "quant/rvq.h"
#include "trainers/hand_data.h"
#include "trainers/plots.h"
#include "trainers/quantizer_trainer.h"

namespace dq::cli {
namespace {
namespace stdfs = std::filesystem;

struct Opts {
  std::string input, out;
  trainers::HandSelect sel;
  quant::RvqConfig model;
  trainers::QuantizerTrainOptions train;
  uint64_t seed = 0;
  int dim = 6;
  int kmeans_restarts = 4;
  bool no_reseed = false, force = false;
};

std::vector<double> row_vec(const Eigen::MatrixXd& m, int64_t r) {
  std::vector<double> v(m.cols());
  for (int64_t j = 0; j < m.cols(); ++j) v[j] = m(r, j);
  return v;
}

int run_quantize(Opts o) {
  o.model.validate();
  const int K = o.model.num_states();
  // ---- input ------------------------------------------------------------------------
  trainers::HandStates hs = trainers::load_hand_states(o.input, o.sel);
  const Eigen::MatrixXd& x = hs.x;
  if (o.dim > 0 && x.cols() != o.dim)
    throw Error(o.input, fmt::format("hand states have {} columns, expected {} (--dim; 0 accepts any)", x.cols(), o.dim));
  int64_t distinct = quant::count_distinct_rows(x, K);
  if (distinct < K)
    throw Error(o.input, fmt::format("only {} distinct hand state{} for K = {} codes ({} layers x {}): need at least {}",
                                     distinct, distinct == 1 ? "" : "s", K, o.model.layers, o.model.codes, K));
  o.model.input_dim = static_cast<int>(x.cols());
  stdfs::path out(o.out);
  if (stdfs::exists(out / "model.json") && !o.force)
    throw Error(o.out, "already holds a quantizer (use --force to replace it)");
  fs::make_dirs(out);
  log::info("{} hand states ({} joints) from {} {}", x.rows(), x.cols(), hs.kind, o.input);

  // ---- train ------------------------------------------------------------------------
  quant::Normalizer norm = quant::Normalizer::fit(x);
  for (size_t j = 0; j < norm.constant.size(); ++j)
    if (norm.constant[j]) log::info("joint {} ({}) never moves: kept constant at {:.6g}", j, hs.joint_names[j], norm.mean[j]);
  Eigen::MatrixXd z = norm.apply(x);
  Rng rng(o.seed);
  quant::ResidualVQVAE model(o.model, rng);
  o.train.reseed_dead = !o.no_reseed;
  Progress prog("quantize", o.train.epochs, "epochs");
  auto stats = trainers::train_quantizer(model, z, o.train, rng, [&](int, double loss) {
    prog.set_status(fmt::format("loss {:.5f}", loss));
    prog.advance();
  });
  prog.finish();

  // ---- codes and decoded states ----------------------------------------------------------
  std::vector<int64_t> codes = model.encode_combined(quant::to_tensor(z));
  Eigen::MatrixXd codebook = norm.invert(quant::to_matrix(model.decode_all()));  // K x D raw
  const int64_t n = x.rows(), d = x.cols();
  std::vector<int64_t> usage(K, 0);
  Eigen::VectorXd se = Eigen::VectorXd::Zero(d);
  for (int64_t i = 0; i < n; ++i) {
    ++usage[codes[i]];
    se += (x.row(i) - codebook.row(codes[i])).array().square().matrix().transpose();
  }
  Eigen::VectorXd mse_joint = se / static_cast<double>(n);
  double mse = mse_joint.mean();
  int used = static_cast<int>(std::count_if(usage.begin(), usage.end(), [](int64_t u) { return u > 0; }));
  Rng krng(o.seed + 1);
  auto km = quant::kmeans(x, K, krng, o.kmeans_restarts, 100);

  // ---- write ---------------------------------------------------------------------------
  nn::save_safetensors(model, (out / "model.safetensors").string(), {{"format", "dq.quantizer"}});
  nlohmann::json input = {{"kind", hs.kind},   {"path", o.input},       {"sha256", hs.hash},   {"frames", n},
                          {"field", o.sel.field}, {"task", o.sel.task}, {"split", o.sel.split}, {"part", o.sel.part}};
  nlohmann::json training = {{"lr", o.train.lr},
                             {"batch", o.train.batch},
                             {"epochs", o.train.epochs},
                             {"seed", o.seed},
                             {"init", o.train.init},
                             {"warm_steps", o.train.warm_steps},
                             {"reseed_dead", o.train.reseed_dead},
                             {"optimizer", "adam"},
                             {"steps", stats.steps},
                             {"reseeded_codes", stats.reseeded},
                             {"combined_reseeds", stats.combined_reseeds},
                             {"repair_epochs", stats.repair_epochs},
                             {"best_epoch", stats.best_epoch},
                             {"eval_every", o.train.eval_every},
                             {"seconds", stats.seconds},
                             {"final_loss", stats.epoch_loss.empty() ? 0.0 : stats.epoch_loss.back()},
                             {"final_recon_loss", stats.epoch_recon.empty() ? 0.0 : stats.epoch_recon.back()}};
  nlohmann::json meta = {{"format", "dq.quantizer"},
                         {"version", 1},
                         {"config", model.config().to_json()},
                         {"normalization", norm.to_json()},
                         {"joint_names", hs.joint_names},
                         {"code_layout", "k = sum_l c_l * codes^(layers-1-l), layer 0 most significant"},
                         {"training", training},
                         {"input", input},
                         {"files", {{"weights", "model.safetensors"}, {"codebook", "codebook.npy"}, {"codes", "codes.npy"}}}};
  fs::atomic_write(out / "model.json", meta.dump(2) + "\n");

  std::vector<double> cbv(codebook.size());
  for (int k = 0; k < K; ++k)
    for (int64_t j = 0; j < d; ++j) cbv[k * d + j] = codebook(k, j);
  npy::save((out / "codebook.npy").string(), npy::from_doubles(cbv, {K, d}));
  nlohmann::json cbj = {{"format", "dq.codebook"}, {"joint_names", hs.joint_names}, {"num_states", K}, {"codes", nlohmann::json::array()}};
  for (int k = 0; k < K; ++k)
    cbj["codes"].push_back({{"code", k},
                            {"layer_codes", model.split(k)},
                            {"hand_state", row_vec(codebook, k)},
                            {"frames", usage[k]},
                            {"fraction", static_cast<double>(usage[k]) / n}});
  fs::atomic_write(out / "codebook.json", cbj.dump(2) + "\n");

  std::vector<int32_t> c32(codes.begin(), codes.end());
  npy::save((out / "codes.npy").string(), npy::from_int32(c32, {n}));
  if (!hs.episode_dirs.empty()) {
    nlohmann::json eps = nlohmann::json::array();
    for (size_t e = 0; e < hs.episode_dirs.size(); ++e)
      eps.push_back({{"episode", stdfs::path(hs.episode_dirs[e]).filename().string()},
                     {"start", hs.episode_start[e]},
                     {"end", hs.episode_start[e + 1]}});
    fs::atomic_write(out / "codes_episodes.json", eps.dump(2) + "\n");
  }

  double ratio = km.mse > 0 ? mse / km.mse : (mse == 0 ? 1.0 : INFINITY);
  nlohmann::json report = {
      {"frames", n},
      {"num_states", K},
      {"codes_used", used},
      {"usage", usage},
      {"recon_mse", mse},
      {"recon_mse_per_joint", std::vector<double>(mse_joint.data(), mse_joint.data() + d)},
      {"joint_names", hs.joint_names},
      {"kmeans_bound_mse", km.mse},
      {"kmeans_restarts", o.kmeans_restarts},
      {"recon_over_kmeans", std::isfinite(ratio) ? nlohmann::json(ratio) : nlohmann::json("inf")},
      {"train_seconds", stats.seconds},
      {"epoch_loss", stats.epoch_loss},
      {"epoch_recon_loss", stats.epoch_recon}};
  fs::atomic_write(out / "report.json", report.dump(2) + "\n");
  std::string txt = fmt::format(
      "dq quantize report\n"
      "input            {} ({}, {} frames, {} joints)\n"
      "model            {} layers x {} codes = K {} hand states, latent {}, hidden {} x {}, {}\n"
      "training         {} epochs (+{} repair, kept epoch {}), batch {}, Adam lr {}, beta {}, gamma {}, {:.1f} s ({} steps), {} dead codes re-seeded\n"
      "codes used       {} of {}\n"
      "recon MSE        {:.6g} (through the codes, raw units squared)\n"
      "k-means bound    {:.6g} (best of {} k-means++ runs, K = {})\n"
      "ratio            {:.3f}\n"
      "per joint MSE   ",
      o.input, hs.kind, n, d, o.model.layers, o.model.codes, K, o.model.latent_dim, o.model.depth, o.model.hidden,
      o.model.activation, o.train.epochs, stats.repair_epochs, stats.best_epoch, o.train.batch, o.train.lr, o.model.beta, o.model.gamma, stats.seconds,
      stats.steps, stats.reseeded, used, K, mse, km.mse, o.kmeans_restarts, K, ratio);
  for (int64_t j = 0; j < d; ++j) txt += fmt::format(" {}={:.4g}", hs.joint_names[j], mse_joint[j]);
  txt += "\nusage            ";
  for (int k = 0; k < K; ++k) txt += fmt::format(" {}", usage[k]);
  txt += "\n";
  fs::atomic_write(out / "report.txt", txt);

  trainers::LinePanel lp{"training loss (log scale)", "epoch", {{"total", stats.epoch_loss}, {"recon", stats.epoch_recon}, {"vq", stats.epoch_vq}}, true};
  std::vector<double> uv(usage.begin(), usage.end());
  std::vector<std::string> ul;
  for (int k = 0; k < K; ++k) ul.push_back(std::to_string(k));
  trainers::BarPanel bp{fmt::format("code usage ({} of {} codes used)", used, K), "code", uv, ul};
  trainers::save_panels((out / "report.png").string(), {lp}, {bp});

  write_provenance(out.string(), {{"hand_states", o.input, hs.hash, {{"kind", hs.kind}, {"frames", n}}}},
                   {{"stage", "quantize"}});
  log::info("{} of {} codes used; recon MSE {:.4g} vs k-means bound {:.4g} ({:.2f}x); wrote {}", used, K, mse, km.mse,
            ratio, o.out);
  if (used < K) log::warn("{} of {} codes are never used by the data", K - used, K);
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
