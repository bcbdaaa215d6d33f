// A corpus of damaged episodes, each with its expected validate and recover outcome.
// The damage is applied at test time to episodes written by the real writer.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <fstream>
#include <functional>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/episode.h"
#include "data_formats/internal/record.h"
#include "data_formats/validate.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq::episode {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::TempDir;
constexpr int64_t kFrames = 8;

size_t record_size() { return internal::RecordLayout::for_episode(7, 2).size; }

struct Case {
  std::string name;
  std::function<void(const stdfs::path&)> damage;
  bool fatal;                // validate verdict: fatal (else recoverable)
  std::string where_has;     // a problem's location contains this
  int64_t lost = 0;          // frames recover reports lost
  int64_t kept = kFrames;    // frames valid afterwards
};

void flip_bit(const stdfs::path& p, size_t offset) {
  std::string b = fs::read_file(p);
  b[offset] ^= 0x10;
  fs::atomic_write(p, b, false);
}

void write_record(const stdfs::path& ep, int64_t k, const Frame& f) {
  auto L = internal::RecordLayout::for_episode(7, 2);
  std::vector<uint8_t> rec(L.size);
  internal::encode(L, f, rec.data());
  std::string b = fs::read_file(ep / "lowdim.bin");
  std::memcpy(b.data() + k * L.size, rec.data(), L.size);
  fs::atomic_write(ep / "lowdim.bin", b, false);
}

Frame frame_as_written(int64_t k) {
  Frame f = dq::testing::synthetic_frame(k);
  f.seq = k;
  f.cam_mask = 3;
  return f;
}

std::vector<Case> corpus() {
  const size_t R = record_size();
  return {
      {"clean", [](const stdfs::path&) {}, false, "", 0, kFrames},
      {"truncated_log",
       [R](const stdfs::path& ep) { stdfs::resize_file(ep / "lowdim.bin", kFrames * R - 100); },
       false, "lowdim.bin:" + std::to_string((kFrames - 1) * R), 1, kFrames - 1},
      {"flipped_bits_in_record",
       [R](const stdfs::path& ep) { flip_bit(ep / "lowdim.bin", 3 * R + 40); },
       false, "lowdim.bin:" + std::to_string(3 * R), 1, kFrames - 1},
      {"flipped_magic",
       [R](const stdfs::path& ep) { flip_bit(ep / "lowdim.bin", 5 * R); },
       false, "lowdim.bin:" + std::to_string(5 * R), 1, kFrames - 1},
      {"orphan_temp_image",
       [](const stdfs::path& ep) {
         fs::atomic_write(ep / "cameras/cam0/color/000008.png.tmp.4242", "partial png", false);
       },
       false, "000008.png.tmp.4242", 1, kFrames},
      {"image_without_record",  // killed after the images were renamed, before the record
       [](const stdfs::path& ep) {
         stdfs::copy_file(ep / "cameras/cam1/depth/000007.png", ep / "cameras/cam1/depth/000008.png");
       },
       false, "cam1/depth/000008.png", 1, kFrames},
      {"missing_image",
       [](const stdfs::path& ep) { stdfs::remove(ep / "cameras/cam1/depth/000002.png"); },
       false, "cam1/depth/000002.png", 1, kFrames - 1},
      {"wrong_schema_version",
       [](const stdfs::path& ep) {
         auto j = nlohmann::json::parse(fs::read_file(ep / "meta.json"));
         j["schema_version"] = 99;
         fs::atomic_write(ep / "meta.json", j.dump(), false);
       },
       true, "meta.json"},
      {"nan_in_pose",
       [](const stdfs::path& ep) {
         Frame f = frame_as_written(4);
         f.tcp[1] = std::nan("");
         write_record(ep, 4, f);
       },
       false, "lowdim.bin:" + std::to_string(4 * R), 1, kFrames - 1},
      {"non_monotonic_time",
       [](const stdfs::path& ep) {
         Frame f = frame_as_written(6);
         f.t = 0.0;
         write_record(ep, 6, f);
       },
       false, "lowdim.bin:" + std::to_string(6 * R), 1, kFrames - 1},
      {"zero_length_meta", [](const stdfs::path& ep) { stdfs::resize_file(ep / "meta.json", 0); }, true, "meta.json"},
      {"zero_length_image",
       [](const stdfs::path& ep) { stdfs::resize_file(ep / "cameras/cam0/color/000001.png", 0); },
       false, "cam0/color/000001.png", 1, kFrames - 1},
      {"wrong_image_size",
       [](const stdfs::path& ep) {
         stdfs::remove(ep / "cameras/cam0/color/000003.png");
         auto m = dq::testing::synthetic_meta(2, 16, 12);
         auto imgs = dq::testing::synthetic_images(3, m);
         TempDir t2;
         Writer w(t2 / "e", m);
         w.append(dq::testing::synthetic_frame(3), imgs);
         w.close({});
         stdfs::copy_file(t2 / "e/cameras/cam0/color/000000.png", ep / "cameras/cam0/color/000003.png");
       },
       false, "cam0/color/000003.png", 1, kFrames - 1},
      {"not_closed", [](const stdfs::path& ep) { stdfs::remove(ep / "annotations.json"); }, false, "annotations.json", 0,
       kFrames},
      {"zero_length_log_not_closed",  // writer died before its first frame
       [](const stdfs::path& ep) {
         stdfs::resize_file(ep / "lowdim.bin", 0);
         stdfs::remove(ep / "annotations.json");
         stdfs::remove_all(ep / "cameras");
       },
       false, "annotations.json", 0, 0},
      {"unreadable_annotations",
       [](const stdfs::path& ep) { fs::atomic_write(ep / "annotations.json", "{\"outcome\": \"succ", false); },
       false, "annotations.json", 0, kFrames},
  };
}

class Corpus : public ::testing::TestWithParam<Case> {};

TEST_P(Corpus, ValidateThenRecover) {
  const Case& c = GetParam();
  TempDir tmp;
  stdfs::path ep = tmp / "ep";
  dq::testing::write_synthetic_episode(ep, kFrames);
  c.damage(ep);

  ValidationReport v = validate(ep);
  if (c.name == "clean") {
    EXPECT_TRUE(v.clean());
    auto r = recover(ep);
    EXPECT_EQ(r.frames_lost, 0);
    EXPECT_TRUE(r.actions.empty());
    EXPECT_FALSE(stdfs::exists(ep / "recovery.json"));
    return;
  }
  ASSERT_FALSE(v.clean()) << c.name;
  EXPECT_EQ(v.fatal(), c.fatal) << c.name;
  bool located = false;
  for (const auto& p : v.problems) located |= p.where.find(c.where_has) != std::string::npos;
  EXPECT_TRUE(located) << c.name << ": no problem at " << c.where_has << "; first: " << v.problems[0].where << ": "
                       << v.problems[0].what;

  if (c.fatal) {
    EXPECT_THROW(recover(ep), Error);
    return;
  }
  auto before_bytes = [&] {
    uintmax_t total = 0;
    for (auto& e : stdfs::recursive_directory_iterator(ep))
      if (e.is_regular_file() && e.path().filename() != "recovery.json" && e.path().filename() != "annotations.json")
        total += e.file_size();
    return total;
  };
  uintmax_t bytes = before_bytes();
  RecoveryReport r = recover(ep);
  EXPECT_EQ(r.frames_lost, c.lost) << c.name;
  EXPECT_EQ(r.frames_kept, c.kept) << c.name;
  // Recovery moves bytes aside, never deletes them.
  if (c.name != "unreadable_annotations") EXPECT_EQ(before_bytes(), bytes) << c.name;
  ValidationReport after = validate(ep);
  EXPECT_TRUE(after.clean()) << c.name << ": " << (after.problems.empty() ? "" : after.problems[0].what);
  Episode e = Episode::open(ep);
  EXPECT_EQ(e.num_frames(), c.kept) << c.name;
  EXPECT_TRUE(e.closed());
  // Every frame a reader returns has its images.
  for (int64_t i = 0; i < e.num_frames(); ++i)
    for (int cam = 0; cam < 2; ++cam)
      if (e.frame(i).cam_mask & (1u << cam)) EXPECT_NO_THROW(e.images(i, cam)) << c.name << " frame " << i;
  // Recovering again is a no-op.
  EXPECT_EQ(recover(ep).frames_lost, 0);
}

INSTANTIATE_TEST_SUITE_P(Damaged, Corpus, ::testing::ValuesIn(corpus()),
                         [](const auto& info) { return info.param.name; });

TEST(Corpus, ReaderSkipsBadRecordsBeforeRecovery) {
  TempDir tmp;
  stdfs::path ep = tmp / "ep";
  dq::testing::write_synthetic_episode(ep, kFrames);
  flip_bit(ep / "lowdim.bin", 2 * record_size() + 17);
  Episode e = Episode::open(ep);
  EXPECT_EQ(e.num_frames(), kFrames - 1);
  EXPECT_EQ(e.frame(2).seq, 3);
  ASSERT_EQ(e.problems().size(), 1u);
  EXPECT_NE(e.problems()[0].find("CRC mismatch"), std::string::npos);
}

TEST(Corpus, FindEpisodeDirsSeesEpisodesWithoutMeta) {
  TempDir tmp;
  dq::testing::write_synthetic_episode(tmp / "ep_000000", 2);
  fs::make_dirs(tmp / "ep_000001");
  fs::atomic_write(tmp / "ep_000001" / "meta.json.tmp.99", "{", false);
  auto dirs = find_episode_dirs(tmp.path());
  ASSERT_EQ(dirs.size(), 2u);
  EXPECT_TRUE(validate(dirs[1]).fatal());
  EXPECT_THROW(find_episode_dirs(tmp / "none"), Error);
}

}  // namespace
}  // namespace dq::episode
