// DDPM/DDIM numerics against values computed independently with numpy from the published
// formulas (Nichol & Dhariwal cosine betas; DDIM eq. 12 with eta = 0; DDPM posterior mean
// and "fixed_small" variance as in diffusers). The reference numbers were produced by this
// script with Debian's python3 + numpy (float64):
//
//   T=100; ab=lambda t: cos((t+0.008)/1.008*pi/2)**2
//   betas=[min(1-ab((i+1)/T)/ab(i/T),0.999) for i in range(T)]; acp=cumprod(1-betas)
//   x=[0.9,-0.3,1.7,-2.2,0.05,0.4]; e=[-0.5,1.1,0.2,0.7,-1.3,0.0]; z=[0.3,-0.8,1.2,0.1,-0.4,2.0]
//   ddim(eps,t,x,n): pt=t-T//n; at=acp[t]; ap=acp[pt] if pt>=0 else 1
//                    x0=clip((x-sqrt(1-at)*eps)/sqrt(at),-1,1); return sqrt(ap)*x0+sqrt(1-ap)*eps
//   ddim_x0(o,t,x,n): (prediction_type "sample": o is the predicted x0)
//                    eps=(x-sqrt(at)*o)/sqrt(1-at); x0=clip(o,-1,1); return sqrt(ap)*x0+sqrt(1-ap)*eps
//   ddpm(eps,t,x,n,z): a=at/ap; b=1-a; m=sqrt(ap)*b/(1-at)*x0+sqrt(a)*(1-ap)/(1-at)*x
//                      v=max((1-ap)/(1-at)*b,1e-20); return m+(sqrt(v)*z if t>0 else 0)
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "policy/diffusion.h"

namespace dq::policy {
namespace {

const std::vector<float> kX = {0.9f, -0.3f, 1.7f, -2.2f, 0.05f, 0.4f};
const std::vector<float> kE = {-0.5f, 1.1f, 0.2f, 0.7f, -1.3f, 0.0f};
const std::vector<float> kZ = {0.3f, -0.8f, 1.2f, 0.1f, -0.4f, 2.0f};

Tensor t6(const std::vector<float>& v) { return Tensor::from(Shape{1, 6}, v); }

void expect_near(const Tensor& a, const std::vector<double>& ref, double tol = 2e-6) {
  ASSERT_EQ(a.numel(), static_cast<int64_t>(ref.size()));
  for (size_t i = 0; i < ref.size(); ++i) EXPECT_NEAR(a[i], ref[i], tol) << "element " << i;
}

TEST(Diffusion, SquaredcosCapV2Betas) {
  NoiseScheduler s;
  ASSERT_EQ(s.betas().size(), 100u);
  EXPECT_NEAR(s.betas()[0], 0.0006312815983416931, 1e-15);
  EXPECT_NEAR(s.betas()[1], 0.0011169370373218523, 1e-15);
  EXPECT_NEAR(s.betas()[50], 0.03154633936072582, 1e-15);
  EXPECT_NEAR(s.betas()[98], 0.7499392803846627, 1e-13);
  EXPECT_EQ(s.betas()[99], 0.999);  // capped
  EXPECT_NEAR(s.alphas_cumprod()[0], 0.9993687184016583, 1e-15);
  EXPECT_NEAR(s.alphas_cumprod()[50], 0.4782646329454781, 1e-14);
  EXPECT_NEAR(s.alphas_cumprod()[95], 0.0038809998422168644, 1e-15);
  EXPECT_NEAR(s.alphas_cumprod()[99], 2.4285722793500615e-07, 1e-18);
}

TEST(Diffusion, LeadingTimesteps) {
  NoiseScheduler s;
  std::vector<int> ts = s.timesteps(20);
  ASSERT_EQ(ts.size(), 20u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(ts[i], 95 - 5 * i);
  EXPECT_EQ(s.timesteps(7), (std::vector<int>{84, 70, 56, 42, 28, 14, 0}));
  EXPECT_EQ(s.timesteps(100).front(), 99);
  EXPECT_THROW(s.timesteps(0), Error);
  EXPECT_THROW(s.timesteps(101), Error);
}

TEST(Diffusion, AddNoise) {
  NoiseScheduler s;
  expect_near(s.add_noise(t6(kX), t6(kE), {37}), {0.45631442146689905, 0.37837082381700127, 1.5123914070983648,
                                                   -1.4122489983759972, -0.697738005311759, 0.329110131200995});
  // Per-row timesteps.
  Tensor x = Tensor::from(Shape{2, 3}, kX), e = Tensor::from(Shape{2, 3}, kE);
  Tensor y = s.add_noise(x, e, {0, 99});
  double a0 = std::sqrt(s.alphas_cumprod()[0]), b0 = std::sqrt(1 - s.alphas_cumprod()[0]);
  double a1 = std::sqrt(s.alphas_cumprod()[99]), b1 = std::sqrt(1 - s.alphas_cumprod()[99]);
  EXPECT_NEAR(y[0], a0 * kX[0] + b0 * kE[0], 1e-6);
  EXPECT_NEAR(y[5], a1 * kX[5] + b1 * kE[5], 1e-6);
  EXPECT_THROW(s.add_noise(x, e, {0}), Error);
  EXPECT_THROW(s.add_noise(x, e, {0, 100}), Error);
}

TEST(Diffusion, DdimStep) {
  NoiseScheduler s;
  expect_near(s.ddim_step(t6(kE), 95, t6(kX), 20), {-0.3552885926546525, 0.9493963476084182, 0.3378371214580742,
                                                    0.5533245109725743, -1.14743226592634, 0.1398012031401523});
  // Last step: alpha_prev = 1 (set_alpha_to_one), the clipped x0 prediction is returned.
  expect_near(s.ddim_step(t6(kE), 0, t6(kX), 20), {0.9128508373931754, -0.327741314524861, 1., -1.,
                                                   0.08268901738601435, 0.4001263161286012});
  expect_near(s.ddim_step(t6(kE), 84, t6(kX), 7), {-0.01307429898742563, 0.5528317502585097, 0.6166427274955057,
                                                   0.1929934494111203, -0.7327509006822045, 0.4367235770718111});
}

TEST(Diffusion, DdimStepFromPredictedSample) {
  const std::vector<float> o = {0.5f, -1.4f, 0.2f, 0.7f, -0.3f, 1.0f};
  DiffusionConfig c;
  c.prediction_type = "sample";
  NoiseScheduler s(c);
  expect_near(s.ddim_step_output(t6(o), 95, t6(kX), 20), {0.9318936161351575, -0.3509048898023841, 1.7021803520940608,
                                                          -2.1280379325707734, 0.026206751458904443, 0.47483792787031764});
  // Last step: the clipped x0 itself.
  expect_near(s.ddim_step_output(t6(o), 0, t6(kX), 20), {0.5, -1.0, 0.2, 0.7, -0.3, 1.0});
  expect_near(s.ddim_step_output(t6(o), 84, t6(kX), 7), {0.9435289035434871, -0.4142498942939598, 1.6165745120618844,
                                                         -1.878689243419666, -0.02051574445426478, 0.5924099482046717});
  // Under epsilon prediction the output is the noise: ddim_step_output == ddim_step.
  NoiseScheduler e;
  expect_near(e.ddim_step_output(t6(kE), 95, t6(kX), 20), {-0.3552885926546525, 0.9493963476084182, 0.3378371214580742,
                                                           0.5533245109725743, -1.14743226592634, 0.1398012031401523});
  c.prediction_type = "v";
  EXPECT_THROW(NoiseScheduler{c}, Error);
}

TEST(Diffusion, DdpmStep) {
  NoiseScheduler s;
  expect_near(s.ddpm_step(t6(kE), 50, t6(kX), 100, t6(kZ)),
              {0.9542167432504929, -0.4688580813841157, 1.8754359300368693, -2.125370224913595, 0.02025000014719976,
               0.756344669934941});
  // t = 0 adds no noise.
  expect_near(s.ddpm_step(t6(kE), 0, t6(kX), 100, t6(kZ)),
              {0.9128508373931754, -0.327741314524861, 1., -1., 0.08268901738601435, 0.4001263161286012});
  expect_near(s.ddpm_step(t6(kE), 60, t6(kX), 10, t6(kZ)),
              {1.0507466695269336, -0.9153003558185291, 2.0088587542248804, -1.6833434377734027, 0.15992623773971212,
               1.4769798420257736});
}

// With an oracle noise prediction, the 20-step DDIM chain from pure noise lands on x0.
TEST(Diffusion, DdimChainWithOracleRecoversSample) {
  NoiseScheduler s;
  Rng rng(5);
  Tensor x0 = Tensor::from(Shape{1, 6}, {0.5f, -0.25f, 0.9f, -0.9f, 0.0f, 0.3f});
  Tensor x = NoiseScheduler::randn(x0.shape(), rng);
  for (int t : s.timesteps(20)) {
    double a = s.alphas_cumprod()[t];
    Tensor eps(x.shape());
    for (int64_t i = 0; i < x.numel(); ++i) eps[i] = float((x[i] - std::sqrt(a) * x0[i]) / std::sqrt(1 - a));
    x = s.ddim_step(eps, t, x, 20);
  }
  for (int64_t i = 0; i < x.numel(); ++i) EXPECT_NEAR(x[i], x0[i], 1e-4);
}

TEST(Diffusion, BadConfig) {
  DiffusionConfig c;
  c.num_inference_steps = 0;
  EXPECT_THROW(NoiseScheduler{c}, Error);
  c = {};
  c.num_train_timesteps = 0;
  EXPECT_THROW(NoiseScheduler{c}, Error);
}

}  // namespace
}  // namespace dq::policy
