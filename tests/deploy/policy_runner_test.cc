// The deployment path reproduces what the policy learned: a policy of each hand scheme,
// overfit on a few observations whose clouds differ (a box placed where the arm is to go), is
// saved as a run folder and sampled through PolicyRunner — the loader, prepared (half-
// precision) inference, DDIM and the decoder dq deploy uses — and the decoded actions must
// equal the training targets: TCP position within a few mm, rotation within a few degrees,
// the exact hand code (code, classify) or joints within a small error (raw, separate).
// Also: prepared and unprepared sampling agree on the trained (not random) network; the
// DDIM step count can be changed at deployment; damaged weights are refused on load.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <fstream>
#include <set>

#include <Eigen/Geometry>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/geometry.h"
#include "core/hash.h"
#include "core/run_seal.h"
#include "deploy/policy_runner.h"
#include "optim/optim.h"
#include "policy/policy.h"
#include "quant/reindex.h"
#include "tests/testing/testing.h"
#include "trainers/policy_data.h"

namespace dq::deploy {
namespace {

namespace stdfs = std::filesystem;
using nlohmann::json;
using policy::HandScheme;

constexpr int kSamples = 4, kH = 8, kCodes = 4;
// The normalisation range of the TCP position: 0.3 m per axis, so 1 mm is 0.0067 in the
// network's units.
const Eigen::Vector3d kMin(0.30, -0.20, 0.02), kMax(0.60, 0.10, 0.32);

policy::PolicyConfig config(HandScheme h) {
  policy::PolicyConfig c;
  c.name = "tiny";
  c.encoder.init_dim = 16;
  c.encoder.planes = {16, 32};
  c.encoder.out_channels = 64;
  c.encoder.max_tokens = 32;
  c.transformer.d_model = 64;
  c.transformer.heads = 4;
  c.transformer.encoder_layers = 1;
  c.transformer.dim_feedforward = 128;
  c.transformer.dropout = 0;
  c.unet.down_dims = {32, 64};  // two levels, as every shipped config
  c.unet.n_groups = 4;
  c.unet.step_embed_dim = 32;
  c.diffusion.num_inference_steps = 10;
  // x0 prediction, as the sim recipe (trainers/configs/sim.yaml): a net this small reaches
  // millimetre precision in a few hundred steps (epsilon prediction needs far more).
  c.diffusion.prediction_type = "sample";
  c.horizon = kH;
  c.num_codes = kCodes;
  c.classify_hidden = {64};
  c.hand = h;
  return c;
}

// One observation: a table patch (voxels at 1 cm) and a box whose cell depends on the sample.
policy::Cloud scene(int i) {
  policy::Cloud c;
  std::set<std::array<int32_t, 3>> s;
  for (int x = 30; x < 62; ++x)
    for (int y = -20; y < 12; ++y) s.insert({x, y, 0});
  const int bx = 32 + 7 * i, by = -18 + 6 * (i % 3);
  for (int x = 0; x < 4; ++x)
    for (int y = 0; y < 4; ++y)
      for (int z = 1; z < 5; ++z) s.insert({bx + x, by + y, z});
  for (const auto& p : s) {
    c.coords.insert(c.coords.end(), p.begin(), p.end());
    const float box = p[2] > 0 ? 1.0f : -1.0f;
    c.feats.insert(c.feats.end(), {p[0] * 0.01f, p[1] * 0.01f, p[2] * 0.01f, box, 0.5f * box, -box});
  }
  return c;
}

// The targets, in the robot's units: a TCP path towards the sample's box, a rotation turning
// about z, and a hand part.
struct Target {
  std::vector<Eigen::Vector3d> p;
  std::vector<Eigen::Matrix3d> R;
  std::vector<std::array<double, 6>> joints;
  std::vector<int> code;
};

Target target(int i) {
  Target t;
  const Eigen::Vector3d box(0.32 + 0.07 * i + 0.02, -0.18 + 0.06 * (i % 3) + 0.02, 0.05);
  const Eigen::Vector3d start(0.45, -0.05, 0.28);
  for (int h = 0; h < kH; ++h) {
    const double a = (h + 1.0) / kH;
    t.p.push_back(start + a * (box - start));
    t.R.push_back((Eigen::AngleAxisd(0.4 * i - 0.6 + 0.05 * h, Eigen::Vector3d::UnitZ()) *
                   Eigen::AngleAxisd(M_PI - 0.2, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix());
    std::array<double, 6> j{};
    for (int k = 0; k < 6; ++k) j[k] = 0.1 + 0.12 * k + (h >= kH / 2 ? 0.3 * ((i + k) % 2) : 0.0);
    t.joints.push_back(j);
    t.code.push_back((i + (h >= kH / 2 ? 1 : 0)) % kCodes);
  }
  return t;
}

// The hand ranges of the normalisation (raw joints, rad).
constexpr double kHandLo = 0.0, kHandHi = 1.2;

policy::Batch batch(HandScheme h) {
  policy::Batch b;
  std::vector<float> arm, hand;
  std::vector<int64_t> cls;
  for (int i = 0; i < kSamples; ++i) {
    b.clouds.push_back(scene(i));
    Target t = target(i);
    for (int s = 0; s < kH; ++s) {
      for (int k = 0; k < 3; ++k) arm.push_back(static_cast<float>((t.p[s][k] - kMin[k]) / (kMax[k] - kMin[k]) * 2 - 1));
      for (double v : geom::matrix_to_6d(t.R[s])) arm.push_back(static_cast<float>(v));
      if (h == HandScheme::kRaw || h == HandScheme::kSeparate)
        for (int k = 0; k < 6; ++k) hand.push_back(static_cast<float>((t.joints[s][k] - kHandLo) / (kHandHi - kHandLo) * 2 - 1));
      if (h == HandScheme::kCode) hand.push_back(static_cast<float>(quant::index_to_scaled(t.code[s], kCodes)));
      cls.push_back(t.code[s]);
    }
  }
  b.arm = Tensor::from(Shape{kSamples, kH, 9}, arm);
  if (h == HandScheme::kRaw || h == HandScheme::kSeparate) b.hand = Tensor::from(Shape{kSamples, kH, 6}, hand);
  if (h == HandScheme::kCode) b.hand = Tensor::from(Shape{kSamples, kH, 1}, hand);
  if (h == HandScheme::kClassify) b.hand_class = IndexTensor::from(Shape{kSamples, kH}, cls);
  return b;
}

// The codebook of the code schemes: code index i's hand state is target joints of code i.
json reindex_json() {
  json codes = json::array();
  for (int i = 0; i < kCodes; ++i) {
    std::vector<double> s(6);
    for (int k = 0; k < 6; ++k) s[k] = 0.1 * i + 0.05 * k;
    codes.push_back({{"index", i}, {"code", (i * 3) % kCodes}, {"hand_state", s}});
  }
  return {{"format", "dq.reindex"}, {"codes", codes}};
}

// Trains `p` on the batch; returns the final training loss.
double overfit(policy::Policy& p, const policy::Batch& b, int steps) {
  const double lr = 1e-3;
  optim::AdamW opt(p.parameters(), lr, 0.95, 0.999, 1e-8, 1e-6);
  const auto sched = optim::LrSchedule::cosine(lr, 50, steps, lr / 100);
  Rng rng(5);
  p.train();
  double last = 0;
  for (int s = 0; s < steps; ++s) {
    opt.set_lr(sched.at(s));
    opt.zero_grad();
    policy::LossTerms l = p.compute_loss(b, rng);
    l.total.backward();
    opt.step();
    last = l.total.item();
  }
  return last;
}

json test_normalization() {
  return {{"xyz_min", {kMin[0], kMin[1], kMin[2]}},
          {"xyz_max", {kMax[0], kMax[1], kMax[2]}},
          {"hand_min", std::vector<double>(6, kHandLo)},
          {"hand_max", std::vector<double>(6, kHandHi)},
          {"num_codes", kCodes}};
}

// Writes a run folder as dq train does (run.json + weights + the run's quantizer copy), sealed;
// with_hash false: as dq wrote runs before it hashed them (no weights_sha256, no run_sha256).
void write_run(const policy::Policy& p, const stdfs::path& dir, bool with_hash = true, json norm = test_normalization(),
               json cloud = perception::CloudConfig{}.to_json()) {
  fs::make_dirs(dir / "quant");
  p.save((dir / "policy.safetensors").string());
  fs::atomic_write(dir / "quant" / "reindex.json", reindex_json().dump(2));
  json run = {{"schema", "dq.policy_run"},
              {"hand", policy::hand_scheme_name(p.config().hand)},
              {"normalization", norm},
              {"cloud", cloud},
              {"horizon", kH},
              {"weights", "policy.safetensors"},
              {"quant_copy", "quant"},
              {"quant_reindex_sha256", sha256_file((dir / "quant" / "reindex.json").string())}};
  if (with_hash) {
    run["weights_sha256"] = sha256_file((dir / "policy.safetensors").string());
    seal_run(&run);
  }
  fs::atomic_write(dir / "run.json", run.dump(2));
}

// run.json edited on purpose and sealed again with the weights as they are (dq seal --reseal).
void reseal(const stdfs::path& dir, json run) {
  run["weights_sha256"] = sha256_file((dir / "policy.safetensors").string());
  seal_run(&run);
  fs::atomic_write(dir / "run.json", run.dump(2));
}
json read_run(const stdfs::path& dir) { return json::parse(fs::read_file(dir / "run.json")); }

// The one-line refusal of PolicyRunner(dir), or "" if it loaded.
std::string refusal(const stdfs::path& dir) {
  try {
    PolicyRunner r(dir.string());
    return "";
  } catch (const Error& e) {
    return e.message();
  }
}

struct Errors {
  double pos_mean_mm = 0, pos_max_mm = 0, rot_mean_deg = 0, rot_max_deg = 0, joint_max = 0;
  int codes_right = 0, codes = 0;
};

Errors sample_errors(PolicyRunner& runner, HandScheme h, uint64_t seed) {
  Errors e;
  int n = 0;
  for (int i = 0; i < kSamples; ++i) {
    Rng rng(seed + i);
    DecodedChunk chunk;
    runner.predict_cloud(scene(i), rng, &chunk);
    Target t = target(i);
    for (int s = 0; s < kH; ++s) {
      TcpPose tcp;
      std::array<double, 6> hand;
      int code = -1;
      runner.to_command(&chunk.values[static_cast<size_t>(s) * runner.ensemble_dim()], &tcp, &hand, &code);
      const double pe = 1000 * (tcp.p - t.p[s]).norm();
      const double re = geom::rotation_angle(tcp.R, t.R[s]) * 180 / M_PI;
      e.pos_mean_mm += pe;
      e.rot_mean_deg += re;
      e.pos_max_mm = std::max(e.pos_max_mm, pe);
      e.rot_max_deg = std::max(e.rot_max_deg, re);
      ++n;
      if (h == HandScheme::kRaw || h == HandScheme::kSeparate)
        for (int k = 0; k < 6; ++k) e.joint_max = std::max(e.joint_max, std::abs(hand[k] - t.joints[s][k]));
      if (code >= 0) {
        ++e.codes;
        e.codes_right += code == t.code[s];
      }
    }
  }
  e.pos_mean_mm /= n;
  e.rot_mean_deg /= n;
  return e;
}

class Reproduces : public ::testing::TestWithParam<HandScheme> {};

TEST_P(Reproduces, TrainingTargetsThroughTheDeployPath) {
  const HandScheme h = GetParam();
  Rng init(233);
  policy::Policy p(config(h), init);
  const policy::Batch b = batch(h);
  const double loss = overfit(p, b, 800);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path());
  PolicyRunner runner(dir.path().string());
  const Errors e = sample_errors(runner, h, 11);
  const char* name = policy::hand_scheme_name(h);
  SCOPED_TRACE(fmt::format("{}: final loss {:.5f}; position {:.2f} mm mean / {:.2f} max, rotation {:.2f} / {:.2f} deg, "
                           "joints {:.3f} rad max, codes {}/{}",
                           name, loss, e.pos_mean_mm, e.pos_max_mm, e.rot_mean_deg, e.rot_max_deg, e.joint_max,
                           e.codes_right, e.codes));
  EXPECT_LT(e.pos_mean_mm, 3.0);
  EXPECT_LT(e.pos_max_mm, 8.0);
  EXPECT_LT(e.rot_mean_deg, 2.0);
  EXPECT_LT(e.rot_max_deg, 5.0);
  if (h == HandScheme::kRaw || h == HandScheme::kSeparate) EXPECT_LT(e.joint_max, 0.03);
  if (h == HandScheme::kCode || h == HandScheme::kClassify) EXPECT_EQ(e.codes_right, e.codes);

  // Prepared (half-precision, split FiLM) and plain float sampling agree on this trained net.
  policy::Policy& plain = p;
  plain.eval();
  plain.clear_inference_cache();
  for (int i = 0; i < kSamples; ++i) {
    Rng r1(40 + i);
    policy::Prediction a = plain.predict({scene(i)}, r1);
    Rng r2(40 + i);
    DecodedChunk chunk;
    runner.predict_cloud(scene(i), r2, &chunk);
    for (int s = 0; s < kH; ++s)
      for (int k = 0; k < 3; ++k) {
        const double x = (a.arm[s * 9 + k] + 1) / 2 * (kMax[k] - kMin[k]) + kMin[k];
        EXPECT_NEAR(chunk.values[static_cast<size_t>(s) * runner.ensemble_dim() + k], x, 1e-3)
            << name << ": prepared vs plain sampling, sample " << i << " step " << s;
      }
  }
}

INSTANTIATE_TEST_SUITE_P(Schemes, Reproduces,
                         ::testing::Values(HandScheme::kCode, HandScheme::kRaw, HandScheme::kSeparate,
                                           HandScheme::kClassify),
                         [](const auto& info) { return std::string(policy::hand_scheme_name(info.param)); });

TEST(PolicyRunnerTest, InferenceStepsCanBeChangedAtDeployment) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kCode), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path());
  PolicyRunner runner(dir.path().string());
  EXPECT_EQ(runner.inference_steps(), 10);
  DecodedChunk a, b;
  Rng r1(3), r2(3);
  runner.predict_cloud(scene(0), r1, &a);
  runner.set_inference_steps(2);
  EXPECT_EQ(runner.inference_steps(), 2);
  runner.predict_cloud(scene(0), r2, &b);
  EXPECT_NE(a.values, b.values);
  for (double v : b.values) EXPECT_TRUE(std::isfinite(v));
  EXPECT_THROW(runner.set_inference_steps(101), UsageError);
  EXPECT_THROW(runner.set_inference_steps(-1), UsageError);
  runner.set_inference_steps(0);
  EXPECT_EQ(runner.inference_steps(), 10);
}

TEST(PolicyRunnerTest, RunTimeDefaultsComeFromTheRun) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kCode), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path());
  {
    PolicyRunner old(dir.path().string());  // no deploy section: the historical defaults
    EXPECT_EQ(old.deploy_defaults().ensemble, "new");
    EXPECT_EQ(old.deploy_defaults().replan_every, 4);
    EXPECT_EQ(old.inference_steps(), 10);
  }
  json run = json::parse(fs::read_file(dir.path() / "run.json"));
  run["deploy"] = {{"ensemble", "act"}, {"replan_every", 2}, {"inference_steps", 5}};
  reseal(dir.path(), run);
  PolicyRunner r(dir.path().string());
  EXPECT_EQ(r.deploy_defaults().ensemble, "act");
  EXPECT_EQ(r.deploy_defaults().replan_every, 2);
  EXPECT_EQ(r.inference_steps(), 5);
  r.set_inference_steps(3);
  EXPECT_EQ(r.inference_steps(), 3);
  r.set_inference_steps(0);  // back to the run's
  EXPECT_EQ(r.inference_steps(), 5);
  run["deploy"]["replan_every"] = kH + 1;
  reseal(dir.path(), run);
  EXPECT_THROW(PolicyRunner(dir.path().string()), Error);
}

TEST(PolicyRunnerTest, DamagedWeightsAreRefused) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kRaw), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path());
  EXPECT_NO_THROW(PolicyRunner(dir.path().string()));
  // Four flipped bytes in the middle of the weights.
  const stdfs::path w = dir.path() / "policy.safetensors";
  std::string bytes = fs::read_file(w);
  for (size_t k = 0; k < 4; ++k) bytes[bytes.size() / 2 + 97 * k] ^= 0x5A;
  fs::atomic_write(w, bytes);
  try {
    PolicyRunner r(dir.path().string());
    FAIL() << "damaged weights loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("SHA-256"), std::string::npos) << e.what();
    EXPECT_NE(e.where().find("policy.safetensors"), std::string::npos) << e.where();
  }
  // Weights whose hash matches (sealed with them: a training that diverged) but that hold a
  // NaN are still refused.
  write_run(p, dir.path());
  bytes = fs::read_file(w);
  const size_t at = bytes.size() - 64;  // inside the last tensor's data
  for (size_t k = 0; k < 4; ++k) bytes[at + k] = static_cast<char>(0xFF);  // a NaN
  fs::atomic_write(w, bytes);
  reseal(dir.path(), read_run(dir.path()));
  const std::string why = refusal(dir.path());
  EXPECT_NE(why.find("is not finite"), std::string::npos) << why;
}

// run.json is what deploy reads besides the weights (normalisation, crop, cameras, limits): a
// run.json changed after training — one normalisation bound tripled — is refused in one line
// naming run.json and the fix; the untouched run loads, and so does the same content laid out
// otherwise (the seal is over the canonical form, not the bytes).
TEST(PolicyRunnerTest, ARunJsonChangedAfterTrainingIsRefused) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kCode), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path());
  EXPECT_EQ(refusal(dir.path()), "");
  const json sealed = read_run(dir.path());
  ASSERT_TRUE(sealed.contains("run_sha256"));
  ASSERT_TRUE(run_seal_ok(sealed));
  fs::atomic_write(dir.path() / "run.json", sealed.dump(8));  // re-indented, keys as they were
  EXPECT_EQ(refusal(dir.path()), "");
  json tampered = sealed;
  tampered["normalization"]["xyz_max"][0] = 3 * tampered["normalization"]["xyz_max"][0].get<double>();
  fs::atomic_write(dir.path() / "run.json", tampered.dump(2));
  std::string why = refusal(dir.path());
  EXPECT_NE(why.find((dir.path() / "run.json").string() + ": changed since it was sealed"), std::string::npos) << why;
  EXPECT_NE(why.find("dq seal --reseal " + dir.path().string()), std::string::npos) << why;
  EXPECT_EQ(why.find('\n'), std::string::npos) << why;
  // The cloud crop and the weights' hash are covered too.
  json crop = sealed;
  crop["cloud"]["workspace_min"] = json::array({-9, -9, -9});
  fs::atomic_write(dir.path() / "run.json", crop.dump(2));
  EXPECT_NE(refusal(dir.path()).find("changed since it was sealed"), std::string::npos);
  json other_weights = sealed;
  other_weights["weights_sha256"] = std::string(64, '0');
  fs::atomic_write(dir.path() / "run.json", other_weights.dump(2));
  EXPECT_NE(refusal(dir.path()).find("changed since it was sealed"), std::string::npos);
  fs::atomic_write(dir.path() / "run.json", sealed.dump(2));  // restored: loads again
  EXPECT_EQ(refusal(dir.path()), "");
}

// The hashes are required: a run without run_sha256 (from before dq sealed its runs) is refused,
// naming the command that seals it, and so is one sealed without the weights' hash.
TEST(PolicyRunnerTest, ARunWithoutItsSealIsRefused) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kRaw), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path(), /*with_hash=*/false);
  std::string why = refusal(dir.path());
  EXPECT_NE(why.find((dir.path() / "run.json").string() + ": not sealed (no run_sha256"), std::string::npos) << why;
  EXPECT_NE(why.find("dq seal " + dir.path().string()), std::string::npos) << why;
  json run = read_run(dir.path());
  run["weights_sha256"] = sha256_file((dir.path() / "policy.safetensors").string());
  fs::atomic_write(dir.path() / "run.json", run.dump(2));  // the weights' hash but no seal
  EXPECT_NE(refusal(dir.path()).find("not sealed"), std::string::npos);
  run.erase("weights_sha256");
  run["run_sha256"] = run_seal(run);  // a seal over content without the weights' hash
  fs::atomic_write(dir.path() / "run.json", run.dump(2));
  why = refusal(dir.path());
  EXPECT_NE(why.find("no weights_sha256"), std::string::npos) << why;
  EXPECT_THROW(seal_run(&run), Error);  // nor can one be made so
  reseal(dir.path(), read_run(dir.path()));
  EXPECT_EQ(refusal(dir.path()), "");
}

TEST(PolicyRunnerTest, RunFolderDeploysFromAnotherDirectory) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kCode), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path() / "a" / "run");
  stdfs::rename(dir.path() / "a", dir.path() / "b");  // the whole tree moved
  const stdfs::path old = stdfs::current_path();
  stdfs::current_path(dir.path());
  EXPECT_NO_THROW(PolicyRunner("b/run"));
  stdfs::current_path(old);
}

// Training and deployment feed the policy the same input and read its output the same way:
// for recorded frames of a simulated demonstration, deploy's observation (the control loop's
// camera frames -> cloud -> voxels -> features path) equals the trainer's encoded sample, and
// decoding the trainer's encoding of the recorded actions gives back the recorded actions.
TEST(PolicyRunnerTest, TrainingAndDeploymentAgreeOnARecordedEpisode) {
  const stdfs::path data = dq::testing::source_path("sample_data/pick_place");
  trainers::PolicyDataConfig dc;
  dc.dataset = data.string();
  dc.episodes = {"ep_000002"};
  dc.hand = HandScheme::kRaw;
  dc.horizon = kH;
  dc.build_cache = false;  // the bundled recordings stay as they are
  dc.cloud.voxel_size = 0.01f;
  dc.cloud.workspace.min = {0.15f, -0.45f, 0.005f};
  dc.cloud.workspace.max = {0.95f, 0.45f, 0.55f};
  auto ds = trainers::PolicyDataset::open(dc);
  const trainers::Normalization norm = ds.compute_normalization(0.05);
  auto ep = episode::Episode::open(data / "ep_000002");
  const auto& cams = ep.meta().cameras;

  Rng init(1);
  policy::Policy p(config(HandScheme::kRaw), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path(), true, norm.to_json(), dc.cloud.to_json());
  PolicyRunner runner(dir.path().string());
  ObservationBuffers obs;
  runner.reserve_observation(cams, &obs);
  int compared = 0;
  for (int f : {0, 37, 80, static_cast<int>(ep.num_frames()) - kH - 1}) {
    SCOPED_TRACE(fmt::format("frame {}", f));
    const trainers::Sample s = ds.sample(static_cast<size_t>(f));
    const trainers::EncodedSample e = trainers::encode(s, norm, HandScheme::kRaw, dc.cloud.voxel_size);
    std::vector<episode::CameraFrame> frames(cams.size());
    for (size_t c = 0; c < cams.size(); ++c) frames[c] = ep.images(f, static_cast<int>(c));
    runner.build_observation(frames, cams, &obs);
    ASSERT_GT(obs.cloud.size(), 100);
    ASSERT_EQ(obs.cloud.coords, e.coords) << "deploy and training voxelise differently";
    ASSERT_EQ(obs.cloud.feats.size(), static_cast<size_t>(e.feats.size()));
    for (size_t i = 0; i < obs.cloud.feats.size(); ++i)
      ASSERT_NEAR(obs.cloud.feats[i], e.feats.data()[i], 2e-5) << "feature " << i % 6 << " of voxel " << i / 6;

    // decode(encode(recorded actions)) == recorded actions.
    policy::Prediction pr;
    std::vector<float> arm, hand;
    for (int h = 0; h < kH; ++h) {
      for (int k = 0; k < 9; ++k) arm.push_back(e.action(h, k));
      for (int k = 0; k < 6; ++k) hand.push_back(e.action(h, 9 + k));
    }
    pr.arm = Tensor::from(Shape{1, kH, 9}, arm);
    pr.hand = Tensor::from(Shape{1, kH, 6}, hand);
    DecodedChunk chunk;
    runner.decode(pr, &chunk);
    for (int h = 0; h < kH; ++h) {
      TcpPose tcp;
      std::array<double, 6> hj;
      int code;
      runner.to_command(&chunk.values[static_cast<size_t>(h) * runner.ensemble_dim()], &tcp, &hj, &code);
      const auto& rec = ep.frame(std::min<int64_t>(f + h, ep.num_frames() - 1));
      const TcpPose want = tcp_from_array(rec.action_tcp);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(tcp.p[k], want.p[k], 1e-6) << "step " << h;
      const double ang = geom::rotation_angle(tcp.R, want.R);
      EXPECT_LT(ang, 1e-5) << "step " << h;
      for (int k = 0; k < 6; ++k) EXPECT_NEAR(hj[k], rec.action_hand[k], 1e-5) << "step " << h;
      ++compared;
    }
  }
  EXPECT_EQ(compared, 4 * kH);
}

// The code scheme's codec: a label encoded by the trainer and decoded by deploy is the same
// code, executed as that code's hand state.
TEST(PolicyRunnerTest, CodeLabelsSurviveEncodeAndDecode) {
  Rng init(1);
  policy::Policy p(config(HandScheme::kCode), init);
  dq::testing::TempDir dir("dq-runner");
  write_run(p, dir.path());
  PolicyRunner runner(dir.path().string());
  trainers::Sample s;
  s.pos.resize(kH, 3);
  s.hand.resize(kH, 6);
  for (int h = 0; h < kH; ++h) {
    s.pos.row(h) = (0.5 * (kMin + kMax)).transpose();
    s.rot.push_back(Eigen::Matrix3d::Identity());
    s.code.push_back(h % kCodes);
  }
  trainers::Normalization n = trainers::Normalization::from_json(test_normalization(), "test");
  const trainers::EncodedSample e = trainers::encode(s, n, HandScheme::kCode, 0.01f);
  policy::Prediction pr;
  std::vector<float> arm, hand;
  for (int h = 0; h < kH; ++h) {
    for (int k = 0; k < 9; ++k) arm.push_back(e.action(h, k));
    hand.push_back(e.action(h, 9));
  }
  pr.arm = Tensor::from(Shape{1, kH, 9}, arm);
  pr.hand = Tensor::from(Shape{1, kH, 1}, hand);
  DecodedChunk chunk;
  runner.decode(pr, &chunk);
  const json rj = reindex_json();
  for (int h = 0; h < kH; ++h) {
    TcpPose tcp;
    std::array<double, 6> hj;
    int code = -1;
    runner.to_command(&chunk.values[static_cast<size_t>(h) * runner.ensemble_dim()], &tcp, &hj, &code);
    EXPECT_EQ(code, h % kCodes);
    const auto want = rj["codes"][h % kCodes]["hand_state"].get<std::vector<double>>();
    for (int k = 0; k < 6; ++k) EXPECT_DOUBLE_EQ(hj[k], want[k]);
  }
}

}  // namespace
}  // namespace dq::deploy
