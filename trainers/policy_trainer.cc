#include "trainers/policy_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <optional>

#include <fmt/format.h>

#include "autograd/profile.h"
#include "core/config.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "core/rng.h"
#include "core/run_seal.h"
#include "data_formats/safetensors.h"
#include "nn/checkpoint.h"
#include "optim/optim.h"
#include "policy/policy.h"
#include "policy/run_manifest.h"
#include "quant/reindex.h"
#include "trainers/data_parallel.h"
#include "trainers/plots.h"
#include "trainers/policy_data.h"
#include "trainers/train_config.h"

namespace dq::trainers {

namespace stdfs = std::filesystem;
using nlohmann::json;

namespace {

// Random streams: one generator per (purpose, epoch, step or sample), so the draws do not
// depend on how far a previous process got (resume) or on thread scheduling.
Rng stream(uint64_t seed, uint64_t purpose, uint64_t a, uint64_t b = 0) {
  Rng r(seed * 0x9E3779B97F4A7C15ULL + purpose, a * 0x100000001B3ULL + b);
  return r;
}
enum : uint64_t { kShuffle = 1, kAugment = 2, kStep = 3, kVal = 4, kSplit = 5, kInit = 6 };

perception::CloudConfig cloud_config(const DataSection& d) {
  perception::CloudConfig cc;
  cc.voxel_size = d.voxel_size;
  cc.workspace.min = {d.workspace_min[0], d.workspace_min[1], d.workspace_min[2]};
  cc.workspace.max = {d.workspace_max[0], d.workspace_max[1], d.workspace_max[2]};
  cc.backproject.min_depth_m = d.min_depth_m;
  cc.backproject.max_depth_m = d.max_depth_m;
  cc.backproject.stride = d.stride;
  if (!(cc.voxel_size > 0)) throw UsageError("data.voxel_size must be positive");
  return cc;
}

AugmentConfig augment_config(const AugmentSection& s) {
  AugmentConfig a;
  a.enabled = s.enabled;
  a.translation = s.translation;
  a.rotation_deg = s.rotation_deg;
  a.jitter_prob = s.jitter_prob;
  std::copy(s.jitter.begin(), s.jitter.end(), a.jitter.begin());
  std::copy(s.translation_axes.begin(), s.translation_axes.end(), a.translation_axes.begin());
  std::copy(s.rotation_axes.begin(), s.rotation_axes.end(), a.rotation_axes.begin());
  return a;
}

// Builds the network batch for samples idx[b..e): augmented with per-sample streams, and with
// one seed per sample (stream `purpose`) for the network's own randomness.
policy::Batch make_batch(const PolicyDataset& data, const std::vector<size_t>& idx, size_t b, size_t e,
                         const Normalization& norm, HandScheme scheme, float voxel, const AugmentConfig* aug, uint64_t seed,
                         uint64_t purpose, uint64_t epoch, int* out_of_range) {
  const int64_t B = static_cast<int64_t>(e - b);
  std::vector<EncodedSample> enc(static_cast<size_t>(B));
  std::vector<char> oor(static_cast<size_t>(B), 0);
  parallel_for(B, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t k = lo; k < hi; ++k) {
      Sample s = data.sample(idx[b + k]);
      if (aug) {
        Rng r = stream(seed, kAugment, epoch, idx[b + k]);
        augment(s, *aug, r);
      }
      bool o = false;
      enc[k] = encode(s, norm, scheme, voxel, &o);
      oor[k] = o;
    }
  });
  policy::Batch batch;
  const int64_t H = enc[0].action.rows();
  std::vector<float> arm, hand;
  std::vector<int64_t> cls;
  const int hand_dim = policy::hand_target_dim(scheme, norm.hand_dim());
  constexpr int A = policy::kArmDim;
  for (int64_t k = 0; k < B; ++k) {
    policy::Cloud c;
    c.coords = enc[k].coords;
    c.feats.assign(enc[k].feats.data(), enc[k].feats.data() + enc[k].feats.size());
    batch.clouds.push_back(std::move(c));
    batch.seeds.push_back(stream(seed, purpose, epoch, idx[b + k]).next_u64());
    for (int64_t h = 0; h < H; ++h) {
      for (int d = 0; d < A; ++d) arm.push_back(enc[k].action(h, d));
      for (int d = 0; d < hand_dim; ++d) hand.push_back(enc[k].action(h, A + d));
      if (scheme == HandScheme::kClassify) cls.push_back(enc[k].hand_class[h]);
    }
    if (out_of_range) *out_of_range += oor[k];
  }
  batch.arm = Tensor::from(Shape{B, H, A}, arm);
  if (hand_dim) batch.hand = Tensor::from(Shape{B, H, hand_dim}, hand);
  if (scheme == HandScheme::kClassify) batch.hand_class = IndexTensor::from(Shape{B, H}, cls);
  return batch;
}

// One step's input, built ahead of the step (train_policy's data thread).
struct PreparedBatch {
  policy::Batch batch;
  bool real = true;      // this rank holds real samples (not the zero-weight stand-in)
  double weight = 1.0;   // this rank's share of the global batch's mean loss
  size_t global = 0;     // samples in the global batch
  int out_of_range = 0;  // samples with actions outside the normalisation range
};

// Optimiser + EMA state as safetensors.
void save_state(const std::string& path, const optim::Adam& opt, const std::vector<Tensor>* ema, const json& meta) {
  safetensors::File f;
  for (const auto& [name, t] : opt.state()) {
    std::vector<int64_t> shape = t.shape().vec();
    f.tensors["opt." + name] = safetensors::from_floats(t.data(), shape);
  }
  if (ema)
    for (size_t i = 0; i < ema->size(); ++i) {
      const Tensor& t = (*ema)[i];
      std::vector<int64_t> shape = t.shape().vec();
      f.tensors[fmt::format("ema.{}", i)] = safetensors::from_floats(t.data(), shape);
    }
  f.metadata["dq_train_state"] = meta.dump();
  safetensors::save(path, f);
}


// ---- the parts of train_policy -----------------------------------------------------------

// Where the run goes and how it is configured: a new run's resolved config, or a resumed run's
// saved one (its data, quantizer, scheme and split are the run's; only train.epochs may change).
struct RunStart {
  TrainOptions opt;
  json cfg;
  stdfs::path run;
  std::string resume_ckpt;  // the latest checkpoint folder when resuming, else empty
};

RunStart start_run(const TrainOptions& opt_in) {
  RunStart rs;
  TrainOptions& opt = rs.opt;
  opt = opt_in;
  json& cfg = rs.cfg;
  stdfs::path& run = rs.run;
  run = opt.out;
  if (!opt.resume.empty()) {
    run = opt.resume;
    stdfs::path tc = run / "train_config.json";
    if (!stdfs::exists(tc)) throw Error(tc.string(), "not a dq train run (no train_config.json)");
    json saved = json::parse(fs::read_file(tc));
    cfg = saved.at("config");
    opt.data = saved.at("data").get<std::string>();
    opt.quant = saved.value("quant", "");
    opt.hand = saved.at("hand").get<std::string>();
    opt.split = saved.value("split", "");
    opt.task = saved.value("task", "");
    // The only thing a resume may change is the number of epochs.
    for (const auto& o : opt_in.overrides)
      if (o.rfind("train.epochs=", 0) == 0) config::apply_overrides(cfg, {o});
      else throw UsageError("resuming continues a run as configured; only train.epochs may change");
    // Latest checkpoint.
    std::string best;
    if (stdfs::is_directory(run / "checkpoints"))
      for (const auto& e : stdfs::directory_iterator(run / "checkpoints"))
        if (e.is_directory() && stdfs::exists(e.path() / "state.safetensors")) best = std::max(best, e.path().string());
    if (best.empty()) throw Error((run / "checkpoints").string(), "no checkpoint to resume from");
    rs.resume_ckpt = best;
  } else {
    if (opt.out.empty()) throw UsageError("the run folder (out) is required");
    if (stdfs::exists(run) && !stdfs::is_empty(run))
      throw Error(run.string(), "run folder exists and is not empty (resume it to continue, or choose another)");
    cfg = resolve_train_config(opt);
  }
  return rs;
}

// The SHA-256 of the quantizer's reindex.json (code schemes need a re-indexed quantizer).
std::string quantizer_hash(const TrainOptions& opt, HandScheme scheme) {
  if (uses_codes(scheme) && opt.quant.empty())
    throw UsageError(std::string("hand scheme ") + opt.hand + " needs the quantizer folder (dq quantize, re-indexed by dq reindex)");
  if (opt.quant.empty()) return "";
  stdfs::path rj = stdfs::path(opt.quant) / "reindex.json";
  if (!stdfs::exists(rj)) throw Error(rj.string(), "missing: run 'dq reindex' on this quantizer first");
  quant::HandCodebook::load(opt.quant);  // validates
  return sha256_file(rj.string());
}

// Training and validation episodes: the named split's parts, else a seeded shuffle with
// data.val_fraction held out (at least one episode trains); a resumed run keeps its own.
std::pair<std::vector<std::string>, std::vector<std::string>> split_episodes(const episode::Dataset& ds, const RunStart& rs,
                                                                             uint64_t seed) {
  const TrainOptions& opt = rs.opt;
  const json& cfg = rs.cfg;
  if (!rs.resume_ckpt.empty()) {
    json saved = json::parse(fs::read_file(rs.run / "train_config.json"));
    return {saved.at("train_episodes").get<std::vector<std::string>>(), saved.at("val_episodes").get<std::vector<std::string>>()};
  }
  std::vector<std::string> train_eps, val_eps;
  if (!opt.split.empty()) {
    train_eps = ds.split(opt.split, "train");
    val_eps = ds.split(opt.split, "val");
  } else {
    std::vector<std::string> all;
    for (const auto& e : ds.episodes()) all.push_back(e.name);
    Rng r = stream(seed, kSplit, 0);
    for (size_t i = all.size(); i > 1; --i) std::swap(all[i - 1], all[r.below(i)]);
    size_t n_val = static_cast<size_t>(std::lround(parse_train_config(cfg).data.val_fraction * all.size()));
    if (n_val >= all.size()) n_val = all.size() - 1;
    val_eps.assign(all.begin(), all.begin() + n_val);
    train_eps.assign(all.begin() + n_val, all.end());
    std::sort(train_eps.begin(), train_eps.end());
    std::sort(val_eps.begin(), val_eps.end());
  }
  return {train_eps, val_eps};
}

// Model, optimiser and EMA state from a checkpoint folder (policy + state.safetensors).
void restore_checkpoint(const std::string& resume_ckpt, policy::Policy& model, const std::vector<ag::Var>& params, optim::AdamW& adam,
                        optim::Ema* ema, int* start_epoch, int64_t* step, json* history) {
    nn::load_safetensors(model, (stdfs::path(resume_ckpt) / "policy.safetensors").string());
    auto st = safetensors::load((stdfs::path(resume_ckpt) / "state.safetensors").string());
    json meta = json::parse(st.metadata.at("dq_train_state"));
    *start_epoch = meta.at("epoch").get<int>() + 1;
    *step = meta.at("step").get<int64_t>();
    *history = meta.at("history");
    std::map<std::string, Tensor> os;
    for (const auto& [name, e] : st.tensors)
      if (name.rfind("opt.", 0) == 0) os[name.substr(4)] = Tensor::from(Shape(e.shape), safetensors::to_floats(e, name));
    adam.load_state(os, *step);
    if (ema) {
      std::vector<Tensor> shadow;
      for (size_t i = 0; i < params.size(); ++i) {
        const auto& e = st.tensors.at(fmt::format("ema.{}", i));
        shadow.push_back(Tensor::from(Shape(e.shape), safetensors::to_floats(e, "ema")));
      }
      ema->load_state(shadow, meta.at("ema_updates").get<int64_t>());
    }
}

// run.json (policy/run_manifest.h) as this run writes it: the contract deploy reads (policy/codec.h's
// normalisation, the cloud, the cameras, the quantizer), the deploy defaults, and the weights named
// `weights` with their hash (sealed; before the first weights exist, unsealed: deploy refuses it).
void write_run_json(const stdfs::path& dir, policy::RunManifest m, const std::string& weights, const std::string& weights_sha,
                    const std::string& quant_copy) {
  m.weights = weights;
  if (!m.quant.empty()) m.quant_copy = quant_copy;
  if (weights_sha.empty()) {
    fs::atomic_write(dir / "run.json", policy::to_json(m).dump(2) + "\n");
    return;
  }
  m.weights_sha256 = weights_sha;
  policy::write_run_manifest(dir.string(), std::move(m));
}

// Writes the deploy weights (the EMA when on; training continues from the raw weights) to
// dir/<name>.safetensors and a run.json in dir that names them with their hash.
void save_deploy(const stdfs::path& dir, const std::string& name, const std::string& quant_copy, policy::Policy& model,
                 std::vector<ag::Var>& params, const optim::Ema* ema, const policy::RunManifest& manifest) {
  const stdfs::path path = dir / (name + ".safetensors");
  if (ema) {
    std::vector<Tensor> raw;
    for (auto& p : params) raw.push_back(p.value().clone());
    ema->copy_to(params);
    model.save(path.string());
    for (size_t i = 0; i < params.size(); ++i)
      std::copy(raw[i].data(), raw[i].data() + raw[i].numel(), params[i].mutable_value().data());
  } else {
    model.save(path.string());
  }
  write_run_json(dir, manifest, name + ".safetensors", sha256_file(path.string()), quant_copy);
}

// A checkpoint (weights, optimiser + EMA state, history) that --resume continues from and that
// deploys on its own (dq deploy / dq eval --ckpt RUN/checkpoints/epoch_N, for learning curves);
// the run folder's own weights become the latest.
void save_checkpoint(const stdfs::path& run, int epoch, int64_t step, const json& history, policy::Policy& model,
                     std::vector<ag::Var>& params, const optim::AdamW& adam, const optim::Ema* ema,
                     const policy::RunManifest& manifest) {
  stdfs::path ck = run / "checkpoints" / fmt::format("epoch_{:04d}", epoch);
  fs::make_dirs(ck);
  model.save((ck / "policy.safetensors").string());
  json meta = {{"epoch", epoch}, {"step", step}, {"history", history}, {"ema_updates", ema ? ema->updates() : 0}};
  save_state((ck / "state.safetensors").string(), adam, ema ? &ema->shadow() : nullptr, meta);
  save_deploy(ck, "deploy", "../../quant", model, params, ema, manifest);
  save_deploy(run, "policy", "quant", model, params, ema, manifest);
}

// Data parallelism across processes (trainers/data_parallel.h): each rank's share of a batch,
// the gradient sum, and the check that the ranks' weights agree.
class DataParallel {
 public:
  DataParallel(const Comm& comm, const std::vector<ag::Var>& params) : comm_(comm), params_(params) {}

  // This rank's share of global batch positions [b, e) of `order`: positions b + rank,
  // b + rank + nproc, ... An empty share becomes one sample at zero weight (returns false), so
  // every rank takes part in the same collective calls.
  bool share(const std::vector<size_t>& order, size_t b, size_t e, std::vector<size_t>& mine) const {
    mine.clear();
    for (size_t k = b + static_cast<size_t>(comm_.rank()); k < e; k += static_cast<size_t>(comm_.size())) mine.push_back(order[k]);
    if (!mine.empty()) return true;
    mine.push_back(order[b]);
    return false;
  }

  // Parameter gradients summed over the ranks (one buffer, one MPI_Allreduce per step).
  void sum_gradients() {
    if (!comm_.distributed()) return;
    int64_t total = 0;
    for (auto& p : params_) total += p.numel();
    flat_.assign(static_cast<size_t>(total), 0.0f);
    int64_t off = 0;
    for (auto& p : params_) {
      if (p.has_grad()) std::copy(p.grad().data(), p.grad().data() + p.numel(), flat_.data() + off);
      off += p.numel();
    }
    comm_.sum(flat_.data(), total);
    off = 0;
    for (auto p : params_) {
      if (!p.has_grad()) p.mutable_grad() = Tensor::zeros(p.shape());
      std::copy(flat_.data() + off, flat_.data() + off + p.numel(), p.mutable_grad().data());
      off += p.numel();
    }
  }

  // The ranks must hold identical weights (same start, same summed gradients, same step);
  // checked before every checkpoint so a divergence is never written silently.
  void check_ranks_agree(const stdfs::path& run, int epoch) const {
    if (!comm_.distributed()) return;
    uint32_t crc = 0;
    for (auto& p : params_) crc = crc32(p.value().data(), static_cast<size_t>(p.numel()) * sizeof(float), crc);
    const int nproc = comm_.size();
    double v = static_cast<double>(crc & 0xFFFFFFu), buf[2] = {v, v * v};
    comm_.sum(buf, 2);
    if (buf[0] != nproc * v || buf[1] != nproc * v * v)
      throw Error(run.string(), fmt::format("rank {}: weights differ between processes after epoch {}", comm_.rank(), epoch));
  }

 private:
  const Comm& comm_;
  const std::vector<ag::Var>& params_;
  std::vector<float> flat_;
};

// loss.csv, timing.csv and loss.png from the epoch history (rewritten every epoch).
void write_curves(const stdfs::path& run, const json& history) {
  std::string csv = "epoch,step,lr,loss,arm,hand,val\n";
  Series tr{"train", {}}, va{"val", {}};
  for (const auto& h : history) {
    std::string v = h.contains("val") && h["val"].is_number() ? fmt::format("{:.6g}", h["val"].get<double>()) : "";
    csv += fmt::format("{},{},{:.6g},{:.6g},{:.6g},{:.6g},{}\n", h["epoch"].get<int>(), h["step"].get<int64_t>(),
                       h["lr"].get<double>(), h["loss"].get<double>(), h["arm"].get<double>(), h["hand"].get<double>(), v);
    tr.y.push_back(h["loss"].get<double>());
    if (!v.empty()) va.y.push_back(h["val"].get<double>());
  }
  std::vector<Series> series = {tr};
  if (!va.y.empty() && va.y.size() == tr.y.size()) series.push_back(va);
  std::string timing = "epoch,step,seconds\n";
  for (const auto& h : history)
    timing += fmt::format("{},{},{:.1f}\n", h["epoch"].get<int>(), h["step"].get<int64_t>(), h.value("seconds", 0.0));
  fs::atomic_write(run / "timing.csv", timing, false);
  fs::atomic_write(run / "loss.csv", csv, false);
  save_panels((run / "loss.png").string(), {LinePanel{"policy training loss", "epoch", series, true}}, {});
}

// ---- run folder at the start ----------------------------------------------------------------

// A new run's train_config.json (the resolved config and what it was trained on) and provenance.
void write_new_run(const stdfs::path& run, const json& cfg, const TrainOptions& opt, const std::vector<std::string>& train_eps,
                   const std::vector<std::string>& val_eps, const episode::Dataset& ds, const std::string& quant_hash,
                   size_t samples, int processes) {
  json saved = {{"config", cfg},      {"data", opt.data}, {"quant", opt.quant},           {"hand", opt.hand},
                {"split", opt.split}, {"task", opt.task}, {"train_episodes", train_eps}, {"val_episodes", val_eps}};
  fs::atomic_write(run / "train_config.json", saved.dump(2) + "\n");
  std::vector<InputRecord> inputs = {{"dataset", opt.data, ds.fingerprint()}};
  if (!opt.quant.empty()) inputs.push_back({"quantizer", opt.quant, quant_hash});
  write_provenance(run.string(), inputs, {{"training_samples", samples}, {"processes", processes}});
}

// The cameras of the training data (those of its first episode that is trained on), recorded in
// run.json so deployment renders at the training resolution.
std::vector<episode::CameraInfo> training_cameras(const episode::Dataset& ds, const std::vector<std::string>& train_eps,
                                                  bool successful_only) {
  for (const auto& name : train_eps) {
    auto ep = episode::Episode::open(ds.dir() / name);
    if (ep.annotations().outcome != "success" && successful_only) continue;
    return ep.meta().cameras;
  }
  return {};
}

// ---- one step, validation ----------------------------------------------------------------------

// Summed over the ranks: the global batch's loss terms (each rank's share weighted), sites
// dropped by the token cap, samples with actions outside the normalisation range.
struct StepTerms {
  double loss = 0, arm = 0, hand = 0, dropped_sites = 0, out_of_range = 0;
};

// Forward + backward of this rank's part of the global batch (weight: its share of the batch's
// mean loss; BatchNorm statistics summed over the ranks when distributed), gradients summed
// over the ranks, clipped, one AdamW step and the EMA update.
StepTerms distributed_step(policy::Policy& model, const policy::Batch& batch, double weight, bool real, int oor,
                           const Comm& comm, DataParallel& dp, optim::AdamW& adam, double lr, double clip,
                           const std::vector<ag::Var>& params, optim::Ema* ema) {
  adam.set_lr(lr);
  {
    ag::ProfileStage st("zero_grad");
    adam.zero_grad();
  }
  Rng unused(0);
  policy::LossTerms l;
  {
    std::unique_ptr<policy::BatchNormSync> sync;
    if (comm.distributed())
      sync = std::make_unique<policy::BatchNormSync>([&](double* d, int64_t n) { comm.sum(d, n); }, real);
    {
      ag::ProfileStage st("forward");
      l = model.compute_loss(batch, unused);
    }
    ag::ProfileStage st("backward");
    (weight == 1.0 ? l.total : ag::mul_scalar(l.total, weight)).backward();
  }
  {
    ag::ProfileStage st("allreduce");
    dp.sum_gradients();
  }
  double terms[5] = {l.total.item() * weight, l.arm * weight, l.hand * weight,
                     real ? static_cast<double>(l.dropped_sites) : 0.0, real ? static_cast<double>(oor) : 0.0};
  comm.sum(terms, 5);
  ag::ProfileStage st("optimiser");
  if (clip > 0) optim::clip_grad_norm(params, clip);
  adam.step();
  if (ema) ema->update();
  return {terms[0], terms[1], terms[2], terms[3], terms[4]};
}

// Mean validation loss over every rank's share (every nproc-th sample; eval mode, no collective
// inside the model); NaN without validation data.
double validation_loss(policy::Policy& model, const PolicyDataset* val, const Normalization& norm, HandScheme scheme,
                       double voxel_size, int64_t batch_size, uint64_t seed, const Comm& comm) {
  if (!val) return std::nan("");
  model.eval();
  ag::NoGrad ng;
  std::vector<size_t> idx;
  for (size_t i = static_cast<size_t>(comm.rank()); i < val->size(); i += static_cast<size_t>(comm.size())) idx.push_back(i);
  double acc[2] = {0, 0};  // loss sum, samples
  Rng unused(0);
  for (size_t b = 0; b < idx.size(); b += static_cast<size_t>(batch_size)) {
    size_t e = std::min(idx.size(), b + static_cast<size_t>(batch_size));
    auto batch = make_batch(*val, idx, b, e, norm, scheme, voxel_size, nullptr, seed, kVal, 0, nullptr);
    auto l = model.compute_loss(batch, unused);
    acc[0] += l.total.item() * static_cast<double>(e - b);
    acc[1] += static_cast<double>(e - b);
  }
  comm.sum(acc, 2);
  model.train();
  return acc[0] / acc[1];
}

// ---- train_policy's parts -----------------------------------------------------------------------

// The run's data pipeline: the dataset and task, clouds, horizon, hand scheme and action source.
PolicyDataConfig policy_data_config(const TrainOptions& opt, const TrainConfig& tc, HandScheme scheme) {
  PolicyDataConfig dc;
  dc.dataset = opt.data;
  dc.task = opt.task;
  dc.cloud = cloud_config(tc.data);
  dc.horizon = tc.data.horizon;
  dc.hand = scheme;
  dc.action_source = tc.data.action_source;
  dc.successful_only = tc.data.successful_only;
  return dc;
}

// The samples of the named episodes.
PolicyDataset open_part(const PolicyDataConfig& dc, const std::vector<std::string>& names) {
  PolicyDataConfig c = dc;
  c.episodes = names;
  return PolicyDataset::open(c);
}

// The validation samples; none (the writer warns) when the validation episodes have none.
std::unique_ptr<PolicyDataset> open_validation(const PolicyDataConfig& dc, const std::vector<std::string>& val_eps,
                                               bool writer) {
  std::unique_ptr<PolicyDataset> val;
  if (!val_eps.empty()) {
    try {
      val = std::make_unique<PolicyDataset>(open_part(dc, val_eps));
    } catch (const Error& e) {
      if (writer) log::warn("no validation samples ({}); training without a validation loss", e.what());
    }
  }
  return val;
}

// The actions' normalisation (with the augmentation's margin); for code schemes, the
// quantizer's number of codes.
Normalization training_normalization(const PolicyDataset& train, const AugmentConfig& aug, const TrainConfig& tc,
                                     HandScheme scheme, const TrainOptions& opt) {
  Normalization norm = train.compute_normalization(aug.enabled ? tc.augment.norm_margin : 0.0);
  if (uses_codes(scheme)) {
    int k = quant::HandCodebook::load(opt.quant).num_states();
    if (norm.num_codes > k) throw Error(opt.data, fmt::format("hand labels use {} codes, the quantizer has {}", norm.num_codes, k));
    norm.num_codes = k;
  }
  return norm;
}

// The run's manifest without its weights (policy/run_manifest.h; each save adds them): the
// contract deploy reads and the deploy defaults.
policy::RunManifest run_manifest_of(const TrainOptions& opt, const TrainConfig& tc, const PolicyDataConfig& dc,
                                    HandScheme scheme, const Normalization& norm, const episode::Dataset& ds,
                                    const std::vector<std::string>& train_eps, const std::string& quant_hash) {
  policy::RunManifest m;
  m.hand = scheme;
  m.normalization = norm;
  m.cloud = dc.cloud;
  m.cameras = training_cameras(ds, train_eps, dc.successful_only);
  m.horizon = dc.horizon;
  m.action_source = policy::parse_action_target(dc.action_source, "data.action_source");
  m.quant = opt.quant.empty() ? "" : stdfs::absolute(opt.quant).lexically_normal().string();
  m.quant_reindex_sha256 = quant_hash;
  m.task = opt.task;
  m.deploy = tc.deploy;
  return m;
}

// Warns when held-out actions fall outside the normalisation (training) range.
void warn_validation_out_of_range(const PolicyDataset& val, const Normalization& norm, HandScheme scheme,
                                  const PolicyDataConfig& dc) {
  int oor = 0;
  for (size_t i = 0; i < val.size(); ++i) {
    bool o = false;
    encode(val.sample(i), norm, scheme, dc.cloud.voxel_size, &o);
    oor += o;
  }
  if (oor) log::warn("{} of {} validation samples have actions outside the normalisation range", oor, val.size());
}

// What an epoch's steps use (train_policy's model, optimiser, data and schedule), and what they
// count across epochs.
struct StepLoop {
  const TrainOptions& opt;
  const Comm& comm;
  DataParallel& dp;
  const bool writer;
  policy::Policy& model;
  const std::vector<ag::Var>& params;
  optim::AdamW& adam;
  optim::Ema* ema;
  const PolicyDataset& train;
  const Normalization& norm;
  const HandScheme scheme;
  const PolicyDataConfig& dc;
  const AugmentConfig& aug;
  const uint64_t seed;
  const int epochs;
  const int64_t batch_size, steps_per_epoch;
  const optim::LrSchedule& sched;
  const double clip;
  const stdfs::path& run;
  Progress& prog;
  bool batch_hook;  // opt.on_batch still wants batches
  bool warned_tokens = false, warned_range = false;
  int64_t samples_seen = 0, profiled_steps = 0;
};

// An epoch's loss terms summed over its global batches, each weighted by its size.
struct EpochSums {
  double loss = 0, arm = 0, hand = 0;
};

// One epoch's steps (`step` counts on): the samples shuffled, each step's batch built one step
// ahead on the data thread, one distributed step per batch.
EpochSums train_epoch(StepLoop& L, int epoch, int64_t& step) {
  std::vector<size_t> order(L.train.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  Rng sh = stream(L.seed, kShuffle, static_cast<uint64_t>(epoch));
  for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[sh.below(i)]);
  double loss_sum = 0, arm_sum = 0, hand_sum = 0;
  // Step s's batch (this rank's share, read, augmented and encoded). Every draw comes from
  // per-sample streams, so the batch is the same whichever thread builds it.
  auto prepare = [&, epoch](int64_t s) {
    PreparedBatch pb;
    const size_t b = static_cast<size_t>(s * L.batch_size), e = std::min(order.size(), b + static_cast<size_t>(L.batch_size));
    std::vector<size_t> mine;
    pb.real = L.dp.share(order, b, e, mine);
    // This rank's samples count for their share of the global batch's mean loss.
    pb.weight = pb.real ? static_cast<double>(mine.size()) / static_cast<double>(e - b) : 0.0;
    pb.global = e - b;
    pb.batch = make_batch(L.train, mine, 0, mine.size(), L.norm, L.scheme, L.dc.cloud.voxel_size, L.aug.enabled ? &L.aug : nullptr,
                          L.seed, kStep, static_cast<uint64_t>(epoch), &pb.out_of_range);
    return pb;
  };
  // The data path runs one step ahead on its own thread (serially, leaving the thread pool to
  // the step): batch s + 1 is built while step s computes.
  std::future<PreparedBatch> next;
  for (int64_t s = 0; s < L.steps_per_epoch; ++s, ++step) {
    PreparedBatch cur;
    {
      // With the data thread ahead this is only the wait for it (all of the batch on step 0).
      ag::ProfileStage st(s == 0 ? "data (first batch of the epoch)" : "data (waiting for the data thread)");
      cur = s == 0 ? prepare(0) : next.get();
    }
    if (s + 1 < L.steps_per_epoch)
      next = std::async(std::launch::async, [&prepare, s] {
        SerialScope serial;
        return prepare(s + 1);
      });
    if (L.writer && L.batch_hook) {
      ag::ProfileStage st("cloud dump (--dump-clouds)");
      L.batch_hook = L.opt.on_batch(cur.batch, epoch);
    }
    const StepTerms t = distributed_step(L.model, cur.batch, cur.weight, cur.real, cur.out_of_range, L.comm, L.dp, L.adam,
                                         L.sched.at(step), L.clip, L.params, L.ema);
    if (L.writer && t.out_of_range > 0 && !L.warned_range) {
      log::warn("training actions fall outside the normalisation range (augmentation beyond norm_margin?)");
      L.warned_range = true;
    }
    if (L.writer && t.dropped_sites > 0 && !L.warned_tokens) {
      log::warn("clouds exceed the token cap: {} coarsest sites dropped in one batch (coarser voxels or a bigger cap?)",
                t.dropped_sites);
      L.warned_tokens = true;
    }
    const double lv = t.loss;
    if (!std::isfinite(lv)) throw Error(L.run.string(), fmt::format("loss is not finite at epoch {} step {}", epoch, step));
    loss_sum += lv * static_cast<double>(cur.global);
    arm_sum += t.arm * static_cast<double>(cur.global);
    hand_sum += t.hand * static_cast<double>(cur.global);
    L.samples_seen += static_cast<int64_t>(cur.global);
    ++L.profiled_steps;
    L.prog.set_status(fmt::format("epoch {}/{} loss {:.4f}", epoch + 1, L.epochs, lv));
    L.prog.advance();
  }
  return {loss_sum, arm_sum, hand_sum};
}

// The epoch's row of the history: the losses per sample, the learning rate, the validation loss
// (when computed), and the wall-clock seconds of training so far, summed over resumed processes
// (timing.csv; kept out of loss.csv, which a resumed run reproduces byte for byte).
json epoch_row(int epoch, int64_t step, double lr, const EpochSums& sums, double n, const std::optional<double>& val,
               const json& history, std::chrono::steady_clock::time_point& epoch_start) {
  json row = {{"epoch", epoch}, {"step", step}, {"lr", lr}, {"loss", sums.loss / n},
              {"arm", sums.arm / n}, {"hand", sums.hand / n}};
  if (val) row["val"] = *val;
  const double before = history.empty() ? 0.0 : history.back().value("seconds", 0.0);
  const auto now = std::chrono::steady_clock::now();
  row["seconds"] = before + std::chrono::duration<double>(now - epoch_start).count();
  epoch_start = now;
  return row;
}

// profile.md: the profiled steps' stages, with the wall time and throughput.
void write_profile(const stdfs::path& run, const ag::Profile& profile, int64_t profiled_steps, int64_t batch_size,
                   double secs, double samples_per_second, int nproc) {
  const std::string md = fmt::format(
      "# dq train --profile\n\n{} steps of {} samples in {:.1f} s ({:.1f} samples/s, {} threads{}), validation and "
      "checkpoints included in the wall time, not in the stages.\n\n{}",
      profiled_steps, batch_size, secs, samples_per_second, num_threads(),
      nproc > 1 ? fmt::format(", rank 0 of {}", nproc) : "", profile.markdown(profiled_steps));
  fs::atomic_write(run / "profile.md", md);
  log::info("profile: {}", (run / "profile.md").string());
}

}  // namespace

json resolve_train_config(const TrainOptions& opt) {
  std::string where = opt.config;
  json c;
  if (opt.config == "small" || opt.config == "default" || opt.config == "sim") {
    c = config::parse_yaml(builtin_config(opt.config), "config " + opt.config);
    where = "built-in config " + opt.config;
  } else {
    if (!stdfs::exists(opt.config)) throw Error(opt.config, "config file not found (or use small / default)");
    c = config::load_yaml(opt.config);
  }
  json schema = config::parse_yaml(builtin_config("small"), "schema");
  schema["policy"] = json::object();  // free-form: validated by PolicyConfig::from_json
  config::check_keys(c, schema, where);
  // A file may leave sections out; they come from the preset it names.
  json base = schema;
  base.merge_patch(c);
  // policy.* keys are validated by PolicyConfig::from_json (they may be absent from the file).
  std::vector<std::string> strict, loose;
  for (const auto& o : opt.overrides) (o.rfind("policy.", 0) == 0 ? loose : strict).push_back(o);
  config::apply_overrides(base, strict, true);
  config::apply_overrides(base, loose, false);
  config::check_keys(base, schema, "--set");
  parse_train_config(base, where);  // types and values
  return base;
}

policy::PolicyConfig policy_config(const TrainConfig& tc, HandScheme scheme) {
  policy::PolicyConfig pc = policy::PolicyConfig::by_name(tc.preset);
  json pj = json::parse(pc.to_json());
  pj.merge_patch(tc.policy);
  pc = policy::PolicyConfig::from_json(pj.dump());
  pc.hand = scheme;
  pc.horizon = tc.data.horizon;
  return pc;
}

TrainSummary train_policy(const TrainOptions& opt_in) {
  // Data parallelism (trainers/data_parallel.h): rank 0 writes and logs, every rank computes.
  const Comm& comm = Comm::world();
  const int rank = comm.rank(), nproc = comm.size();
  const bool writer = rank == 0;
  if (!writer) log::set_level(log::Level::kQuiet);
  const RunStart rs = start_run(opt_in);
  const TrainOptions& opt = rs.opt;
  const json& cfg = rs.cfg;
  const stdfs::path& run = rs.run;
  const std::string& resume_ckpt = rs.resume_ckpt;
  const HandScheme scheme = policy::parse_hand_scheme(opt.hand);
  const std::string quant_hash = quantizer_hash(opt, scheme);

  // ---- data ----
  const TrainConfig tc = parse_train_config(cfg);
  const uint64_t seed = tc.train.seed;
  const PolicyDataConfig dc = policy_data_config(opt, tc, scheme);
  auto ds = episode::Dataset::open(opt.data);
  const auto [train_eps, val_eps] = split_episodes(ds, rs, seed);
  // Rank 0 opens first, building any missing cloud caches (derived data); the others then read them.
  if (!writer) comm.barrier();
  PolicyDataset train = open_part(dc, train_eps);
  std::unique_ptr<PolicyDataset> val = open_validation(dc, val_eps, writer);
  if (writer) comm.barrier();
  if (val && val->hand_dim() != train.hand_dim())
    throw Error(opt.data, fmt::format("validation episodes have a {}-D hand action, training episodes {}-D",
                                      val->hand_dim(), train.hand_dim()));
  const AugmentConfig aug = augment_config(tc.augment);
  const Normalization norm = training_normalization(train, aug, tc, scheme, opt);

  // ---- model ----
  policy::PolicyConfig pc = policy_config(tc, scheme);
  if (uses_codes(scheme)) pc.num_codes = norm.num_codes;
  else pc.hand_dim = norm.hand_dim();  // the hand's joints, or 1 for a gripper dataset
  pc.validate();
  Rng init = stream(seed, kInit, 0);
  policy::Policy model(pc, init);
  auto params = model.parameters();
  const auto& betas = tc.train.betas;
  optim::AdamW adam(params, tc.train.lr, betas[0], betas[1], 1e-8, tc.train.weight_decay);
  const int epochs = tc.train.epochs;
  const int64_t batch_size = tc.train.batch_size;
  if (epochs < 1 || batch_size < 1) throw UsageError("train.epochs and train.batch_size must be >= 1");
  const int64_t steps_per_epoch = (static_cast<int64_t>(train.size()) + batch_size - 1) / batch_size;
  const auto sched = optim::LrSchedule::cosine(tc.train.lr, tc.train.warmup_steps, steps_per_epoch * epochs, tc.train.min_lr);
  const double clip = tc.train.grad_clip;
  const bool use_ema = tc.train.ema;
  std::unique_ptr<optim::Ema> ema;
  if (use_ema) ema = std::make_unique<optim::Ema>(params, tc.train.ema_decay);
  const int save_every = std::max(1, tc.train.save_every);
  const int val_every = std::max(1, tc.train.val_every);

  // ---- run folder (rank 0 writes it) ----
  if (writer) fs::make_dirs(run / "checkpoints");
  json history = json::array();
  int start_epoch = 0;
  int64_t step = 0;
  if (resume_ckpt.empty()) {
    if (writer) write_new_run(run, cfg, opt, train_eps, val_eps, ds, quant_hash, train.size(), nproc);
  } else {
    restore_checkpoint(resume_ckpt, model, params, adam, ema.get(), &start_epoch, &step, &history);
    log::info("resuming {} from epoch {} (step {})", run.string(), start_epoch, step);
  }
  // The run is self-contained for deployment: it keeps a copy of the quantizer's re-index
  // (quant/reindex.json) and the cameras of its training data; run.json is rewritten with the
  // weights' SHA-256 whenever the deploy weights are saved.
  const policy::RunManifest manifest = run_manifest_of(opt, tc, dc, scheme, norm, ds, train_eps, quant_hash);
  if (writer && !opt.quant.empty()) {
    fs::make_dirs(run / "quant");
    fs::atomic_write(run / "quant" / "reindex.json", fs::read_file(stdfs::path(opt.quant) / "reindex.json"));
  }
  if (writer) {
    const stdfs::path w = run / "policy.safetensors";
    write_run_json(run, manifest, "policy.safetensors", stdfs::exists(w) ? sha256_file(w.string()) : "", "quant");
  }

  // Range checks: held-out actions outside the training range, clouds beyond the token cap.
  if (val && writer) warn_validation_out_of_range(*val, norm, scheme, dc);
  log::info("training {} ({} parameters) on {} samples from {} episodes; {} validation samples; {} steps/epoch{}",
            policy::hand_scheme_name(scheme), model.num_parameters(), train.size(), train.num_episodes(),
            val ? val->size() : 0, steps_per_epoch, nproc > 1 ? fmt::format(" on {} processes", nproc) : "");

  DataParallel dp(comm, params);

  TrainSummary summary;
  std::unique_ptr<ag::Profile> profile;
  if (opt.profile && writer) profile = std::make_unique<ag::Profile>();
  Progress prog("train", static_cast<int64_t>(epochs - start_epoch) * steps_per_epoch, "steps");
  StepLoop loop{.opt = opt, .comm = comm, .dp = dp, .writer = writer, .model = model, .params = params, .adam = adam,
                .ema = ema.get(), .train = train, .norm = norm, .scheme = scheme, .dc = dc, .aug = aug, .seed = seed,
                .epochs = epochs, .batch_size = batch_size, .steps_per_epoch = steps_per_epoch, .sched = sched,
                .clip = clip, .run = run, .prog = prog, .batch_hook = static_cast<bool>(opt.on_batch)};
  auto t_start = std::chrono::steady_clock::now();
  auto epoch_start = t_start;
  model.train();
  for (int epoch = start_epoch; epoch < epochs; ++epoch) {
    const EpochSums sums = train_epoch(loop, epoch, step);
    double n = static_cast<double>(train.size());
    std::optional<double> val_now;
    if ((epoch + 1) % val_every == 0 || epoch + 1 == epochs)
      val_now = validation_loss(model, val.get(), norm, scheme, dc.cloud.voxel_size, batch_size, seed, comm);
    json row = epoch_row(epoch, step, sched.at(step), sums, n, val_now, history, epoch_start);
    history.push_back(row);
    if (summary.epochs_run == 0 && start_epoch == 0) summary.first_loss = sums.loss / n;
    summary.epochs_run++;
    summary.last_loss = sums.loss / n;
    if (row.contains("val") && row["val"].is_number()) summary.last_val = row["val"].get<double>();

    // Loss curves (CSV + PNG) every epoch; checkpoints every save_every epochs and at the end.
    if (writer) write_curves(run, history);
    const bool stopping = opt.stop_after_epochs > 0 && summary.epochs_run >= opt.stop_after_epochs;
    if ((epoch + 1) % save_every == 0 || epoch + 1 == epochs || stopping) dp.check_ranks_agree(run, epoch);
    if (writer && ((epoch + 1) % save_every == 0 || epoch + 1 == epochs || stopping))
      save_checkpoint(run, epoch, step, history, model, params, adam, ema.get(), manifest);
    if (stopping) {
      if (epoch + 1 < epochs) log::info("stopping after {} epochs as asked; continue with --resume {}", summary.epochs_run, run.string());
      break;
    }
  }
  prog.finish();
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  summary.samples_per_second = secs > 0 ? loop.samples_seen / secs : 0;
  if (profile) write_profile(run, *profile, loop.profiled_steps, batch_size, secs, summary.samples_per_second, nproc);
  return summary;
}

}  // namespace dq::trainers
