#include "perception/cache.h"

#include <gtest/gtest.h>

#include "core/fs.h"
#include "tests/perception/scene.h"
#include "tests/testing/testing.h"

namespace dq::perception {
namespace {

namespace stdfs = std::filesystem;

void write_plane_episode(const stdfs::path& dir, int frames) {
  episode::Meta m;
  m.task = "plane";
  m.cameras = {testing::look_at_camera("a", {1.0, -0.6, 0.7}, {0.3, 0, 0}, 48, 36),
               testing::look_at_camera("b", {-0.4, 0.7, 0.9}, {0.3, 0, 0}, 48, 36)};
  episode::Writer w(dir, m);
  std::vector<episode::CameraFrame> imgs(2);
  for (int c = 0; c < 2; ++c) testing::render_plane(m.cameras[c], &imgs[c].depth, &imgs[c].color);
  for (int i = 0; i < frames; ++i) {
    episode::Frame f;
    f.t = 0.1 * i;
    f.joints.assign(7, 0.0);
    w.append(f, i == 1 ? std::vector<episode::CameraFrame>{} : imgs);  // frame 1 has no images
  }
  w.close({});
}

TEST(CloudCache, BuildsStoresReloadsAndRebuildsWhenStale) {
  dq::testing::TempDir tmp;
  write_plane_episode(tmp / "ep", 3);
  CloudConfig cfg;
  cfg.voxel_size = 0.01f;
  cfg.workspace.min = {-0.2f, -0.4f, -0.02f};
  cfg.workspace.max = {0.8f, 0.4f, 0.3f};
  auto ep = episode::Episode::open(tmp / "ep");
  bool built = false;
  EpisodeClouds a = load_or_build_clouds(ep, cfg, true, &built);
  EXPECT_TRUE(built);
  ASSERT_EQ(a.num_frames(), 3);
  EXPECT_GT(a.frame(0).size(), 100);
  EXPECT_EQ(a.frame(1).size(), 0);  // no images in that frame
  EXPECT_EQ(a.frame(2).size(), a.frame(0).size());
  EXPECT_LT(a.frame(0).xyz.col(2).cwiseAbs().maxCoeff(), 0.004f);
  EXPECT_TRUE(episode::has_derived(ep, cache_name(cfg)));

  EpisodeClouds b = load_or_build_clouds(ep, cfg, true, &built);
  EXPECT_FALSE(built);
  EXPECT_EQ(b.offsets, a.offsets);
  for (int64_t f = 0; f < 3; ++f) {  // the mapped cache reads back what was built
    EXPECT_EQ(b.frame(f).xyz, a.frame(f).xyz);
    EXPECT_EQ(b.frame(f).rgb, a.frame(f).rgb);
  }
  // Damaged on disk (one byte of the data flipped): refused by its hash and rebuilt.
  {
    auto npy_path = tmp / "ep" / "derived" / (cache_name(cfg) + ".npy");
    std::string bytes = fs::read_file(npy_path);
    bytes[bytes.size() - 3] ^= 0x10;
    fs::atomic_write(npy_path, bytes);
    EpisodeClouds c = load_or_build_clouds(ep, cfg, false, &built);
    EXPECT_TRUE(built);
    EXPECT_EQ(c.frame(2).xyz, a.frame(2).xyz);
  }

  CloudConfig other = cfg;
  other.voxel_size = 0.02f;
  EXPECT_NE(cache_name(other), cache_name(cfg));
  load_or_build_clouds(ep, other, true, &built);
  EXPECT_TRUE(built);

  // The episode changes (annotations rewritten): the cache is stale and rebuilt.
  fs::atomic_write(tmp / "ep" / "annotations.json", R"({"outcome":"success"})");
  auto changed = episode::Episode::open(tmp / "ep");
  load_or_build_clouds(changed, cfg, true, &built);
  EXPECT_TRUE(built);
  EXPECT_EQ(CloudConfig::from_json(cfg.to_json(), "x").key(), cfg.key());
}

}  // namespace
}  // namespace dq::perception
