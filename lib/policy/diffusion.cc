#include "policy/diffusion.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::policy {

NoiseScheduler::NoiseScheduler(const DiffusionConfig& c) : c_(c) {
  if (c.num_train_timesteps < 1)
    throw Error(fmt::format("diffusion: num_train_timesteps must be >= 1, got {}", c.num_train_timesteps));
  if (c.prediction_type != "epsilon" && c.prediction_type != "sample")
    throw Error(fmt::format("diffusion: prediction_type must be 'epsilon' or 'sample', got '{}'", c.prediction_type));
  if (c.num_inference_steps < 1 || c.num_inference_steps > c.num_train_timesteps)
    throw Error(fmt::format("diffusion: num_inference_steps must be in [1, {}], got {}", c.num_train_timesteps,
                            c.num_inference_steps));
  const int T = c.num_train_timesteps;
  auto alpha_bar = [](double t) {
    double v = std::cos((t + 0.008) / 1.008 * std::numbers::pi / 2);
    return v * v;
  };
  betas_.resize(T);
  acp_.resize(T);
  double prod = 1;
  for (int i = 0; i < T; ++i) {
    double t1 = double(i) / T, t2 = double(i + 1) / T;
    betas_[i] = std::min(1 - alpha_bar(t2) / alpha_bar(t1), c.max_beta);
    prod *= 1 - betas_[i];
    acp_[i] = prod;
  }
}

void NoiseScheduler::check_t(int t, const char* what) const {
  if (t < 0 || t >= c_.num_train_timesteps)
    throw Error(fmt::format("diffusion: {}: timestep {} outside [0, {})", what, t, c_.num_train_timesteps));
}

Tensor NoiseScheduler::add_noise(const Tensor& x0, const Tensor& noise, const std::vector<int>& timesteps) const {
  check_same_shape(x0.shape(), noise.shape(), "add_noise");
  if (x0.dim() < 1 || static_cast<int64_t>(timesteps.size()) != x0.size(0))
    throw Error(fmt::format("diffusion: add_noise: {} timesteps for a sample of shape {}", timesteps.size(),
                            x0.shape().str()));
  Tensor out(x0.shape());
  int64_t B = x0.size(0), row = B ? x0.numel() / B : 0;
  for (int64_t b = 0; b < B; ++b) {
    check_t(timesteps[b], "add_noise");
    double a = std::sqrt(acp_[timesteps[b]]), s = std::sqrt(1 - acp_[timesteps[b]]);
    for (int64_t i = b * row; i < (b + 1) * row; ++i) out[i] = static_cast<float>(a * x0[i] + s * noise[i]);
  }
  return out;
}

std::vector<int> NoiseScheduler::timesteps(int n) const {
  if (n < 1 || n > c_.num_train_timesteps)
    throw Error(fmt::format("diffusion: num_inference_steps must be in [1, {}], got {}", c_.num_train_timesteps, n));
  int ratio = c_.num_train_timesteps / n;
  std::vector<int> ts(n);
  for (int i = 0; i < n; ++i) ts[i] = (n - 1 - i) * ratio + c_.steps_offset;
  return ts;
}

double NoiseScheduler::acp_prev(int prev_t, bool ddim) const {
  if (prev_t >= 0) return acp_[prev_t];
  if (!ddim) return 1.0;  // DDPM: "one"
  return c_.set_alpha_to_one ? 1.0 : acp_[0];
}

// One DDIM step (eta = 0) from the network's output: the noise (sample = false) or the clean
// sample x0 (sample = true); the other is derived from x_t. x0 is clipped, the noise is not.
Tensor NoiseScheduler::ddim(const Tensor& out, int t, const Tensor& x, int n, bool sample, const char* what) const {
  check_same_shape(out.shape(), x.shape(), what);
  check_t(t, what);
  int prev_t = t - c_.num_train_timesteps / n;
  double at = acp_[t], ap = acp_prev(prev_t, true);
  double sa = std::sqrt(at), sb = std::sqrt(1 - at), sap = std::sqrt(ap), dir = std::sqrt(1 - ap);
  double r = c_.clip_sample_range;
  Tensor res(x.shape());
  for (int64_t i = 0; i < x.numel(); ++i) {
    double x0 = sample ? out[i] : (x[i] - sb * out[i]) / sa;
    double eps = sample ? (x[i] - sa * x0) / sb : out[i];
    if (c_.clip_sample) x0 = std::clamp(x0, -r, r);
    res[i] = static_cast<float>(sap * x0 + dir * eps);
  }
  return res;
}

Tensor NoiseScheduler::ddim_step(const Tensor& eps, int t, const Tensor& x, int n) const {
  return ddim(eps, t, x, n, false, "ddim_step");
}

Tensor NoiseScheduler::ddim_step_output(const Tensor& out, int t, const Tensor& x, int n) const {
  return ddim(out, t, x, n, c_.predicts_sample(), "ddim_step_output");
}

Tensor NoiseScheduler::ddpm_step(const Tensor& eps, int t, const Tensor& x, int n, const Tensor& noise) const {
  check_same_shape(eps.shape(), x.shape(), "ddpm_step");
  check_t(t, "ddpm_step");
  int prev_t = t - c_.num_train_timesteps / n;
  double at = acp_[t], ap = acp_prev(prev_t, false);
  double alpha_t = at / ap, beta_t = 1 - alpha_t;
  double c0 = std::sqrt(ap) * beta_t / (1 - at);
  double ct = std::sqrt(alpha_t) * (1 - ap) / (1 - at);
  double var = std::max((1 - ap) / (1 - at) * beta_t, 1e-20);
  double sd = t > 0 ? std::sqrt(var) : 0.0;
  if (t > 0) check_same_shape(noise.shape(), x.shape(), "ddpm_step noise");
  double sa = std::sqrt(at), sb = std::sqrt(1 - at), r = c_.clip_sample_range;
  Tensor out(x.shape());
  for (int64_t i = 0; i < x.numel(); ++i) {
    double x0 = (x[i] - sb * eps[i]) / sa;
    if (c_.clip_sample) x0 = std::clamp(x0, -r, r);
    double v = c0 * x0 + ct * x[i];
    if (t > 0) v += sd * noise[i];
    out[i] = static_cast<float>(v);
  }
  return out;
}

Tensor NoiseScheduler::randn(const Shape& s, Rng& rng) {
  Tensor t(s);
  for (int64_t i = 0; i < t.numel(); ++i) t[i] = static_cast<float>(rng.normal());
  return t;
}

}  // namespace dq::policy
