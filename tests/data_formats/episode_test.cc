// Writer/reader round trip, random access, input checks, versioning, derived data, datasets.
#include "data_formats/episode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/npy.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq::episode {
namespace {

using dq::testing::TempDir;

void expect_frame_eq(const Frame& a, const Frame& b) {
  EXPECT_EQ(a.seq, b.seq);
  EXPECT_EQ(a.t, b.t);
  EXPECT_EQ(a.tcp, b.tcp);
  EXPECT_EQ(a.joints, b.joints);
  EXPECT_EQ(a.hand, b.hand);
  EXPECT_EQ(a.action_tcp, b.action_tcp);
  EXPECT_EQ(a.action_hand, b.action_hand);
  EXPECT_EQ(a.clutch, b.clutch);
  EXPECT_EQ(a.buttons, b.buttons);
  EXPECT_EQ(a.cam_mask, b.cam_mask);
  for (int c = 0; c < 2; ++c) {  // the synthetic episodes' cameras: a measured age, and NaN (not measured)
    if (std::isnan(b.image_age_ms[c])) {
      EXPECT_TRUE(std::isnan(a.image_age_ms[c])) << "camera " << c;
    } else {
      EXPECT_EQ(a.image_age_ms[c], b.image_age_ms[c]) << "camera " << c;
    }
  }
}

TEST(Episode, RoundTripLowdimAndImages) {
  TempDir tmp;
  auto written = dq::testing::write_synthetic_episode(tmp / "ep", 12, 2, 5);
  Episode ep = Episode::open(tmp / "ep");
  EXPECT_TRUE(ep.closed());
  EXPECT_TRUE(ep.problems().empty());
  ASSERT_EQ(ep.num_frames(), 12);
  EXPECT_EQ(ep.meta().task, "pick_place");
  ASSERT_EQ(ep.meta().cameras.size(), 2u);
  auto want_meta = dq::testing::synthetic_meta(2);
  EXPECT_EQ(ep.meta().cameras[1].K, want_meta.cameras[1].K);
  EXPECT_EQ(ep.meta().cameras[1].base_T_cam, want_meta.cameras[1].base_T_cam);
  EXPECT_EQ(ep.meta().cameras[1].serial, "test-1");
  EXPECT_DOUBLE_EQ(ep.meta().cameras[0].depth_scale, 0.001);
  EXPECT_EQ(ep.annotations().outcome, "success");
  ASSERT_EQ(ep.annotations().phases.size(), 2u);
  EXPECT_EQ(ep.annotations().phases[0].frame, 6);
  for (int64_t i = 0; i < 12; ++i) expect_frame_eq(ep.frame(i), written[i]);
  // Random access to images: frame 7, camera 1, bit-exact.
  auto want = dq::testing::synthetic_images(7, want_meta, 5);
  auto got = ep.images(7, 1);
  ASSERT_FALSE(got.color.empty());
  EXPECT_EQ(cv::norm(got.color, want[1].color, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(got.depth, want[1].depth, cv::NORM_INF), 0);
  EXPECT_EQ(ep.hand_states().rows(), 12);
  EXPECT_DOUBLE_EQ(ep.hand_states()(3, 2), written[3].hand[2]);
  EXPECT_NEAR(ep.duration(), written[11].t - written[0].t, 1e-12);
}

// A PNG chunk: length, type, data, CRC-32 of type and data.
std::string png_chunk(const std::string& type, const std::string& data) {
  auto be32 = [](uint32_t v) {
    return std::string{static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8), static_cast<char>(v)};
  };
  uint32_t crc = 0xffffffffu;
  for (unsigned char c : type + data) {
    crc ^= c;
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
  }
  return be32(static_cast<uint32_t>(data.size())) + type + data + be32(~crc);
}

// An image file replaced by a 60-byte PNG that claims 20000x20000 pixels: refused from its header,
// naming the file and both sizes, before the decoder allocates 1.2 GB for it.
TEST(Episode, APngClaimingAHugeSizeIsRefusedBeforeDecoding) {
  TempDir tmp;
  dq::testing::write_synthetic_episode(tmp / "ep", 2, 1);
  Episode ep = Episode::open(tmp / "ep");
  const auto path = ep.color_path(ep.frame(0).seq, 0);
  // IHDR: 20000 x 20000, 8-bit RGB.
  const std::string ihdr("\x00\x00\x4e\x20\x00\x00\x4e\x20\x08\x02\x00\x00\x00", 13);
  const std::string png = std::string("\x89PNG\r\n\x1a\n", 8) + png_chunk("IHDR", ihdr) + png_chunk("IEND", "");
  fs::atomic_write(path.string(), png);
  try {
    ep.images(0, 0);
    FAIL() << "decoded";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), path.string());
    EXPECT_NE(std::string(e.what()).find("claims 20000x20000"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("32x24"), std::string::npos) << e.what();
  }
  fs::atomic_write(path.string(), "not a png at all, but long enough to have a header");
  EXPECT_THROW(ep.images(0, 0), Error);
  EXPECT_FALSE(ep.images(1, 0).color.empty());  // the other frame still reads
}

TEST(Episode, FramesWithoutImages) {
  TempDir tmp;
  auto meta = dq::testing::synthetic_meta(2);
  Writer w(tmp / "ep", meta);
  w.append(dq::testing::synthetic_frame(0));  // no images at all
  w.append(dq::testing::synthetic_frame(1), dq::testing::synthetic_images(1, meta));
  w.close({});
  Episode ep = Episode::open(tmp / "ep");
  ASSERT_EQ(ep.num_frames(), 2);
  EXPECT_EQ(ep.frame(0).cam_mask, 0u);
  EXPECT_TRUE(ep.images(0, 0).color.empty());
  EXPECT_EQ(ep.frame(1).cam_mask, 3u);
  EXPECT_FALSE(ep.images(1, 0).depth.empty());
}

TEST(Writer, RefusesBadInput) {
  TempDir tmp;
  auto meta = dq::testing::synthetic_meta(2);
  Writer w(tmp / "ep", meta);
  auto f = dq::testing::synthetic_frame(0);
  w.append(f, dq::testing::synthetic_images(0, meta));
  auto same_t = dq::testing::synthetic_frame(1);
  same_t.t = f.t;
  EXPECT_THROW(w.append(same_t), Error);
  auto nan = dq::testing::synthetic_frame(1);
  nan.tcp[2] = std::nan("");
  EXPECT_THROW(w.append(nan), Error);
  auto short_joints = dq::testing::synthetic_frame(1);
  short_joints.joints.pop_back();
  EXPECT_THROW(w.append(short_joints), Error);
  auto imgs = dq::testing::synthetic_images(1, meta);
  imgs[0].color = cv::Mat(10, 10, CV_8UC3);
  EXPECT_THROW(w.append(dq::testing::synthetic_frame(1), imgs), Error);
  imgs = dq::testing::synthetic_images(1, meta);
  imgs.pop_back();
  EXPECT_THROW(w.append(dq::testing::synthetic_frame(1), imgs), Error);
  // Nothing refused was committed.
  EXPECT_EQ(w.frames_written(), 1);
  w.close({});
  EXPECT_EQ(Episode::open(tmp / "ep").num_frames(), 1);
  // An existing episode is never overwritten.
  EXPECT_THROW(Writer(tmp / "ep", meta), Error);
}

// Schema 2 records the images' ages; an episode of schema 1 (the shipped sample data were written
// before) reads as before, with every age NaN; a schema-2 meta with the schema-1 record is refused.
TEST(Episode, Schema1EpisodesStillReadAndTheirImageAgesAreUnknown) {
  TempDir tmp;
  auto written = dq::testing::write_synthetic_episode(tmp / "ep", 3, 2, 5);
  auto j = nlohmann::json::parse(fs::read_file(tmp / "ep" / "meta.json"));
  EXPECT_EQ(j["schema_version"], 2);
  EXPECT_EQ(j["lowdim"]["record_size"], 304);  // arm_dof 7, two cameras
  EXPECT_FLOAT_EQ(Episode::open(tmp / "ep").frame(2).image_age_ms[0], 14.5f);
  const Episode old = Episode::open(dq::testing::source_path("sample_data/pick_place/ep_000000"));
  EXPECT_EQ(old.meta().schema_version, 1);
  ASSERT_GT(old.num_frames(), 10);
  EXPECT_TRUE(old.problems().empty());
  EXPECT_TRUE(std::isnan(old.frame(5).image_age_ms[0]));
  EXPECT_NE(old.frame(5).tcp[0], 0.0);
  // A schema-2 meta.json over schema-1 records (a hand-edited file): refused, naming the layout.
  auto oj = nlohmann::json::parse(fs::read_file(dq::testing::source_path("sample_data/pick_place/ep_000000/meta.json")));
  j["lowdim"] = oj["lowdim"];
  fs::atomic_write(tmp / "ep" / "meta.json", j.dump());
  try {
    Episode::open(tmp / "ep");
    FAIL() << "mismatched layout accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("record layout differs from schema 2"), std::string::npos) << e.what();
  }
}

TEST(Episode, NewerSchemaRefusedWithClearMessage) {
  TempDir tmp;
  dq::testing::write_synthetic_episode(tmp / "ep", 2);
  auto j = nlohmann::json::parse(fs::read_file(tmp / "ep" / "meta.json"));
  j["schema_version"] = kSchemaVersion + 1;
  fs::atomic_write(tmp / "ep" / "meta.json", j.dump());
  try {
    Episode::open(tmp / "ep");
    FAIL() << "newer schema accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("newer than this dq supports"), std::string::npos) << e.what();
    EXPECT_NE(e.where().find("meta.json"), std::string::npos);
  }
}

// Found by the episode fuzz harness (tests/fuzz/corpus/episode/crash_meta_field_type): a field of
// the wrong type in meta.json or annotations.json let nlohmann's type_error escape the reader (and
// `dq data validate`) instead of a dq::Error naming the file; an integer field took 2.5 as 2.
TEST(Episode, AFieldOfTheWrongTypeIsADqErrorNamingTheFile) {
  TempDir tmp;
  dq::testing::write_synthetic_episode(tmp / "ep", 2);
  const auto meta = nlohmann::json::parse(fs::read_file(tmp / "ep" / "meta.json"));
  const auto ann = nlohmann::json::parse(fs::read_file(tmp / "ep" / "annotations.json"));
  auto expect_refused = [&](const std::string& file, const nlohmann::json& j, const std::string& key) {
    fs::atomic_write(tmp / "ep" / file, j.dump());
    try {
      Episode::open(tmp / "ep");
      ADD_FAILURE() << file << " with a bad '" << key << "' accepted";
    } catch (const Error& e) {
      EXPECT_NE(e.where().find(file), std::string::npos) << e.where();
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << file << " with a bad '" << key << "': not a dq::Error: " << e.what();
    }
    fs::atomic_write(tmp / "ep" / "meta.json", meta.dump());
    fs::atomic_write(tmp / "ep" / "annotations.json", ann.dump());
  };
  auto m = meta;
  m["operator"] = 5;
  expect_refused("meta.json", m, "operator");
  m = meta;
  m["cameras"][0]["has_color"] = "yes";
  expect_refused("meta.json", m, "has_color");
  m = meta;
  m["cameras"][0]["width"] = 2.5;
  expect_refused("meta.json", m, "width");
  m = meta;
  m["arm_dof"] = 1e300;
  expect_refused("meta.json", m, "arm_dof");
  auto a = ann;
  a["notes"] = nlohmann::json::array({1});
  expect_refused("annotations.json", a, "notes");
  a = ann;
  a["phases"] = nlohmann::json::array({{{"name", "grasp"}, {"success", 1}}});
  expect_refused("annotations.json", a, "success");
  EXPECT_EQ(Episode::open(tmp / "ep").num_frames(), 2);  // restored: reads again
}

TEST(Episode, DerivedDataRecordsItsSourceAndDetectsStaleness) {
  TempDir tmp;
  dq::testing::write_synthetic_episode(tmp / "ep", 4);
  Episode ep = Episode::open(tmp / "ep");
  auto arr = npy::from_int32({3, 1, 4, 1}, {4});
  write_derived(ep, "hand_code", npy::serialize(arr), {{"quantizer", "q1"}});
  EXPECT_TRUE(has_derived(ep, "hand_code"));
  auto back = npy::parse(read_derived(ep, "hand_code"), "hand_code");
  EXPECT_EQ(npy::to_doubles(back, ""), (std::vector<double>{3, 1, 4, 1}));
  auto j = nlohmann::json::parse(fs::read_file(tmp / "ep" / "derived" / "hand_code.json"));
  EXPECT_EQ(j["derived_from"]["content_hash"], ep.content_hash());
  EXPECT_EQ(j["provenance"]["quantizer"], "q1");
  // Changing the episode (here: its annotations) makes the derived data stale.
  fs::atomic_write(tmp / "ep" / "annotations.json", R"({"outcome":"failure"})");
  Episode changed = Episode::open(tmp / "ep");
  EXPECT_THROW(read_derived(changed, "hand_code"), Error);
  EXPECT_THROW(read_derived(changed, "missing"), Error);
}

TEST(HandUnits, RohandConversions) {
  EXPECT_NEAR(rohand_angle_to_rad(9000), M_PI / 2, 1e-12);
  EXPECT_NEAR(rohand_angle_to_rad(-4500), -M_PI / 4, 1e-12);
  EXPECT_EQ(rad_to_rohand_angle(M_PI / 2), 9000);
  EXPECT_EQ(rad_to_rohand_angle(rohand_angle_to_rad(1234)), 1234);
  const auto& rot = rohand_default_ranges()[5];
  EXPECT_EQ(rad_to_rohand_position(0.0, rot), 0);
  EXPECT_EQ(rad_to_rohand_position(M_PI / 2, rot), 65535);
  EXPECT_EQ(rad_to_rohand_position(10.0, rot), 65535);  // clamped
  EXPECT_NEAR(rohand_position_to_rad(32768, rot), M_PI / 4, 1e-4);
}

TEST(Dataset, IndexScanSplitAndFingerprint) {
  TempDir tmp;
  dq::testing::write_synthetic_episode(tmp / "ep_000000", 3, 2, 0, "success");
  dq::testing::write_synthetic_episode(tmp / "ep_000001", 5, 2, 1, "failure");
  dq::testing::write_synthetic_episode(tmp / "ep_000002", 4, 2, 2, "success", "pour");
  auto ds = Dataset::open(tmp.path());
  ASSERT_EQ(ds.episodes().size(), 3u);
  EXPECT_EQ(ds.episodes()[1].frames, 5);
  EXPECT_EQ(ds.episodes()[1].outcome, "failure");
  EXPECT_EQ(ds.episodes()[2].task, "pour");
  EXPECT_EQ(Dataset::next_episode_name(tmp.path()), "ep_000003");
  std::string fp = ds.fingerprint();
  Dataset::write_index(tmp.path());
  auto indexed = Dataset::open(tmp.path());
  EXPECT_EQ(indexed.episodes()[1].frames, 5);
  EXPECT_EQ(indexed.fingerprint(), fp);
  // A stale index is ignored: add an episode after indexing.
  dq::testing::write_synthetic_episode(tmp / "ep_000003", 2);
  EXPECT_EQ(Dataset::open(tmp.path()).episodes().size(), 4u);
  EXPECT_NE(Dataset::open(tmp.path()).fingerprint(), fp);
  EXPECT_THROW(ds.split("default", "train"), Error);
  EXPECT_THROW(Dataset::open(tmp / "nope"), Error);
  EXPECT_THROW(Dataset::open(tmp / "ep_000000"), Error);  // an episode, not a dataset
}

}  // namespace
}  // namespace dq::episode
