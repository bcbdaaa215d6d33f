// dq/policy: the DDPM/DDIM noise schedule used by the RISE action head.
//
// Semantics follow Hugging Face diffusers' DDPMScheduler / DDIMScheduler with the settings
// RISE (policy/diffusion.py) and Diffusion Policy use: `squaredcos_cap_v2` betas (Nichol &
// Dhariwal's cosine schedule, alpha_bar(t) = cos²((t + 0.008) / 1.008 · π/2), beta capped at
// 0.999), 100 training steps, epsilon prediction, clip_sample to [-1, 1], set_alpha_to_one,
// steps_offset 0. set_timesteps uses diffusers' "leading" spacing (the DDIM default, and the
// only behaviour of the diffusers 0.11 Diffusion Policy pins; RISE sets no spacing either):
// step_ratio = T / n (integer division), timesteps = {(n-1)·ratio, ..., ratio, 0}.
// All schedule arithmetic is in double; samples are float tensors of any shape.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/rng.h"
#include "tensor/tensor.h"

namespace dq::policy {

struct DiffusionConfig {
  int num_train_timesteps = 100;
  double max_beta = 0.999;
  bool clip_sample = true;
  double clip_sample_range = 1.0;
  bool set_alpha_to_one = true;  // DDIM: alpha_cumprod "before" t = 0 is 1
  int steps_offset = 0;
  int num_inference_steps = 20;  // DDIM steps at inference
  // What the network predicts (diffusers' prediction_type): "epsilon" (the noise; RISE and
  // Diffusion Policy) or "sample" (the clean action x0; the loss is then the MSE in action
  // space, which weights the high-noise steps — where the action's dependence on the
  // observation is learned — as much as the low-noise ones).
  std::string prediction_type = "epsilon";
  bool predicts_sample() const { return prediction_type == "sample"; }
};

class NoiseScheduler {
 public:
  explicit NoiseScheduler(const DiffusionConfig& c = {});
  const DiffusionConfig& config() const { return c_; }
  const std::vector<double>& betas() const { return betas_; }
  const std::vector<double>& alphas_cumprod() const { return acp_; }

  // sqrt(acp[t_b]) x0_b + sqrt(1 - acp[t_b]) noise_b for each batch row b (dim 0).
  Tensor add_noise(const Tensor& x0, const Tensor& noise, const std::vector<int>& timesteps) const;

  // The descending inference timesteps ("leading" spacing, plus steps_offset).
  std::vector<int> timesteps(int num_inference_steps) const;

  // One DDIM step (eta = 0, deterministic) from x_t to x_{t - T/n} given the predicted
  // noise eps; n = num_inference_steps.
  Tensor ddim_step(const Tensor& eps, int t, const Tensor& x, int num_inference_steps) const;
  // The same step from the network's output under the config's prediction_type: for
  // "sample" the output is x0 (clipped if clip_sample) and the noise is (x - sqrt(acp_t) x0) /
  // sqrt(1 - acp_t) from the unclipped x0 (diffusers' DDIMScheduler.step).
  Tensor ddim_step_output(const Tensor& model_output, int t, const Tensor& x, int num_inference_steps) const;

  // One DDPM ancestral step ("fixed_small" variance) from x_t to x_{t - T/n}; `noise` is
  // the standard normal draw added when t > 0 (same shape as x).
  Tensor ddpm_step(const Tensor& eps, int t, const Tensor& x, int num_inference_steps, const Tensor& noise) const;

  // A standard-normal tensor of shape s from rng.
  static Tensor randn(const Shape& s, Rng& rng);

 private:
  double acp_prev(int prev_t, bool ddim) const;
  Tensor ddim(const Tensor& out, int t, const Tensor& x, int n, bool sample, const char* what) const;
  void check_t(int t, const char* what) const;
  DiffusionConfig c_;
  std::vector<double> betas_, acp_;
};

}  // namespace dq::policy
