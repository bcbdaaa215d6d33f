// dq collect --backend sim: a recorded episode validates and reads back with every field.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/validate.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

TEST(Collect, RecordsAnEpisodeThatValidatesAndReadsBack) {
  testing::TempDir tmp("dq-collect");
  auto out = tmp / "ds";
  auto r = testing::run_dq({"collect", "--backend", "sim", "--task", "pick_place", "--operator", "scripted",
                            "--episodes", "1", "--seed", "1", "--out", out.string(), "--resolution", "64x48",
                            "--video"});
  ASSERT_EQ(r.code, 0) << r.err;
  auto ds = episode::Dataset::open(out);
  ASSERT_EQ(ds.episodes().size(), 1u);
  auto rep = episode::validate(ds.episode_dir(0));
  EXPECT_TRUE(rep.clean()) << (rep.problems.empty() ? "" : rep.problems[0].what);
  auto ep = ds.episode(0);
  const auto& m = ep.meta();
  EXPECT_EQ(m.task, "pick_place");
  EXPECT_EQ(m.source, "sim");
  EXPECT_EQ(m.operator_name, "scripted");
  ASSERT_EQ(m.cameras.size(), 2u);
  for (const auto& c : m.cameras) {
    EXPECT_EQ(c.width, 64);
    EXPECT_GT(c.K[0], 50);
    EXPECT_DOUBLE_EQ(c.K[8], 1.0);
    EXPECT_DOUBLE_EQ(c.depth_scale, 0.001);
    EXPECT_GT(c.base_T_cam[3], 0.5);  // in front of the robot
  }
  ASSERT_GT(ep.num_frames(), 50);
  bool any_clutch = false;
  for (const auto& f : ep.frames()) {
    EXPECT_EQ(f.joints.size(), 7u);
    for (double h : f.hand) EXPECT_TRUE(h > -0.1 && h < 1.7) << h;  // radians
    any_clutch |= f.clutch == 1;
  }
  EXPECT_TRUE(any_clutch);
  auto im = ep.images(ep.num_frames() / 2, 0);
  EXPECT_EQ(im.color.cols, 64);
  EXPECT_EQ(im.depth.type(), CV_16UC1);
  EXPECT_EQ(ep.annotations().phases.size(), 2u);
  EXPECT_TRUE(ep.annotations().outcome == "success" || ep.annotations().outcome == "failure");
  EXPECT_TRUE(std::filesystem::exists(out / "provenance.json"));
  EXPECT_TRUE(std::filesystem::exists(out / "index.json"));
  EXPECT_TRUE(std::filesystem::exists(out / "videos" / "ep_000000.mp4") ||
              std::filesystem::exists(out / "videos" / "ep_000000.png"));
}

TEST(Collect, ParallelJobsAndBadUsage) {
  testing::TempDir tmp("dq-collect");
  auto out = tmp / "ds";
  auto r = testing::run_dq({"collect", "--task", "pick_place", "--episodes", "2", "--seed", "3", "--jobs", "2",
                            "--out", out.string(), "--no-images"});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(episode::Dataset::open(out).episodes().size(), 2u);
  EXPECT_EQ(testing::run_dq({"collect", "--task", "juggle", "--out", out.string()}).code, 2);
  EXPECT_EQ(testing::run_dq({"collect", "--task", "pick_place", "--backend", "real", "--out", out.string()}).code, 2);
  auto h = testing::run_dq({"collect", "--help"});
  EXPECT_EQ(h.code, 0);
  EXPECT_NE(h.out.find("Example"), std::string::npos);
}

}  // namespace
}  // namespace dq
