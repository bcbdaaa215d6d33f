// dq data export --format zarr | robomimic | mcap | lerobot through the command line: the files
// appear where -o says, and bad requests are refused in one line naming the option or the file.
#include <gtest/gtest.h>

#include <algorithm>

#include "core/fs.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::run_dq;

TEST(ExportCli, EachFormatWritesWhereOutSaysAndRefusesInOneLine) {
  dq::testing::TempDir d;
  dq::testing::write_synthetic_episode(d / "data" / "ep_000000", 6, 2, 1);
  dq::testing::write_synthetic_episode(d / "data" / "ep_000001", 5, 2, 2);
  const std::string data = (d / "data").string();
  auto r = run_dq({"data", "export", data, "--format", "zarr", "--images", "-o", (d / "a.zarr").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(stdfs::exists(d / "a.zarr" / "data" / "camera_cam0" / ".zarray"));
  EXPECT_TRUE(stdfs::exists(d / "a.zarr" / "meta" / "episode_ends" / "0"));
  r = run_dq({"data", "export", data, "-o", (d / "b.hdf5").string()});  // robomimic from the name
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(fs::read_file(d / "b.hdf5").substr(0, 4), "\x89HDF");
  r = run_dq({"data", "export", data, "--format", "mcap", "-o", (d / "m").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(stdfs::exists(d / "m" / "ep_000001.mcap"));
  r = run_dq({"data", "export", data, "--format", "lerobot", "--video-format", "av1", "-o", (d / "l").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(stdfs::exists(d / "l" / "videos" / "chunk-000" / "observation.images.cam1" / "episode_000001.mp4"));
  // Refusals: one line each, exit 2 for usage, 1 for the data, naming what is wrong.
  r = run_dq({"data", "export", data, "--format", "rosbag", "-o", (d / "x").string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--format"), std::string::npos) << r.err;
  r = run_dq({"data", "export", data, "--format", "lerobot", "--video-format", "png", "-o", (d / "y").string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--video-format"), std::string::npos) << r.err;
  r = run_dq({"data", "export", data, "--format", "zarr", "-o", (d / "a.zarr").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find((d / "a.zarr").string()), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

}  // namespace
}  // namespace dq
