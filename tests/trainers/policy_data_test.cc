// The policy's training samples: action chunks with end padding, normalisation, encoding,
// augmentation consistency, and the refusal without re-indexed hand codes.
#include "trainers/policy_data.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/geometry.h"
#include "data_formats/npy.h"
#include "tests/perception/scene.h"
#include "tests/testing/testing.h"

namespace dq::trainers {
namespace {

namespace stdfs = std::filesystem;

// A 6-frame episode over a rendered plane; action_tcp x = 0.3 + 0.01 i, hand joint j = 0.1 i.
void write_episode(const stdfs::path& dir, uint64_t seed) {
  episode::Meta m;
  m.task = "t";
  m.cameras = {perception::testing::look_at_camera("a", {1.0, -0.6, 0.7}, {0.3, 0, 0}, 40, 30),
               perception::testing::look_at_camera("b", {-0.4, 0.7, 0.9}, {0.3, 0, 0}, 40, 30)};
  episode::Writer w(dir, m);
  std::vector<episode::CameraFrame> imgs(2);
  for (int c = 0; c < 2; ++c) perception::testing::render_plane(m.cameras[c], &imgs[c].depth, &imgs[c].color);
  for (int i = 0; i < 6; ++i) {
    episode::Frame f;
    f.t = 0.1 * i;
    f.joints.assign(7, 0.0);
    f.action_tcp = {0.3 + 0.01 * i, 0.0, 0.2, 1, 0, 0, 0};
    f.tcp = f.action_tcp;
    for (int j = 0; j < 6; ++j) f.action_hand[j] = 0.1 * i * (j + 1) + 0.01 * static_cast<double>(seed);
    w.append(f, imgs);
  }
  episode::Annotations a;
  a.outcome = "success";
  w.close(a);
}

PolicyDataConfig config(const stdfs::path& ds, HandScheme scheme) {
  PolicyDataConfig c;
  c.dataset = ds.string();
  c.hand = scheme;
  c.horizon = 4;
  c.cloud.voxel_size = 0.02f;
  c.cloud.workspace.min = {-0.2f, -0.4f, -0.02f};
  c.cloud.workspace.max = {0.8f, 0.4f, 0.3f};
  return c;
}

TEST(PolicyData, ChunksPaddingNormalisationAndEncoding) {
  dq::testing::TempDir tmp;
  write_episode(tmp / "ds" / "ep_000000", 0);
  auto data = PolicyDataset::open(config(tmp / "ds", HandScheme::kRaw));
  ASSERT_EQ(data.size(), 5u);  // every frame but the last observes
  Sample s = data.sample(3);   // actions of frames 3, 4, 5, 5 (padded)
  EXPECT_NEAR(s.pos(0, 0), 0.33, 1e-12);
  EXPECT_NEAR(s.pos(2, 0), 0.35, 1e-12);
  EXPECT_NEAR(s.pos(3, 0), 0.35, 1e-12);
  EXPECT_GT(s.cloud.size(), 50);
  Normalization n = data.compute_normalization();
  EXPECT_NEAR(n.xyz_min[0], 0.30, 1e-12);
  EXPECT_NEAR(n.xyz_max[0], 0.35, 1e-12);
  EXPECT_NEAR(n.xyz_max[1] - n.xyz_min[1], 0.01, 1e-12);  // degenerate axis widened
  EncodedSample e = encode(s, n, HandScheme::kRaw, 0.02f);
  ASSERT_EQ(e.action.cols(), 15);
  EXPECT_NEAR(e.action(0, 0), (0.33 - 0.30) / 0.05 * 2 - 1, 1e-6);
  EXPECT_NEAR(e.action(3, 0), 1.0, 1e-6);
  EXPECT_NEAR(e.action(0, 3), 1.0, 1e-6);  // identity rotation: 6-D = (1 0 0, 0 1 0)
  EXPECT_NEAR(e.action(0, 7), 1.0, 1e-6);
  EXPECT_NEAR(e.action(3, 9), 1.0, 1e-6);  // hand joint 0 at its max
  EXPECT_EQ(static_cast<int64_t>(e.coords.size()), 3 * e.feats.rows());
  auto round_trip = Normalization::from_json(n.to_json(), "n");
  EXPECT_EQ(round_trip.xyz_max, n.xyz_max);
}

TEST(PolicyData, AugmentationMovesCloudAndActionsTogether) {
  dq::testing::TempDir tmp;
  write_episode(tmp / "ds" / "ep_000000", 0);
  auto data = PolicyDataset::open(config(tmp / "ds", HandScheme::kRaw));
  Sample a = data.sample(1), b = a;
  AugmentConfig cfg;
  cfg.enabled = true;
  cfg.jitter_prob = 1.0;
  Rng rng(4);
  augment(b, cfg, rng);
  // The rigid transform maps cloud point 0 and action 0 alike: their offset keeps its length,
  // and the action rotation stays a rotation.
  double d0 = (a.cloud.xyz.row(0).cast<double>() - a.pos.row(0)).norm();
  double d1 = (b.cloud.xyz.row(0).cast<double>() - b.pos.row(0)).norm();
  EXPECT_NEAR(d0, d1, 1e-5);
  EXPECT_NEAR(b.rot[0].determinant(), 1.0, 1e-9);
  EXPECT_GT((b.pos - a.pos).norm(), 1e-3);
  EXPECT_LE(b.cloud.rgb.maxCoeff(), 1.0f);
  EXPECT_GE(b.cloud.rgb.minCoeff(), 0.0f);
}

TEST(PolicyData, AugmentationAxesRestrictTheTransform) {
  dq::testing::TempDir tmp;
  write_episode(tmp / "ds" / "ep_000000", 0);
  auto data = PolicyDataset::open(config(tmp / "ds", HandScheme::kRaw));
  const Sample a = data.sample(1);
  AugmentConfig cfg;
  cfg.enabled = true;
  cfg.jitter_prob = 0;
  cfg.translation = 0.1;
  cfg.rotation_deg = 20;
  cfg.translation_axes = {1, 1, 0};  // along the table
  cfg.rotation_axes = {0, 0, 1};     // about the vertical
  double moved = 0;
  for (uint64_t seed = 0; seed < 8; ++seed) {
    Sample b = a;
    Rng rng(seed);
    augment(b, cfg, rng);
    // Heights are kept (points and actions), the action's z axis stays vertical-relative.
    for (int64_t i = 0; i < a.cloud.size(); ++i) ASSERT_NEAR(b.cloud.xyz(i, 2), a.cloud.xyz(i, 2), 1e-5);
    for (int h = 0; h < a.pos.rows(); ++h) {
      ASSERT_NEAR(b.pos(h, 2), a.pos(h, 2), 1e-9);
      ASSERT_NEAR((b.rot[h].transpose() * Eigen::Vector3d::UnitZ()).z(), (a.rot[h].transpose() * Eigen::Vector3d::UnitZ()).z(), 1e-9);
    }
    moved += (b.pos - a.pos).norm();
  }
  EXPECT_GT(moved, 1e-2);  // but the transform does move things along the table
  // All factors zero: nothing moves.
  cfg.translation_axes = {0, 0, 0};
  cfg.rotation_axes = {0, 0, 0};
  Sample c = a;
  Rng rng(3);
  augment(c, cfg, rng);
  EXPECT_NEAR((c.pos - a.pos).norm(), 0.0, 1e-12);
}

TEST(PolicyData, CodeSchemesNeedReindexOutput) {
  dq::testing::TempDir tmp;
  write_episode(tmp / "ds" / "ep_000000", 0);
  auto cfg = config(tmp / "ds", HandScheme::kCode);
  try {
    PolicyDataset::open(cfg);
    FAIL() << "opened without hand codes";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dq reindex"), std::string::npos) << e.what();
  }
  auto ep = episode::Episode::open(tmp / "ds" / "ep_000000");
  episode::write_derived(ep, "hand_index", npy::serialize(npy::from_int32({0, 1, 2, 3, 3, 15}, {6})), {{"num_states", 16}});
  auto data = PolicyDataset::open(cfg);
  Normalization n = data.compute_normalization();
  EXPECT_EQ(n.num_codes, 16);
  EncodedSample e = encode(data.sample(2), n, HandScheme::kCode, 0.02f);
  ASSERT_EQ(e.action.cols(), 10);
  EXPECT_NEAR(e.action(0, 9), -1.0 + 2.0 * 2 / 15, 1e-6);  // index 2 of 16 scaled to [-1, 1]
  EXPECT_EQ(e.hand_class, (std::vector<int>{2, 3, 3, 15}));
}

}  // namespace
}  // namespace dq::trainers
