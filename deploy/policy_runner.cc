#include "deploy/policy_runner.h"

#include <chrono>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/geometry.h"
#include "core/hash.h"
#include "perception/voxel.h"

namespace dq::deploy {

namespace stdfs = std::filesystem;
using nlohmann::json;
using policy::HandScheme;

PolicyRunner::PolicyRunner(const std::string& run_dir) {
  stdfs::path rj = stdfs::path(run_dir) / "run.json";
  if (!stdfs::exists(rj)) throw Error(rj.string(), "not a dq train run (no run.json)");
  json run;
  try {
    run = json::parse(fs::read_file(rj));
  } catch (const json::exception&) {
    throw Error(rj.string(), "invalid JSON");
  }
  policy_ = policy::Policy::load((stdfs::path(run_dir) / run.value("weights", "policy.safetensors")).string());
  policy_->eval();
  policy_->prepare_inference();  // half-precision UNet weights for batch-1 inference
  norm_ = trainers::Normalization::from_json(run.at("normalization"), rj.string());
  cloud_ = perception::CloudConfig::from_json(run.at("cloud"), rj.string());
  if (policy::hand_scheme_name(scheme()) != run.value("hand", std::string()))
    throw Error(rj.string(), "run.json's hand scheme does not match the policy's config");
  switch (scheme()) {
    case HandScheme::kRaw:
    case HandScheme::kSeparate: ensemble_dim_ = 9 + 6; break;
    case HandScheme::kCode: ensemble_dim_ = 9 + 1; break;
    case HandScheme::kClassify: ensemble_dim_ = 9 + config().num_codes; break;
  }
  if (scheme() == HandScheme::kCode || scheme() == HandScheme::kClassify) {
    std::string q = run.value("quant", "");
    if (q.empty()) throw Error(rj.string(), "code schemes need the quantizer folder recorded in run.json");
    stdfs::path reindex = stdfs::path(q) / "reindex.json";
    if (!stdfs::exists(reindex)) throw Error(reindex.string(), "quantizer of this run not found (moved?)");
    std::string want = run.value("quant_reindex_sha256", "");
    if (!want.empty() && sha256_file(reindex.string()) != want)
      throw Error(reindex.string(), "quantizer changed since the policy was trained (hash differs)");
    codebook_ = std::make_unique<quant::HandCodebook>(quant::HandCodebook::load(q));
    if (codebook_->num_states() != norm_.num_codes)
      throw Error(reindex.string(), fmt::format("quantizer has {} codes, the policy {}", codebook_->num_states(), norm_.num_codes));
  }
}

void PolicyRunner::predict(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                           Rng& rng, DecodedChunk* out, StageTimes* times) {
  using clock = std::chrono::steady_clock;
  auto t0 = clock::now();
  std::vector<int> cams;
  for (const auto& name : cloud_.cameras)
    for (int c = 0; c < static_cast<int>(infos.size()); ++c)
      if (infos[c].name == name) cams.push_back(c);
  perception::PointCloud pc = perception::frames_cloud(frames, infos, cloud_.workspace, cloud_.backproject, cams);
  perception::VoxelCloud v = perception::voxelize(pc, cloud_.voxel_size);
  policy::Cloud cloud;
  cloud.coords.assign(v.coords.data(), v.coords.data() + v.coords.size());
  Eigen::Matrix<float, Eigen::Dynamic, 6, Eigen::RowMajor> feats(v.size(), 6);
  feats.leftCols<3>() = v.xyz;
  feats.rightCols<3>() = perception::imagenet_normalize(v.rgb);
  cloud.feats.assign(feats.data(), feats.data() + feats.size());
  auto t1 = clock::now();
  if (cloud.size() == 0) throw Error("observation has no points in the workspace (cameras blocked or misplaced?)");
  policy::Prediction p = policy_->predict({cloud}, rng);
  auto t2 = clock::now();
  const int H = horizon();
  out->horizon = H;
  out->values.assign(static_cast<size_t>(H) * ensemble_dim_, 0.0);
  for (int h = 0; h < H; ++h) {
    double* o = &out->values[static_cast<size_t>(h) * ensemble_dim_];
    for (int k = 0; k < 9; ++k) o[k] = p.arm[static_cast<int64_t>(h) * 9 + k];
    for (int k = 0; k < 3; ++k) o[k] = (o[k] + 1) / 2 * (norm_.xyz_max[k] - norm_.xyz_min[k]) + norm_.xyz_min[k];
    switch (scheme()) {
      case HandScheme::kRaw:
      case HandScheme::kSeparate:
        for (int j = 0; j < 6; ++j) {
          double x = p.hand[static_cast<int64_t>(h) * 6 + j];
          o[9 + j] = (x + 1) / 2 * (norm_.hand_max[j] - norm_.hand_min[j]) + norm_.hand_min[j];
        }
        break;
      case HandScheme::kCode: o[9] = p.hand[h]; break;
      case HandScheme::kClassify: {
        const int K = config().num_codes;
        for (int k = 0; k < K; ++k) o[9 + k] = p.hand[static_cast<int64_t>(h) * K + k];
        break;
      }
    }
  }
  if (times) {
    times->cloud_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
    times->inference_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();
    times->points = pc.size();
    times->voxels = v.size();
  }
}

void PolicyRunner::to_command(const double* v, std::array<double, 7>* tcp, std::array<double, 6>* hand, int* code) const {
  Eigen::Matrix3d R = geom::sixd_to_matrix(v + 3);
  auto q = geom::matrix_to_quat(R);
  *tcp = {v[0], v[1], v[2], q[0], q[1], q[2], q[3]};
  *code = -1;
  switch (scheme()) {
    case HandScheme::kRaw:
    case HandScheme::kSeparate:
      for (int j = 0; j < 6; ++j) (*hand)[j] = v[9 + j];
      break;
    case HandScheme::kCode: {
      *code = codebook_->nearest_index(v[9]);
      codebook_->hand_state_for(v[9], hand->data());
      break;
    }
    case HandScheme::kClassify: {
      int best = 0;
      for (int k = 1; k < config().num_codes; ++k)
        if (v[9 + k] > v[9 + best]) best = k;
      *code = best;
      Eigen::VectorXd s = codebook_->hand_state(best);
      for (int j = 0; j < 6; ++j) (*hand)[j] = s[j];
      break;
    }
  }
}

}  // namespace dq::deploy
