// The dataset exports (exports/dataset_export.h), each opened by the field's own reader with the
// same numbers: zarr with python3-zarr (Diffusion Policy's replay-buffer layout), robomimic with
// python3-h5py (the keys and attributes robomimic's SequenceDataset reads), MCAP with @mcap/core
// (records, CRCs, summary), LeRobot's parquet with hyparquet and its info.json / videos against
// LeRobot's v2.1 layout. The npm readers are installed by the exports.npm_readers fixture test.
#include "exports/dataset_export.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/npy.h"
#include "exports/parquet.h"
#include "exports/video.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq::exports {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::TempDir;
using nlohmann::json;

class Exports : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("dq-exports");
    // Two episodes of 2 cameras (32x24): 12 and 9 frames, the second failed.
    frames_.push_back(testing::write_synthetic_episode(dir_->path() / "data" / "ep_000000", 12, 2, 1, "success"));
    frames_.push_back(testing::write_synthetic_episode(dir_->path() / "data" / "ep_000001", 9, 2, 2, "failure"));
    // The second episode carries hand codes (as dq reindex writes them).
    auto ep = episode::Episode::open(dir_->path() / "data" / "ep_000001");
    std::vector<int32_t> codes;
    for (int i = 0; i < 9; ++i) codes.push_back(i % 3);
    episode::write_derived(ep, "hand_index", npy::serialize(npy::from_int32(codes, {9})), {{"producer", "test"}});
  }
  static void TearDownTestSuite() { delete dir_; }
  static ExportOptions opts() {
    ExportOptions o;
    o.dataset = (dir_->path() / "data").string();
    o.episodes = {dir_->path() / "data" / "ep_000000", dir_->path() / "data" / "ep_000001"};
    o.cloud.voxel_size = 0.02f;  // the synthetic depth: a slanted plane about 0.5-0.9 m ahead
    return o;
  }
  // Runs a command, returns its stdout parsed as JSON (the test fails on a non-zero exit).
  static json run_json(const std::string& cmd) {
    const stdfs::path out = dir_->path() / "reader_out.json", err = dir_->path() / "reader_err.txt";
    const int rc = std::system((cmd + " > '" + out.string() + "' 2> '" + err.string() + "'").c_str());
    EXPECT_EQ(rc, 0) << cmd << "\n" << fs::read_file(err);
    if (rc != 0) return json();
    return json::parse(fs::read_file(out));
  }
  static std::string write_script(const std::string& name, const std::string& text) {
    const stdfs::path p = dir_->path() / name;
    fs::atomic_write(p, text);
    return p.string();
  }
  static std::string node() { return std::string("NODE_PATH='") + DQ_NODE_MODULES + "' node"; }
  static TempDir* dir_;
  static std::vector<std::vector<episode::Frame>> frames_;
};
TempDir* Exports::dir_ = nullptr;
std::vector<std::vector<episode::Frame>> Exports::frames_;

TEST_F(Exports, ZarrOpensInPythonZarrWithTheSameNumbers) {
  auto o = opts();
  o.images = true;
  o.cloud_points = 64;
  const auto out = dir_->path() / "replay.zarr";
  export_zarr(o, out);
  EXPECT_FALSE(stdfs::exists(out.string() + ".partial"));
  const auto py = write_script("read_zarr.py", R"(
import json, sys
import numpy as np
import zarr
root = zarr.open(sys.argv[1], mode='r')
d, m = root['data'], root['meta']
ends = m['episode_ends'][:]
out = {'keys': sorted(d.array_keys()), 'episode_ends': ends.tolist(),
       'shapes': {k: list(d[k].shape) for k in d.array_keys()},
       'dtypes': {k: str(d[k].dtype) for k in d.array_keys()},
       'compressor': d['state'].compressor.get_config()['cname'],
       'attrs_task': root.attrs['dq']['task'],
       'cam0_K': root.attrs['dq']['cameras'][0]['K']}
for k in ['state', 'action', 'tcp', 'joints', 'hand', 'timestamp', 'clutch']:
    out[k] = d[k][:].tolist()
img = d['camera_cam1'][:]
out['img_ep1_f3_px'] = img[ends[0] + 3, 5, 7].tolist()   # episode 1, frame 3, row 5, column 7 (RGB)
pc = d['point_cloud'][:]
out['cloud_nonzero'] = int((np.abs(pc).sum(axis=2) > 0).sum())
out['cloud_z_range'] = [float(pc[..., 2].min()), float(pc[..., 2].max())]
print(json.dumps(out))
)");
  const json r = run_json(std::string(DQ_PYTHON) + " " + py + " '" + out.string() + "'");
  ASSERT_FALSE(r.is_null());
  EXPECT_EQ(r["episode_ends"], json({12, 21}));
  EXPECT_EQ(r["compressor"], "lz4");
  EXPECT_EQ(r["attrs_task"], "pick_place");
  EXPECT_EQ(r["shapes"]["state"], json({21, kStateDim}));
  EXPECT_EQ(r["shapes"]["joints"], json({21, 7}));
  EXPECT_EQ(r["shapes"]["camera_cam0"], json({21, 24, 32, 3}));
  EXPECT_EQ(r["shapes"]["point_cloud"], json({21, 64, 6}));
  EXPECT_EQ(r["dtypes"]["camera_cam0"], "uint8");
  EXPECT_EQ(r["dtypes"]["point_cloud"], "float32");
  EXPECT_DOUBLE_EQ(r["cam0_K"][0][0].get<double>(), 32 * 1.2);
  int64_t row = 0;
  for (const auto& ep : frames_)
    for (const auto& f : ep) {
      SCOPED_TRACE(row);
      for (int k = 0; k < 7; ++k) {  // float64, bit for bit
        EXPECT_EQ(r["state"][row][k].get<double>(), f.tcp[k]);
        EXPECT_EQ(r["tcp"][row][k].get<double>(), f.tcp[k]);
        EXPECT_EQ(r["action"][row][k].get<double>(), f.action_tcp[k]);
      }
      for (int k = 0; k < 6; ++k) {
        EXPECT_EQ(r["state"][row][7 + k].get<double>(), f.hand[k]);
        EXPECT_EQ(r["hand"][row][k].get<double>(), f.hand[k]);
        EXPECT_EQ(r["action"][row][7 + k].get<double>(), f.action_hand[k]);
      }
      for (int k = 0; k < 7; ++k) EXPECT_EQ(r["joints"][row][k].get<double>(), f.joints[k]);
      EXPECT_EQ(r["timestamp"][row].get<double>(), f.t);
      EXPECT_EQ(r["clutch"][row].get<int>(), f.clutch);
      ++row;
    }
  // The image pixel: synthetic colour of episode 1 (seed 2), frame 3, camera 1 at (x 7, y 5), BGR -> RGB.
  const auto px = testing::synthetic_images(3, testing::synthetic_meta(2), 2)[1].color.at<cv::Vec3b>(5, 7);
  EXPECT_EQ(r["img_ep1_f3_px"], json({px[2], px[1], px[0]}));
  EXPECT_EQ(r["cloud_nonzero"].get<int>(), 21 * 64);  // every frame's cloud has points
  EXPECT_GT(r["cloud_z_range"][0].get<double>(), 0.9);  // the depth plane (0.5 m + ...) seen from z 0.5
}

TEST_F(Exports, RobomimicOpensInH5pyAsRobomimicReadsIt) {
  auto o = opts();
  o.images = true;
  o.cloud_points = 32;
  o.valid = {"ep_000001"};
  const auto out = dir_->path() / "demo.hdf5";
  export_robomimic(o, out);
  const auto py = write_script("read_robomimic.py", R"(
import json, sys
import h5py
f = h5py.File(sys.argv[1], 'r')
data = f['data']
env = json.loads(data.attrs['env_args'])
out = {'total': int(data.attrs['total']), 'env_name': env['env_name'], 'cams': len(env['env_kwargs']['cameras']),
       'train': [e.decode('utf-8') for e in f['mask/train'][:]], 'valid': [e.decode('utf-8') for e in f['mask/valid'][:]],
       'demos': sorted(data.keys())}
for ep in out['demos']:
    g = data[ep]
    e = {'num_samples': int(g.attrs['num_samples']),
         'obs_keys': sorted(g['obs'].keys()), 'next_obs_keys': sorted(g['next_obs'].keys()),
         'actions': g['actions'][:].tolist(), 'rewards': g['rewards'][:].tolist(), 'dones': g['dones'][:].tolist(),
         'eef_pos': g['obs/robot0_eef_pos'][:].tolist(), 'eef_quat': g['obs/robot0_eef_quat'][:].tolist(),
         'next_eef_pos': g['next_obs/robot0_eef_pos'][:].tolist(), 'hand': g['obs/robot0_hand_pos'][:].tolist(),
         'joints': g['obs/robot0_joint_pos'][:].tolist(),
         'img_shape': list(g['obs/cam0_image'].shape), 'img_px': g['obs/cam0_image'][2, 5, 7].tolist(),
         'img_K': g['obs/cam0_image'].attrs['K'].tolist(), 'cloud_shape': list(g['obs/point_cloud'].shape)}
    out[ep] = e
print(json.dumps(out))
)");
  const json r = run_json(std::string(DQ_PYTHON) + " " + py + " '" + out.string() + "'");
  ASSERT_FALSE(r.is_null());
  EXPECT_EQ(r["total"], 21);
  EXPECT_EQ(r["env_name"], "pick_place");
  EXPECT_EQ(r["cams"], 2);
  EXPECT_EQ(r["demos"], json({"demo_0", "demo_1"}));
  EXPECT_EQ(r["train"], json({"demo_0"}));
  EXPECT_EQ(r["valid"], json({"demo_1"}));
  for (int e = 0; e < 2; ++e) {
    SCOPED_TRACE(e);
    const json& d = r[fmt::format("demo_{}", e)];
    const auto& fr = frames_[e];
    const int n = static_cast<int>(fr.size());
    EXPECT_EQ(d["num_samples"], n);
    EXPECT_EQ(d["obs_keys"], d["next_obs_keys"]);
    EXPECT_EQ(d["obs_keys"], json({"cam0_image", "cam1_image", "point_cloud", "robot0_eef_pos", "robot0_eef_quat",
                                   "robot0_hand_pos", "robot0_joint_pos", "tcp"}));
    EXPECT_EQ(d["img_shape"], json({n, 24, 32, 3}));
    EXPECT_EQ(d["cloud_shape"], json({n, 32, 6}));
    EXPECT_DOUBLE_EQ(d["img_K"][1][1].get<double>(), 32 * 1.2);
    const auto px = testing::synthetic_images(2, testing::synthetic_meta(2), e + 1)[0].color.at<cv::Vec3b>(5, 7);
    EXPECT_EQ(d["img_px"], json({px[2], px[1], px[0]}));
    for (int i = 0; i < n; ++i) {
      for (int k = 0; k < 3; ++k) EXPECT_EQ(d["eef_pos"][i][k].get<double>(), fr[i].tcp[k]);
      EXPECT_EQ(d["eef_quat"][i][3].get<double>(), fr[i].tcp[3]);  // w last, as robosuite
      EXPECT_EQ(d["eef_quat"][i][0].get<double>(), fr[i].tcp[4]);
      EXPECT_EQ(d["next_eef_pos"][i][0].get<double>(), fr[std::min(i + 1, n - 1)].tcp[0]);
      for (int k = 0; k < 7; ++k) EXPECT_EQ(d["actions"][i][k].get<double>(), fr[i].action_tcp[k]);
      for (int k = 0; k < 6; ++k) EXPECT_EQ(d["actions"][i][7 + k].get<double>(), fr[i].action_hand[k]);
      for (int k = 0; k < 6; ++k) EXPECT_EQ(d["hand"][i][k].get<double>(), fr[i].hand[k]);
      EXPECT_EQ(d["joints"][i][6].get<double>(), fr[i].joints[6]);
      EXPECT_EQ(d["dones"][i].get<int>(), i == n - 1);
      EXPECT_EQ(d["rewards"][i].get<double>(), e == 0 && i == n - 1 ? 1.0 : 0.0);  // only the successful episode
    }
  }
  // An existing output is refused, naming it.
  try {
    export_robomimic(o, out);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), out.string());
  }
}

TEST_F(Exports, McapOpensInMcapCoreWithTheSameNumbersAndValidCrcs) {
  auto o = opts();
  o.cloud_points = 16;
  const auto out = dir_->path() / "mcap";
  export_mcap(o, out);
  const auto js = write_script("read_mcap.mjs", R"(
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
const require = createRequire(process.env.NODE_PATH + '/');
const { McapStreamReader, McapIndexedReader } = require('@mcap/core');
const { crc32 } = require('@foxglove/crc');
const [file, episodeDir] = process.argv.slice(2);
const bytes = new Uint8Array(readFileSync(file));
// Every record, CRCs checked by the reader (summary) and here (data section, from the file start).
const reader = new McapStreamReader({ validateCrcs: true });
reader.append(bytes);
const channels = {}, schemas = {}, byTopic = {};
let rec, dataEnd, offset = 0, dataEndOffset = -1, types = [];
while ((rec = reader.nextRecord())) {
  types.push(rec.type);
  if (rec.type === 'Schema') schemas[rec.id] = rec;
  if (rec.type === 'Channel') channels[rec.id] = rec;
  if (rec.type === 'DataEnd') { dataEnd = rec; dataEndOffset = bytes.length - reader.bytesRemaining() - 13; }
  if (rec.type === 'Message') {
    const topic = channels[rec.channelId].topic;
    (byTopic[topic] ||= []).push({ t: rec.logTime.toString(), seq: rec.sequence, msg: JSON.parse(new TextDecoder().decode(rec.data)) });
  }
}
const dataCrcOk = dataEnd.dataSectionCrc === crc32(bytes.subarray(0, dataEndOffset));
// The indexed reader reads the summary (and checks its CRC).
const readable = { size: async () => BigInt(bytes.length), read: async (o, n) => bytes.subarray(Number(o), Number(o + n)) };
const indexed = await McapIndexedReader.Initialize({ readable });
const img = byTopic['/camera/cam1/image'][4].msg;
const png = readFileSync(`${episodeDir}/cameras/cam1/color/000004.png`);
const cloud = byTopic['/cloud'][0].msg;
const cb = Buffer.from(cloud.data, 'base64');
console.log(JSON.stringify({
  types: [...new Set(types)], dataCrcOk, done: reader.done(),
  schemaNames: Object.values(schemas).map(s => s.name).sort(),
  indexedMessages: Number(indexed.statistics.messageCount), indexedChannels: indexed.channelsById.size,
  counts: Object.fromEntries(Object.entries(byTopic).map(([k, v]) => [k, v.length])),
  tcp: byTopic['/tcp'].map(m => m.msg.pose), hand: byTopic['/hand'].map(m => m.msg.position),
  times: byTopic['/tcp'].map(m => m.t), codes: (byTopic['/hand_code'] || []).map(m => m.msg.code),
  imageFormat: img.format, imageSame: Buffer.from(img.data, 'base64').equals(png),
  cal: byTopic['/camera/cam0/calibration'][0].msg,
  cloudBytes: cb.length, cloudStride: cloud.point_stride, cloudX0: cb.readFloatLE(0),
}));
)");
  // The file of each episode; the second has the hand codes.
  for (int e = 0; e < 2; ++e) {
    SCOPED_TRACE(e);
    const std::string name = fmt::format("ep_{:06d}", e);
    const stdfs::path file = out / (name + ".mcap");
    ASSERT_TRUE(stdfs::exists(file));
    // The layout's path of a stored PNG (EPISODE.md): the script compares the message's bytes with it.
    const auto ep = episode::Episode::open(dir_->path() / "data" / name);
    ASSERT_EQ(ep.color_path(4, 1), dir_->path() / "data" / name / "cameras" / "cam1" / "color" / "000004.png");
    const json r = run_json(node() + " " + js + " '" + file.string() + "' '" + (dir_->path() / "data" / name).string() + "'");
    ASSERT_FALSE(r.is_null());
    const auto& fr = frames_[e];
    const int n = static_cast<int>(fr.size());
    EXPECT_TRUE(r["dataCrcOk"].get<bool>());
    EXPECT_TRUE(r["done"].get<bool>());
    EXPECT_EQ(r["types"], json({"Header", "Schema", "Channel", "Message", "DataEnd", "Statistics", "SummaryOffset", "Footer"}));
    EXPECT_EQ(r["counts"]["/tcp"], n);
    EXPECT_EQ(r["counts"]["/camera/cam0/image"], n);
    EXPECT_EQ(r["counts"]["/tf"], 3 * n);  // tcp + two cameras per frame
    EXPECT_EQ(r["counts"]["/cloud"], n);
    int total = 0;
    for (const auto& [k, v] : r["counts"].items()) total += v.get<int>();
    EXPECT_EQ(r["indexedMessages"], total);
    EXPECT_EQ(r["indexedChannels"].get<int>(), static_cast<int>(r["counts"].size()));
    EXPECT_TRUE(r["imageSame"].get<bool>());
    EXPECT_EQ(r["imageFormat"], "png");
    EXPECT_EQ(r["cloudBytes"], 16 * 15);
    EXPECT_EQ(r["cloudStride"], 15);
    EXPECT_DOUBLE_EQ(r["cal"]["K"][0].get<double>(), 32 * 1.2);
    EXPECT_EQ(r["cal"]["width"], 32);
    for (int i = 0; i < n; ++i) {
      const json& p = r["tcp"][i];
      EXPECT_EQ(p["position"]["x"].get<double>(), fr[i].tcp[0]);
      EXPECT_EQ(p["position"]["z"].get<double>(), fr[i].tcp[2]);
      EXPECT_EQ(p["orientation"]["w"].get<double>(), fr[i].tcp[3]);
      EXPECT_EQ(p["orientation"]["x"].get<double>(), fr[i].tcp[4]);
      for (int k = 0; k < 6; ++k) EXPECT_EQ(r["hand"][i][k].get<double>(), fr[i].hand[k]);
      const double t = std::stod(r["times"][i].get<std::string>()) / 1e9;
      EXPECT_NEAR(t, 1.7e9 + fr[i].t, 1e-6);
    }
    if (e == 1) {
      EXPECT_EQ(r["codes"], json({0, 1, 2, 0, 1, 2, 0, 1, 2}));
    } else {
      EXPECT_EQ(r["codes"], json::array());
    }
  }
}

TEST_F(Exports, LerobotParquetOpensInHyparquetAndFollowsV21) {
  auto o = opts();
  const auto out = dir_->path() / "lerobot";
  export_lerobot(o, out);
  const json info = json::parse(fs::read_file(out / "meta" / "info.json"));
  EXPECT_EQ(info["codebase_version"], "v2.1");
  EXPECT_EQ(info["fps"], 10.0);
  EXPECT_EQ(info["total_episodes"], 2);
  EXPECT_EQ(info["total_frames"], 21);
  EXPECT_EQ(info["total_videos"], 4);
  const auto& vf = info["features"]["observation.images.cam0"];
  EXPECT_EQ(vf["dtype"], "video");
  EXPECT_EQ(vf["shape"], json({24, 32, 3}));
  EXPECT_EQ(vf["info"]["video.codec"], "h264");
  EXPECT_EQ(vf["info"]["video.pix_fmt"], "yuv420p");
  EXPECT_DOUBLE_EQ(vf["info"]["dq.camera"]["base_T_cam"][0][3].get<double>(), 0.0);
  EXPECT_EQ(info["features"]["observation.state"]["shape"], json::array({kStateDim}));
  // The per-episode files the templates name; one mp4 per camera with a frame per row.
  for (int e = 0; e < 2; ++e) {
    const auto v = out / "videos" / "chunk-000" / "observation.images.cam1" / fmt::format("episode_{:06d}.mp4", e);
    const Mp4Info mi = probe_mp4(v);
    EXPECT_EQ(mi.codec, "avc1");
    EXPECT_EQ(mi.frames, static_cast<int64_t>(frames_[e].size()));
    // Depth as 16-bit PNG in millimetres (depth_scale 0.001: the stored values).
    const cv::Mat d = cv::imread((out / "depth" / "chunk-000" / "observation.depth.cam0" / fmt::format("episode_{:06d}", e) /
                                  "frame_000003.png").string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(d.type(), CV_16UC1);
    EXPECT_EQ(d.at<uint16_t>(5, 7), testing::synthetic_images(3, testing::synthetic_meta(2), e + 1)[0].depth.at<uint16_t>(5, 7));
  }
  const auto eps_lines = fs::read_file(out / "meta" / "episodes.jsonl");
  EXPECT_EQ(json::parse(eps_lines.substr(0, eps_lines.find('\n'))), json({{"episode_index", 0}, {"tasks", json::array({"pick_place"})}, {"length", 12}}));
  EXPECT_EQ(json::parse(fs::read_file(out / "meta" / "tasks.jsonl")), json({{"task_index", 0}, {"task", "pick_place"}}));
  const auto stats = fs::read_file(out / "meta" / "episodes_stats.jsonl");
  const json s0 = json::parse(stats.substr(0, stats.find('\n')));
  EXPECT_EQ(s0["stats"]["observation.state"]["count"], json::array({12}));
  EXPECT_EQ(s0["stats"]["observation.images.cam0"]["mean"].size(), 3u);
  const auto js = write_script("read_parquet.mjs", R"(
import { readFileSync } from 'node:fs';
const { parquetReadObjects, parquetMetadata } = await import(process.env.NODE_PATH + '/hyparquet/src/node.js');
const buf = readFileSync(process.argv[2]);
const file = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
const meta = parquetMetadata(file);
const rows = await parquetReadObjects({ file });
const plain = rows.map(r => Object.fromEntries(Object.entries(r).map(([k, v]) =>
  [k, typeof v === 'bigint' ? Number(v) : (ArrayBuffer.isView(v) || Array.isArray(v)) ? Array.from(v, x => Number(x)) : v])));
console.log(JSON.stringify({ numRows: Number(meta.num_rows), columns: meta.schema.map(s => s.name), rows: plain }));
)");
  for (int e = 0; e < 2; ++e) {
    SCOPED_TRACE(e);
    const json r = run_json(node() + " " + js + " '" + (out / "data" / "chunk-000" / fmt::format("episode_{:06d}.parquet", e)).string() + "'");
    ASSERT_FALSE(r.is_null());
    const auto& fr = frames_[e];
    const int n = static_cast<int>(fr.size());
    ASSERT_EQ(r["numRows"], n);
    ASSERT_EQ(r["rows"].size(), static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) {
      const json& row = r["rows"][i];
      for (int k = 0; k < 7; ++k) EXPECT_EQ(row["observation.state"][k].get<float>(), static_cast<float>(fr[i].tcp[k]));
      for (int k = 0; k < 6; ++k) EXPECT_EQ(row["action"][7 + k].get<float>(), static_cast<float>(fr[i].action_hand[k]));
      EXPECT_EQ(row["observation.joints"].size(), 7u);
      EXPECT_NEAR(row["timestamp"].get<double>(), i / 10.0, 1e-6);  // frame_index / fps
      EXPECT_EQ(row["observation.measured_time"].get<double>(), fr[i].t - fr[0].t);
      EXPECT_EQ(row["frame_index"], i);
      EXPECT_EQ(row["episode_index"], e);
      EXPECT_EQ(row["index"], (e == 0 ? 0 : 12) + i);
      EXPECT_EQ(row["task_index"], 0);
    }
  }
}

TEST_F(Exports, ParquetListAndStringColumnsReadBackInHyparquet) {
  ParquetWriter w;
  std::vector<double> l;
  for (int i = 0; i < 40; ++i) l.push_back(i * 0.5);
  w.add_double_list("xs", l, 20);  // two rows of 20 (runs longer than a level byte's 7 bits would hold)
  w.add_string("name", {"a", "étoile"});
  w.add_int64("big", {int64_t(1) << 40, -3});
  const auto p = dir_->path() / "t.parquet";
  w.write(p);
  const auto js = write_script("read_t.mjs", R"(
import { readFileSync } from 'node:fs';
const { parquetReadObjects } = await import(process.env.NODE_PATH + '/hyparquet/src/node.js');
const buf = readFileSync(process.argv[2]);
const rows = await parquetReadObjects({ file: buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength) });
console.log(JSON.stringify(rows.map(r => ({ xs: Array.from(r.xs), name: r.name, big: r.big.toString() }))));
)");
  const json r = run_json(node() + " " + js + " '" + p.string() + "'");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[1]["xs"][19].get<double>(), 19.5);
  EXPECT_EQ(r[0]["xs"].size(), 20u);
  EXPECT_EQ(r[1]["name"], "étoile");
  EXPECT_EQ(r[0]["big"], "1099511627776");
  EXPECT_EQ(r[1]["big"], "-3");
  ParquetWriter bad;
  bad.add_int64("a", {1, 2});
  bad.add_int64("b", {1});
  EXPECT_THROW(bad.write(dir_->path() / "bad.parquet"), Error);
}

TEST_F(Exports, DifferentCamerasAreRefusedNamingTheEpisode) {
  testing::write_synthetic_episode(dir_->path() / "one_cam" / "ep_000000", 3, 1, 3);
  auto o = opts();
  o.images = true;
  o.episodes.push_back(dir_->path() / "one_cam" / "ep_000000");
  try {
    export_zarr(o, dir_->path() / "mixed.zarr");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), (dir_->path() / "one_cam" / "ep_000000").string());
  }
  EXPECT_FALSE(stdfs::exists(dir_->path() / "mixed.zarr"));
  EXPECT_FALSE(stdfs::exists(dir_->path() / "mixed.zarr.partial"));
}

}  // namespace
}  // namespace dq::exports
