#include "trainers/quantize.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "core/rng.h"
#include "data_formats/npy.h"
#include "nn/checkpoint.h"
#include "quant/kmeans.h"
#include "trainers/plots.h"

namespace dq::trainers {

namespace stdfs = std::filesystem;

namespace {

std::vector<double> row_vec(const Eigen::MatrixXd& m, int64_t r) {
  std::vector<double> v(m.cols());
  for (int64_t j = 0; j < m.cols(); ++j) v[j] = m(r, j);
  return v;
}

// model.json: the model's configuration and normalisation, the joint names, how it was trained
// and on what.
void write_model_json(const stdfs::path& out, const QuantizeOptions& o, const quant::ResidualVQVAE& model,
                      const quant::Normalizer& norm, const HandStates& hs, const QuantizerTrainStats& stats, int64_t n) {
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
}

// codebook.npy (K x D raw hand states) and codebook.json (per code: its layer codes, its hand
// state and how many frames it encodes).
void write_codebook(const stdfs::path& out, const quant::ResidualVQVAE& model, const Eigen::MatrixXd& codebook,
                    const std::vector<int64_t>& usage, const HandStates& hs, int K, int64_t n, int64_t d) {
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
}

// codes.npy (each frame's code) and, for a dataset input, codes_episodes.json (each episode's rows).
void write_codes(const stdfs::path& out, const std::vector<int64_t>& codes, const HandStates& hs, int64_t n) {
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
}

// report.json and report.txt: codes used, reconstruction MSE (overall and per joint) against the
// k-means bound, the training's losses.
void write_report(const stdfs::path& out, const QuantizeOptions& o, const HandStates& hs, const QuantizerTrainStats& stats,
                  const std::vector<int64_t>& usage, int used, double mse, const Eigen::VectorXd& mse_joint,
                  const quant::KMeansResult& km, double ratio, int K, int64_t n, int64_t d) {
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
}

}  // namespace

QuantizeResult quantize_hand_states(QuantizeOptions o) {
  o.model.validate();
  const int K = o.model.num_states();
  // ---- input ------------------------------------------------------------------------
  HandStates hs = load_hand_states(o.input, o.sel);
  const Eigen::MatrixXd& x = hs.x;
  if (o.dim > 0 && x.cols() != o.dim)
    throw Error(o.input, fmt::format("hand states have {} columns, expected {}", x.cols(), o.dim));
  int64_t distinct = quant::count_distinct_rows(x, K);
  if (distinct < K)
    throw Error(o.input, fmt::format("only {} distinct hand state{} for K = {} codes ({} layers x {}): need at least {}",
                                     distinct, distinct == 1 ? "" : "s", K, o.model.layers, o.model.codes, K));
  o.model.input_dim = static_cast<int>(x.cols());
  stdfs::path out(o.out);
  if (stdfs::exists(out / "model.json") && !o.force)
    throw Error(o.out, "already holds a quantizer (replace it with force)");
  fs::make_dirs(out);
  log::info("{} hand states ({} joints) from {} {}", x.rows(), x.cols(), hs.kind, o.input);

  // ---- train ------------------------------------------------------------------------
  quant::Normalizer norm = quant::Normalizer::fit(x);
  for (size_t j = 0; j < norm.constant.size(); ++j)
    if (norm.constant[j]) log::info("joint {} ({}) never moves: kept constant at {:.6g}", j, hs.joint_names[j], norm.mean[j]);
  Eigen::MatrixXd z = norm.apply(x);
  Rng rng(o.seed);
  quant::ResidualVQVAE model(o.model, rng);
  Progress prog("quantize", o.train.epochs, "epochs");
  auto stats = train_quantizer(model, z, o.train, rng, [&](int, double loss) {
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
  write_model_json(out, o, model, norm, hs, stats, n);
  write_codebook(out, model, codebook, usage, hs, K, n, d);
  write_codes(out, codes, hs, n);
  double ratio = km.mse > 0 ? mse / km.mse : (mse == 0 ? 1.0 : INFINITY);
  write_report(out, o, hs, stats, usage, used, mse, mse_joint, km, ratio, K, n, d);

  LinePanel lp{"training loss (log scale)", "epoch", {{"total", stats.epoch_loss}, {"recon", stats.epoch_recon}, {"vq", stats.epoch_vq}}, true};
  std::vector<double> uv(usage.begin(), usage.end());
  std::vector<std::string> ul;
  for (int k = 0; k < K; ++k) ul.push_back(std::to_string(k));
  BarPanel bp{fmt::format("code usage ({} of {} codes used)", used, K), "code", uv, ul};
  save_panels((out / "report.png").string(), {lp}, {bp});

  write_provenance(out.string(), {{"hand_states", o.input, hs.hash, {{"kind", hs.kind}, {"frames", n}}}},
                   {{"stage", "quantize"}});
  return {K, used, mse, km.mse, ratio};
}


}  // namespace dq::trainers
