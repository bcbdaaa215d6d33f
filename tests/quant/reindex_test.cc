// PCA against numpy, and the re-index ordering and run-time mapping on constructed cases.
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/rng.h"
#include "quant/pca.h"
#include "quant/reindex.h"

namespace dq::quant {
namespace {

// Reference values from numpy 1.24 (np.cov + np.linalg.eigh, axes oriented so the
// largest-magnitude entry is positive) for this matrix.
TEST(Pca, MatchesNumpy) {
  Eigen::MatrixXd x(8, 3);
  x << 0.1, 0.9, 0.3, 0.4, 0.7, 0.2, 0.8, 0.2, 0.5, 0.3, 0.5, 0.9, 0.9, 0.1, 0.4, 0.2, 0.8, 0.6, 0.6, 0.4, 0.1, 0.5,
      0.3, 0.7;
  Pca p = fit_pca(x);
  EXPECT_NEAR(p.mean[0], 0.475, 1e-15);
  EXPECT_NEAR(p.mean[1], 0.4875, 1e-15);
  EXPECT_NEAR(p.mean[2], 0.4625, 1e-15);
  EXPECT_NEAR(p.variance[0], 0.15782111999157566, 1e-13);
  EXPECT_NEAR(p.variance[1], 0.0750628122167252, 1e-13);
  EXPECT_NEAR(p.variance[2], 0.00175892493455627, 1e-13);
  EXPECT_NEAR(p.components(0, 0), -0.6967812243166149, 1e-12);
  EXPECT_NEAR(p.components(1, 0), 0.7171598443676089, 1e-12);
  EXPECT_NEAR(p.components(2, 0), 0.01332978118598363, 1e-12);
  EXPECT_NEAR(p.explained[0], 0.6726014246216315, 1e-12);
  EXPECT_NEAR(p.explained[1], 0.31990239605301457, 1e-12);
  Eigen::VectorXd proj = p.project(x, 0);
  const double want[8] = {0.5549553054776469, 0.20115599119054228, -0.43213748636411303, 0.1367329915788706,
                          -0.5748645713511338, 0.4175601329650197, -0.15468118510166165, -0.1487211783951709};
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(proj[i], want[i], 1e-12);
  EXPECT_THROW(fit_pca(x.topRows(1)), Error);
}

TEST(Reindex, OrdersCodesAlongPc1) {
  // Raw states spread along the direction (1, 2, 0) (+ small orthogonal noise): PC1 is that
  // direction. Codes at known positions t along it, stored in a shuffled VQ order.
  Rng rng(4);
  Eigen::Vector3d dir(1, 2, 0);
  dir.normalize();
  Eigen::MatrixXd raw(500, 3);
  for (int i = 0; i < 500; ++i)
    raw.row(i) = (rng.uniform(-1, 1) * 2 * dir + 0.01 * Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal())).transpose();
  const double t[6] = {0.5, -1.5, 1.0, -0.2, 1.8, -0.9};  // position of VQ code c along PC1
  Eigen::MatrixXd cb(6, 3);
  for (int c = 0; c < 6; ++c) cb.row(c) = (t[c] * dir).transpose() + Eigen::RowVector3d(0, 0, 0.05 * c);
  Reindexing r = reindex_codes(raw, cb, false);
  EXPECT_EQ(r.order, (std::vector<int>{1, 5, 3, 0, 2, 4}));  // ascending t
  for (int i = 0; i < 6; ++i) EXPECT_EQ(r.order[r.index_of_code[i]], i);
  for (int i = 0; i + 1 < 6; ++i) EXPECT_LT(r.pc1[r.order[i]], r.pc1[r.order[i + 1]]);
  EXPECT_GT(r.pca.explained[0], 0.99);
  // Neighbours along PC1 are closer than in the VQ order.
  EXPECT_LT(mean_neighbour_distance(cb, r.order), mean_neighbour_distance(cb, {0, 1, 2, 3, 4, 5}));
  // Ablation: keep the VQ order.
  Reindexing v = reindex_codes(raw, cb, true);
  EXPECT_EQ(v.order, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_THROW(reindex_codes(raw, Eigen::MatrixXd::Zero(4, 2), false), Error);
}

TEST(Reindex, ScaledValueMapping) {
  EXPECT_EQ(index_to_scaled(0, 16), -1.0);
  EXPECT_EQ(index_to_scaled(15, 16), 1.0);
  EXPECT_NEAR(index_to_scaled(5, 16), -1.0 + 10.0 / 15, 1e-15);
  for (int i = 0; i < 16; ++i) EXPECT_EQ(scaled_to_index(index_to_scaled(i, 16), 16), i);
  EXPECT_EQ(scaled_to_index(-1.0 + 2.0 / 15 * 0.49, 16), 0);  // rounds to nearest
  EXPECT_EQ(scaled_to_index(-1.0 + 2.0 / 15 * 0.51, 16), 1);
  EXPECT_EQ(scaled_to_index(7.0, 16), 15);  // clamped
  EXPECT_EQ(scaled_to_index(-3.0, 16), 0);
  EXPECT_EQ(scaled_to_index(0.3, 1), 0);
}

TEST(HandCodebook, NearestCodeToHandState) {
  Eigen::MatrixXd s(3, 2);
  s << 0, 0, 0.5, 0.5, 1, 1;
  HandCodebook hc(s, {2, 0, 1});
  EXPECT_EQ(hc.nearest_index(0.1), 1);
  EXPECT_EQ(hc.hand_state_for(0.9)[0], 1.0);
  EXPECT_EQ(hc.code(2), 1);
  double out[2];
  hc.hand_state_for(-0.8, out);
  EXPECT_EQ(out[0], 0.0);
  nlohmann::json j = {{"format", "dq.reindex"},
                      {"codes", {{{"index", 0}, {"code", 1}, {"hand_state", {0.1, 0.2}}},
                                 {{"index", 1}, {"code", 0}, {"hand_state", {0.3, 0.4}}}}}};
  HandCodebook h2 = HandCodebook::from_json(j, "x");
  EXPECT_EQ(h2.num_states(), 2);
  EXPECT_EQ(h2.hand_state_for(1.0)[1], 0.4);
  j["codes"][1]["index"] = 5;
  EXPECT_THROW(HandCodebook::from_json(j, "x"), Error);
}

}  // namespace
}  // namespace dq::quant
