// The residual VQ-VAE and its trainer: a known mixture of 16 hand poses is recovered
// (one code per cluster, decoded states on the cluster centres); normalisation of
// constant joints; code bookkeeping; k-means.
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "core/error.h"
#include "quant/kmeans.h"
#include "quant/rvq.h"
#include "trainers/quantizer_trainer.h"

namespace dq::quant {
namespace {

struct Mixture {
  Eigen::MatrixXd centers, x;
  std::vector<int> label;
};

// K clusters in 6-D joint space (radians, like ROHand joint ranges), isotropic noise.
Mixture make_mixture(int k, int per, double noise, uint64_t seed) {
  Rng rng(seed);
  Mixture m;
  m.centers.resize(k, 6);
  for (int c = 0; c < k; ++c)
    for (int j = 0; j < 6; ++j) m.centers(c, j) = rng.uniform(0.0, 1.5);
  m.x.resize(k * per, 6);
  for (int i = 0; i < k * per; ++i) {
    int c = i % k;
    m.label.push_back(c);
    for (int j = 0; j < 6; ++j) m.x(i, j) = m.centers(c, j) + noise * rng.normal();
  }
  return m;
}

TEST(Rvq, RecoversAKnownMixture) {
  Mixture mx = make_mixture(16, 150, 0.02, 11);
  Normalizer norm = Normalizer::fit(mx.x);
  Eigen::MatrixXd z = norm.apply(mx.x);
  RvqConfig cfg;
  Rng rng(5);
  ResidualVQVAE model(cfg, rng);
  trainers::QuantizerTrainOptions opt;
  opt.epochs = 150;
  opt.lr = 3e-3;
  auto st = trainers::train_quantizer(model, z, opt, rng);
  ASSERT_EQ(st.epoch_loss.size(), static_cast<size_t>(opt.epochs));
  EXPECT_LT(st.epoch_loss.back(), st.epoch_loss.front());

  auto codes = model.encode_combined(to_tensor(z));
  // Each cluster is (almost) entirely one code, and different clusters get different codes.
  std::map<int, std::map<int64_t, int>> counts;
  for (size_t i = 0; i < codes.size(); ++i) ++counts[mx.label[i]][codes[i]];
  std::set<int64_t> majority;
  int agree = 0;
  for (auto& [c, byc] : counts) {
    auto best = std::max_element(byc.begin(), byc.end(), [](auto& a, auto& b) { return a.second < b.second; });
    majority.insert(best->first);
    agree += best->second;
  }
  EXPECT_EQ(majority.size(), 16u) << "clusters merged into one code";
  EXPECT_GT(agree, 0.97 * codes.size());
  // Decoded states sit on the centres.
  Eigen::MatrixXd cb = norm.invert(to_matrix(model.decode_all()));
  for (int c = 0; c < 16; ++c) {
    double best = 1e9;
    for (int k = 0; k < 16; ++k) best = std::min(best, (cb.row(k) - mx.centers.row(c)).norm());
    EXPECT_LT(best, 0.1) << "cluster " << c;
  }
}

TEST(Rvq, ConstantJointIsReproducedExactly) {
  Eigen::MatrixXd x(4, 3);
  x << 0, 0.5, 1, 1, 0.5, 2, 2, 0.5, 3, 3, 0.5, 4;
  Normalizer n = Normalizer::fit(x);
  EXPECT_FALSE(n.constant[0]);
  EXPECT_TRUE(n.constant[1]);
  EXPECT_EQ(n.scale[1], 1.0);
  Eigen::MatrixXd z = n.apply(x);
  EXPECT_EQ(z.col(1).norm(), 0.0);
  Eigen::MatrixXd back = n.invert(z + Eigen::MatrixXd::Constant(4, 3, 0.01));
  EXPECT_EQ(back(2, 1), 0.5);  // constant joints ignore the decoder
  EXPECT_NEAR(back(2, 0), 2 + 0.01 * n.scale[0], 1e-12);
  auto j = n.to_json();
  Normalizer m = Normalizer::from_json(j, "x");
  EXPECT_EQ(m.constant, n.constant);
}

TEST(Rvq, CombinedCodeLayout) {
  RvqConfig cfg;
  cfg.layers = 3;
  cfg.codes = 4;
  Rng rng(1);
  ResidualVQVAE m(cfg, rng);
  EXPECT_EQ(cfg.num_states(), 64);
  int64_t lc[3] = {2, 0, 3};
  EXPECT_EQ(m.combine(lc), 2 * 16 + 0 * 4 + 3);
  EXPECT_EQ(m.split(35), (std::vector<int64_t>{2, 0, 3}));
  auto names = m.named_parameters();
  EXPECT_EQ(names[2].first, "codebooks.2");
  EXPECT_EQ(names[2].second.shape(), (Shape{4, 8}));
}

TEST(Rvq, ConfigValidation) {
  RvqConfig c;
  c.codes = 0;
  EXPECT_THROW(c.validate(), UsageError);
  c = RvqConfig();
  c.activation = "bogus";
  EXPECT_THROW(c.validate(), UsageError);
  c = RvqConfig();
  auto back = RvqConfig::from_json(c.to_json(), "x");
  EXPECT_EQ(back.to_json(), c.to_json());
}

TEST(KMeans, FindsSeparatedClustersAndCountsDistinct) {
  Mixture mx = make_mixture(5, 40, 0.01, 3);
  Rng rng(2);
  auto r = kmeans(mx.x, 5, rng);
  EXPECT_LT(r.mse, 0.0002);  // ~ noise^2 = 1e-4
  EXPECT_THROW(kmeans(mx.x.topRows(3), 5, rng), Error);
  Eigen::MatrixXd d(4, 2);
  d << 1, 2, 1, 2, 3, 4, 1, 2;
  EXPECT_EQ(count_distinct_rows(d), 2);
}

}  // namespace
}  // namespace dq::quant

namespace dq::quant {
namespace {
TEST(Rvq, TrainingIsDeterministicGivenTheSeed) {
  auto run = [] {
    Rng data(2);
    Eigen::MatrixXd x(600, 6);
    for (int i = 0; i < x.rows(); ++i)
      for (int j = 0; j < 6; ++j) x(i, j) = data.uniform(0, 1) + (i % 16) * 0.1 * (j == i % 6);
    Normalizer n = Normalizer::fit(x);
    Rng rng(9);
    RvqConfig cfg;
    ResidualVQVAE m(cfg, rng);
    trainers::QuantizerTrainOptions opt;
    opt.epochs = 5;
    opt.warm_steps = 50;
    trainers::train_quantizer(m, n.apply(x), opt, rng);
    return m.decode_all().vec();
  };
  EXPECT_EQ(run(), run());
}
}  // namespace
}  // namespace dq::quant
