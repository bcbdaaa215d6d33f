#include "deploy/policy_runner.h"

#include <chrono>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/config_table.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/geometry.h"
#include "core/hash.h"
#include "core/run_seal.h"
#include "policy/run_manifest.h"
#include "perception/voxel.h"

namespace dq::deploy {

namespace stdfs = std::filesystem;
using nlohmann::json;
using policy::HandScheme;

PolicyRunner::PolicyRunner(const std::string& run_dir) {
  const stdfs::path rj = stdfs::path(run_dir) / "run.json";
  // run.json's seal and the weights' hash (core/run_seal.h), then its fields (policy/run_manifest.h):
  // a changed run.json (its normalisation, crop, cameras, limits), damaged or replaced weights, an
  // unknown field or value are refused here.
  const policy::RunManifest run = policy::read_run_manifest(run_dir);
  const stdfs::path weights = stdfs::path(run_dir) / run.weights;
  action_target_ = run.action_source;
  policy_ = policy::Policy::load(weights.string());
  for (const auto& [name, p] : policy_->named_parameters())
    for (int64_t i = 0; i < p.numel(); ++i)
      if (!std::isfinite(p.value()[i])) throw Error(weights.string(), "policy weight '" + name + "' is not finite");
  policy_->eval();
  policy_->prepare_inference();  // half-precision UNet weights for batch-1 inference
  norm_ = run.normalization;
  cloud_ = run.cloud;
  deploy_ = run.deploy;
  cameras_ = run.cameras;
  if (deploy_.replan_every < 1 || deploy_.replan_every > horizon())
    throw Error(rj.string(), fmt::format("deploy.replan_every {} outside [1, {}]", deploy_.replan_every, horizon()));
  try {
    policy_->set_inference_steps(deploy_.inference_steps);
  } catch (const UsageError& e) {
    throw Error(rj.string(), std::string("deploy.inference_steps: ") + e.what());
  }
  if (scheme() != run.hand) throw Error(rj.string(), "run.json's hand scheme does not match the policy's config");
  if (!policy::uses_codes(scheme()) && norm_.hand_dim() != config().hand_dim)
    throw Error(rj.string(), fmt::format("normalisation has {} hand values, the policy {}", norm_.hand_dim(),
                                         config().hand_dim));
  if (config().hand_dim > policy::kHandDim)
    throw Error(rj.string(), fmt::format("policy hand_dim {} exceeds the {} hand joints", config().hand_dim, policy::kHandDim));
  ensemble_dim_ = policy::decoded_dim(scheme(), config().num_codes, norm_.hand_dim());
  if (policy::uses_codes(scheme())) {
    // A run keeps its own copy of the quantizer's re-index (quant_copy, relative to the run
    // folder), so it deploys from anywhere; older runs name the quantizer folder as typed.
    const stdfs::path q = run.quant_copy ? stdfs::path(run_dir) / *run.quant_copy : stdfs::path(run.quant);
    if (q.empty()) throw Error(rj.string(), "code schemes need the quantizer folder recorded in run.json");
    stdfs::path reindex = q / "reindex.json";
    if (!stdfs::exists(reindex)) throw Error(reindex.string(), "quantizer of this run not found (moved?)");
    const std::string& qwant = run.quant_reindex_sha256;
    reindex_sha256_ = sha256_file(reindex.string());
    if (!qwant.empty() && reindex_sha256_ != qwant)
      throw Error(reindex.string(), "quantizer changed since the policy was trained (hash differs)");
    codebook_ = std::make_unique<quant::HandCodebook>(quant::HandCodebook::load(q.string()));
    if (codebook_->num_states() != norm_.num_codes)
      throw Error(reindex.string(), fmt::format("quantizer has {} codes, the policy {}", codebook_->num_states(), norm_.num_codes));
  }
}

void PolicyRunner::set_inference_steps(int n) { policy_->set_inference_steps(n == 0 ? deploy_.inference_steps : n); }
int PolicyRunner::inference_steps() const { return policy_->inference_steps(); }

void PolicyRunner::predict(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                           Rng& rng, DecodedChunk* out, StageTimes* times) {
  // The control loop's path, with buffers sized for this one call.
  ObservationBuffers b;
  reserve_observation(infos, &b);
  build_observation(frames, infos, &b, times);
  predict_cloud(b.cloud, rng, out, times);
}

void PolicyRunner::decode(const policy::Prediction& p, DecodedChunk* out) const {
  out->horizon = horizon();
  out->values.resize(static_cast<size_t>(horizon()) * ensemble_dim_);
  policy::decode_prediction(p, norm_, scheme(), config().num_codes, horizon(), out->values.data());
}

void PolicyRunner::reserve_observation(const std::vector<episode::CameraInfo>& infos, ObservationBuffers* b) const {
  b->cameras.clear();
  for (const auto& name : cloud_.cameras)
    for (int c = 0; c < static_cast<int>(infos.size()); ++c)
      if (infos[c].name == name) b->cameras.push_back(c);
  if (b->cameras.empty())  // no named camera present = every camera with depth
    for (int c = 0; c < static_cast<int>(infos.size()); ++c)
      if (infos[c].has_depth) b->cameras.push_back(c);
  const int64_t n = perception::CloudBuffer::max_points(infos, cloud_.backproject, b->cameras);
  b->max_points = n;
  b->points.reserve(n);
  b->scratch.reserve(n);
  b->voxels.reserve(n);
  b->cloud.coords.reserve(3 * static_cast<size_t>(n));
  b->cloud.feats.reserve(policy::kFeatureDim * static_cast<size_t>(n));
}

void PolicyRunner::build_observation(const std::vector<episode::CameraFrame>& frames,
                                     const std::vector<episode::CameraInfo>& infos, ObservationBuffers* b,
                                     StageTimes* times) const {
  using clock = std::chrono::steady_clock;
  auto t0 = clock::now();
  perception::frames_cloud_into(frames, infos, cloud_.workspace, cloud_.backproject, b->cameras, &b->points);
  perception::voxelize_into(b->points.xyz.data(), b->points.rgb.data(), b->points.n, cloud_.voxel_size, &b->scratch,
                            &b->voxels);
  const int64_t m = b->voxels.size();
  b->cloud.coords.assign(b->voxels.coords.begin(), b->voxels.coords.end());
  b->cloud.feats.resize(policy::kFeatureDim * static_cast<size_t>(m));
  policy::point_features(b->voxels.xyz.data(), b->voxels.rgb.data(), m, b->cloud.feats.data());  // as training
  if (times) {
    times->cloud_ms = std::chrono::duration<double, std::milli>(clock::now() - t0).count();
    times->points = b->points.n;
    times->voxels = m;
  }
}

void PolicyRunner::predict_cloud(const policy::Cloud& cloud, Rng& rng, DecodedChunk* out, StageTimes* times) {
  using clock = std::chrono::steady_clock;
  if (cloud.size() == 0) throw Error("observation has no points in the workspace (cameras blocked or misplaced?)");
  auto t0 = clock::now();
  // policy::Policy::predict takes a batch (a vector of clouds); the one-element vector is
  // built here, on the calling thread (the inference thread in async mode).
  policy::Prediction p = policy_->predict({cloud}, rng);
  auto t1 = clock::now();
  decode(p, out);
  if (times) times->inference_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
}

void PolicyRunner::to_command(const double* v, TcpPose* tcp, std::array<double, 6>* hand, int* code) const {
  tcp->p = {v[0], v[1], v[2]};
  tcp->R = geom::sixd_to_matrix(v + 3);
  *code = -1;
  switch (scheme()) {
    case HandScheme::kRaw:
    case HandScheme::kSeparate:
      for (int j = 0; j < policy::kHandDim; ++j) (*hand)[j] = j < config().hand_dim ? v[policy::kArmDim + j] : 0.0;
      break;
    case HandScheme::kCode: {
      *code = codebook_->nearest_index(v[policy::kArmDim]);
      codebook_->hand_state_for(v[policy::kArmDim], hand->data());
      break;
    }
    case HandScheme::kClassify: {
      const double* prob = v + policy::kArmDim;
      int best = 0;
      for (int k = 1; k < config().num_codes; ++k)
        if (prob[k] > prob[best]) best = k;
      *code = best;
      const Eigen::MatrixXd& states = codebook_->states();  // (no copy: to_command must not allocate)
      for (int j = 0; j < policy::kHandDim; ++j) (*hand)[j] = states(best, j);
      break;
    }
  }
}

}  // namespace dq::deploy
