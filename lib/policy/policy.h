// dq/policy: the RISE policy (sparse encoder → positional encoding → DETR transformer with
// one readout query → diffusion action head(s)) and the paper's four hand-action schemes.
//
// How a trainer uses it:
//
//   PolicyConfig cfg = PolicyConfig::small();          // or ::rise_default(), then edit fields
//   cfg.hand = HandScheme::kCode;
//   Rng init(233);
//   Policy policy(cfg, init);
//   Batch batch;                                       // filled by the data loader, see below
//   Rng rng(1);
//   LossTerms l = policy.compute_loss(batch, rng);     // training mode (policy.train())
//   l.total.backward(); optimiser.step(); ...
//   policy.eval();
//   Prediction p = policy.predict(batch.clouds, rng);  // no grad, encoder once + N DDIM steps
//   policy.save("run/policy.safetensors");             // + run/policy.json (the config)
//   auto again = Policy::load("run/policy.safetensors");
//
// Action layout (all normalised by the data loader; chunk of `horizon` steps):
//   arm  [B, H, 9]: TCP xyz normalised to [-1, 1], then the 6-D rotation (first two columns of
//                   the rotation matrix, column-major: r00 r10 r20 r01 r11 r21), in the cloud frame.
//   hand, by scheme:
//     raw       (RISE)      hand [B, H, hand_dim]  the 6 hand joints, normalised to [-1, 1];
//                           one diffusion over arm ⊕ hand (9 + 6 = 15 dims).
//     separate  (RISE-S)    hand [B, H, hand_dim]  as raw; two diffusion heads (arm 9, hand 6)
//                           on the same readout; loss = arm loss + hand loss.
//     classify  (DQ-RISE-C) hand_class [B, H] int64 code indices in [0, num_codes); the arm by
//                           diffusion, the codes by an MLP over readout ⊕ the flattened arm chunk
//                           (ground truth in training, the sampled chunk at inference), or over
//                           the readout alone when classify_use_arm = false;
//                           loss = arm loss + classify_weight · cross-entropy.
//     code      (DQ-RISE)   hand [B, H, 1]  the re-indexed code, normalised to [-1, 1];
//                           one diffusion over arm ⊕ code (10 dims).
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "nn/layers.h"
#include "policy/diffusion.h"
#include "policy/encoder.h"
#include "policy/transformer.h"
#include "policy/unet1d.h"

namespace dq::policy {

enum class HandScheme { kRaw, kSeparate, kClassify, kCode };
// The action's sizes (their meaning and encoding: policy/codec.h). kHandDim is the hand's
// joint count, episode::kHandDof (checked where the codec is built).
inline constexpr int kArmDim = 9;   // xyz + 6-D rotation
inline constexpr int kHandDim = 6;  // hand joints (raw, separate)
// "raw", "separate", "classify", "code"; parse throws dq::UsageError on anything else.
HandScheme parse_hand_scheme(const std::string& s);
const char* hand_scheme_name(HandScheme h);

struct PolicyConfig {
  std::string name = "default";
  EncoderConfig encoder;
  TransformerConfig transformer;
  UnetConfig unet;
  DiffusionConfig diffusion;
  HandScheme hand = HandScheme::kCode;
  int horizon = 20;
  int arm_dim = kArmDim;
  int hand_dim = kHandDim;  // raw / separate
  int num_codes = 16;  // classify: K
  bool classify_use_arm = true;
  std::vector<int> classify_hidden = {512, 512};
  double classify_weight = 1.0;

  // The RISE sizes (RISE's published configuration): planes 64/128/256/512, d 512, 8 heads, 4 + 1 layers, FFN 2048,
  // UNet 256/512. Named rise_default because `default` is a C++ keyword.
  static PolicyConfig rise_default();
  // The CPU budget: planes 32/64/128/256 (conv1 32), d 256, 2 + 1 layers, FFN 1024, UNet 128/256.
  static PolicyConfig small();
  // "default" or "small"; throws dq::UsageError otherwise.
  static PolicyConfig by_name(const std::string& name);

  // Dimension of the (first) diffusion head's sample and of the hand output.
  int diffusion_dim() const;
  // Every field, as JSON text; from_json accepts exactly that (missing fields keep defaults,
  // unknown fields throw dq::Error).
  std::string to_json() const;
  static PolicyConfig from_json(const std::string& text);
  void validate() const;  // throws dq::Error naming the bad field
};

// One point cloud, already voxelised: n sites with integer voxel coordinates (x, y, z) —
// distinct, within ±(pos_max/2) for the positional encoding to distinguish them — and n rows
// of in_channels features (xyz in the normalised frame + ImageNet-normalised rgb for RISE).
struct Cloud {
  std::vector<int32_t> coords;  // 3·n
  std::vector<float> feats;     // in_channels·n
  int64_t size() const { return static_cast<int64_t>(coords.size() / 3); }
};

struct Batch {
  std::vector<Cloud> clouds;  // B clouds
  Tensor arm;                 // [B, H, arm_dim]
  Tensor hand;                // [B, H, hand_dim] (raw, separate) or [B, H, 1] (code); undefined for classify
  IndexTensor hand_class;     // [B, H] for classify
  // One seed per sample for its training randomness (policy/sample_streams.h); empty: drawn
  // from the rng given to compute_loss.
  std::vector<uint64_t> seeds;
  int64_t size() const { return static_cast<int64_t>(clouds.size()); }
};

struct LossTerms {
  ag::Var total;        // what to backpropagate
  double arm = 0;       // diffusion loss of the first head (arm, or arm ⊕ hand for raw / code)
  double hand = 0;      // separate: hand diffusion loss; classify: cross-entropy; else 0
  int64_t tokens = 0;   // tokens used in the batch
  int64_t dropped_sites = 0;  // coarsest sites beyond max_tokens, summed over the batch
};

struct Prediction {
  Tensor arm;             // [B, H, arm_dim]
  Tensor hand;            // [B, H, hand_dim] (raw, separate), [B, H, 1] (code); classify: [B, H, K] probabilities
  IndexTensor hand_class; // classify: argmax code per step
};

// The diffusion head: a ConditionalUnet1D plus its noise scheduler.
class DiffusionHead : public nn::Module {
 public:
  DiffusionHead(int64_t action_dim, int64_t cond_dim, const PolicyConfig& c, Rng& rng);
  // Epsilon-prediction MSE for clean actions [B, H, A] given the condition [B, cond]; sample
  // b's noise and timestep come from its stream (one call of rnd).
  ag::Var loss(const ag::Var& cond, const Tensor& actions, SampleStreams& rnd) const;
  // DDIM sampling from N(0, I) with inference_steps() steps.
  Tensor sample(const ag::Var& cond, int64_t horizon, Rng& rng) const;
  // DDIM steps used by sample(): the config's num_inference_steps unless set here (deployment
  // trades latency against accuracy; the trained weights do not depend on it). Throws
  // dq::UsageError outside [1, num_train_timesteps]; 0 restores the config's value.
  void set_inference_steps(int n);
  int inference_steps() const { return steps_ > 0 ? steps_ : sched_.config().num_inference_steps; }
  const NoiseScheduler& scheduler() const { return sched_; }
  const ConditionalUnet1D& model() const { return model_; }
  void prepare_inference() { model_.prepare_inference(); }
  void clear_inference() { model_.clear_inference(); }

 private:
  ConditionalUnet1D model_;
  NoiseScheduler sched_;
  int64_t dim_;
  int steps_ = 0;
};

class Policy : public nn::Module {
 public:
  Policy(const PolicyConfig& c, Rng& rng);
  const PolicyConfig& config() const { return c_; }

  // Observation → readout feature [B, d]; tokens/dropped reported through the pointers.
  // rnd: the per-sample dropout streams in training mode (nullptr: no dropout).
  ag::Var readout(const std::vector<Cloud>& clouds, SampleStreams* rnd = nullptr, int64_t* tokens = nullptr,
                  int64_t* dropped = nullptr);
  // Training loss (uses the current train()/eval() mode for dropout and batch norm). The
  // randomness is per sample, from batch.seeds (or, when empty, one seed per sample from rng).
  // In training mode the encoder's batch norm is synchronised across processes while a
  // BatchNormSync (policy/sparse.h) is alive on this thread.
  LossTerms compute_loss(const Batch& batch, Rng& rng);
  // Inference without gradient recording; sets nothing (call eval() first for deploy).
  Prediction predict(const std::vector<Cloud>& clouds, Rng& rng);
  // For deployment: splits the UNet's FiLM weights so that sampling computes the observation's
  // FiLM terms once per prediction and each diffusion step's once (ConditionalUnet1D::
  // begin_sampling), and keeps half-precision copies of the UNet weights that predict() uses
  // for batch-1 sampling (memory-bound; about 2x faster for `default`, outputs within ~1e-3 of
  // float). Returns whether half precision is used (false when the build lacks F16C /
  // AVX-512). compute_loss() drops all of it; call again after changing or loading weights.
  bool prepare_inference();
  void clear_inference_cache();
  // DDIM steps of predict() (every diffusion head); see DiffusionHead::set_inference_steps.
  void set_inference_steps(int n);
  int inference_steps() const { return head_->inference_steps(); }

  // Weights to `path` (safetensors; the config JSON also in its metadata as "dq_policy_config")
  // and the config to the same path with the extension replaced by ".json".
  void save(const std::string& path) const;
  // Reads the config from the ".json" next to `path`, builds the policy, loads the weights;
  // throws dq::Error when the files disagree or do not match.
  static std::unique_ptr<Policy> load(const std::string& path);

 private:
  PolicyConfig c_;
  SparseEncoder encoder_;
  Transformer transformer_;
  Var readout_embed_;
  std::unique_ptr<DiffusionHead> head_, hand_head_;
  std::unique_ptr<nn::MLP> classifier_;
};

// The ".json" path next to a weights path.
std::string config_path_for(const std::string& weights_path);

}  // namespace dq::policy
