#include "data_formats/import_rise.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/progress.h"
#include "core/provenance.h"
#include "data_formats/episode.h"
#include "data_formats/npy.h"
#include "data_formats/pickle.h"

namespace dq::episode {
namespace {

namespace stdfs = std::filesystem;
using Mat4 = Eigen::Matrix4d;
using nlohmann::json;

Mat4 mat4_from(const std::vector<double>& v, const std::string& where) {
  if (v.size() != 16) throw Error(where, fmt::format("expected a 4x4 matrix, got {} numbers", v.size()));
  Mat4 m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = v[r * 4 + c];
  for (int k = 0; k < 16; ++k)
    if (!std::isfinite(v[k])) throw Error(where, "matrix has a non-finite value");
  return m;
}

Mat4 pose_to_mat(const std::vector<double>& p, const std::string& where) {
  if (p.size() < 7) throw Error(where, fmt::format("expected a pose of >= 7 values (xyz + quaternion), got {}", p.size()));
  Eigen::Quaterniond q(p[3], p[4], p[5], p[6]);
  if (!(std::abs(q.norm() - 1.0) < 1e-2)) throw Error(where, fmt::format("quaternion norm {:.4f} is not 1", q.norm()));
  q.normalize();
  Mat4 m = Mat4::Identity();
  m.block<3, 3>(0, 0) = q.toRotationMatrix();
  m.block<3, 1>(0, 3) = Eigen::Vector3d(p[0], p[1], p[2]);
  return m;
}

std::vector<double> load_numbers(const stdfs::path& p) {
  auto v = pickle::load_npy_any(p.string());
  return v->numbers(p.string());
}

// Sorted integer timestamps of the PNGs in a directory.
std::vector<int64_t> png_stamps(const stdfs::path& dir) {
  std::vector<int64_t> out;
  std::error_code ec;
  for (const auto& e : stdfs::directory_iterator(dir, ec)) {
    if (e.path().extension() != ".png") continue;
    try {
      out.push_back(std::stoll(e.path().stem().string()));
    } catch (...) {
      throw Error(e.path().string(), "image name is not a timestamp");
    }
  }
  if (ec) throw Error(dir.string(), "cannot list: " + ec.message());
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<stdfs::path> find_demos(const stdfs::path& root, const std::string& split) {
  std::vector<stdfs::path> bases;
  if (!split.empty()) bases.push_back(root / split);
  else {
    for (const char* s : {"train", "val", "all"})
      if (stdfs::is_directory(root / s)) bases.push_back(root / s);
    if (bases.empty()) bases.push_back(root);
  }
  std::vector<stdfs::path> demos;
  for (const auto& b : bases) {
    if (!stdfs::is_directory(b)) throw Error(b.string(), "no such directory");
    for (const auto& e : stdfs::directory_iterator(b))
      if (e.is_directory() && stdfs::exists(e.path() / "metadata.json")) demos.push_back(e.path());
  }
  std::sort(demos.begin(), demos.end());
  return demos;
}

}  // namespace

RiseImportReport import_rise(const stdfs::path& root, const stdfs::path& out, const RiseImportOptions& opt) {
  if (stdfs::exists(out) && !stdfs::is_empty(out)) throw Error(out.string(), "output exists and is not empty");
  auto demos = find_demos(root, opt.split);
  if (demos.empty()) throw Error(root.string(), "no RISE demos found (directories with metadata.json)");
  RiseImportReport rep;
  std::vector<InputRecord> inputs;
  Progress prog("import-rise", static_cast<int64_t>(demos.size()), "episodes");
  fs::make_dirs(out);
  Mat4 inhand_tcp = mat4_from(std::vector<double>(opt.inhand_cam_tcp.begin(), opt.inhand_cam_tcp.end()), "--inhand-cam-tcp");

  for (const auto& demo : demos) {
    // Metadata and calibration.
    stdfs::path mp = demo / "metadata.json";
    json md;
    try {
      md = json::parse(fs::read_file(mp));
    } catch (const json::parse_error& e) {
      throw Error(mp.string(), fmt::format("invalid JSON at byte {}", e.byte));
    }
    if (!md.contains("finish_time") || !md["finish_time"].is_number()) throw Error(mp.string(), "no numeric 'finish_time'");
    int64_t finish = md["finish_time"].get<int64_t>();
    stdfs::path tsp = demo / "timestamp.txt";
    std::string calib_ts = fs::read_file(tsp);
    calib_ts = calib_ts.substr(0, calib_ts.find_first_of("\r\n"));
    if (calib_ts.empty()) throw Error(tsp.string(), "empty calibration timestamp");
    stdfs::path calib = root / "calib" / calib_ts;
    if (!stdfs::is_directory(calib)) throw Error(calib.string(), "calibration directory named by timestamp.txt not found");
    stdfs::path ep_ = calib / "extrinsics.npy";
    auto ext = pickle::load_npy_any(ep_.string());
    if (ext->kind != pickle::Value::Kind::kDict) throw Error(ep_.string(), "extrinsics is not a dict of serial -> matrix");
    std::map<std::string, Mat4> cam_marker;
    for (const auto& [k, v] : ext->dict) {
      if (k->kind != pickle::Value::Kind::kStr) throw Error(ep_.string(), "extrinsics key is not a camera serial string");
      cam_marker[k->s] = mat4_from(v->numbers(ep_.string()), ep_.string() + ": " + k->s);
    }
    if (!cam_marker.count(opt.inhand_serial))
      throw Error(ep_.string(), "no extrinsics for the in-hand camera '" + opt.inhand_serial + "' (set --inhand-serial)");
    Mat4 calib_tcp = pose_to_mat(load_numbers(calib / "tcp.npy"), (calib / "tcp.npy").string());
    std::map<std::string, std::array<double, 4>> intr = opt.intrinsics;
    if (stdfs::exists(calib / "intrinsics.npy")) {
      auto iv = pickle::load_npy_any((calib / "intrinsics.npy").string());
      if (iv->kind == pickle::Value::Kind::kDict)
        for (const auto& [k, v] : iv->dict) {
          if (k->kind != pickle::Value::Kind::kStr || intr.count(k->s)) continue;
          auto n = v->numbers((calib / "intrinsics.npy").string());
          if (n.size() != 9 && n.size() != 12) throw Error((calib / "intrinsics.npy").string(), "intrinsics must be 3x3 or 3x4");
          size_t w = n.size() / 3;
          intr[k->s] = {n[0], n[w + 1], n[2], n[w + 2]};
        }
    }

    // Cameras: global ones (not in-hand) with images.
    std::vector<std::string> serials;
    for (const auto& e : stdfs::directory_iterator(demo)) {
      std::string n = e.path().filename().string();
      if (e.is_directory() && n.rfind("cam_", 0) == 0 && n.substr(4) != opt.inhand_serial &&
          stdfs::is_directory(e.path() / "color"))
        serials.push_back(n.substr(4));
    }
    std::sort(serials.begin(), serials.end());
    if (serials.empty()) throw Error(demo.string(), "no global camera folders cam_<serial>/color");
    Meta meta;
    meta.task = opt.task;
    meta.source = "import-rise";
    meta.operator_name = md.value("operator", "");
    meta.robot = "flexiv_rizon4";
    meta.hand = "gripper";
    meta.control_rate_hz = opt.control_rate_hz;
    meta.extra = {{"rise_demo", demo.string()}, {"rise_metadata", md}, {"calib_timestamp", calib_ts},
                  {"missing_fields", {"joints", "hand", "action_hand"}}};
    meta.notes = "imported from the RISE layout; joints and hand are not recorded there (zeros), the gripper "
                 "width is in derived/gripper_width.npy";
    std::vector<std::vector<int64_t>> stamps;
    for (const auto& s : serials) {
      stdfs::path cam = demo / ("cam_" + s);
      if (!cam_marker.count(s)) throw Error(ep_.string(), "no extrinsics for camera '" + s + "'");
      if (!intr.count(s))
        throw Error(demo.string(), "no intrinsics for camera '" + s + "': RISE hard-codes them in dataset/constants.py; "
                                   "pass --intrinsics " + s + "=fx,fy,cx,cy");
      auto st = png_stamps(cam / "color");
      st.erase(std::remove_if(st.begin(), st.end(), [&](int64_t t) { return t > finish; }), st.end());
      if (st.empty()) throw Error((cam / "color").string(), "no frames up to finish_time");
      cv::Mat first = cv::imread((cam / "color" / (std::to_string(st[0]) + ".png")).string(), cv::IMREAD_COLOR);
      if (first.empty()) throw Error((cam / "color" / (std::to_string(st[0]) + ".png")).string(), "unreadable PNG");
      CameraInfo ci;
      ci.name = "cam_" + s;
      ci.serial = s;
      ci.model = "realsense";
      ci.width = first.cols;
      ci.height = first.rows;
      auto k = intr[s];
      ci.K = {k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1};
      ci.depth_scale = opt.depth_scale.count(s) ? opt.depth_scale.at(s) : (s[0] == 'f' ? 0.00025 : 0.001);
      Mat4 c_base = cam_marker[s] * cam_marker[opt.inhand_serial].inverse() * inhand_tcp * calib_tcp.inverse();
      Mat4 base_c = c_base.inverse();
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) ci.base_T_cam[r * 4 + c] = base_c(r, c);
      ci.has_depth = stdfs::is_directory(cam / "depth");
      meta.cameras.push_back(ci);
      stamps.push_back(st);
    }
    // The low-dim streams: at the demo root, or in the first camera's folder (as RISE reads them).
    stdfs::path low = stdfs::is_directory(demo / "tcp") ? demo : demo / ("cam_" + serials[0]);
    if (!stdfs::is_directory(low / "tcp")) throw Error(demo.string(), "no tcp/ folder (at the demo root or in cam_" + serials[0] + ")");

    const auto& ref = stamps[0];
    meta.start_time_unix = ref[0] / 1000.0;
    stdfs::path epdir = out / Dataset::next_episode_name(out);
    Writer w(epdir, meta);
    std::vector<std::array<double, 7>> tcps;
    std::vector<double> grip;
    for (int64_t t : ref) {
      stdfs::path tp = low / "tcp" / (std::to_string(t) + ".npy");
      auto v = load_numbers(tp);
      pose_to_mat(v, tp.string());  // validates
      std::array<double, 7> a;
      std::copy(v.begin(), v.begin() + 7, a.begin());
      tcps.push_back(a);
      stdfs::path gp = low / "gripper_command" / (std::to_string(t) + ".npy");
      grip.push_back(stdfs::exists(gp) ? load_numbers(gp).at(0) / 1000.0 * 0.095 : std::nan(""));
    }
    for (size_t i = 0; i < ref.size(); ++i) {
      Frame f;
      f.t = (ref[i] - ref[0]) / 1000.0;
      f.tcp = tcps[i];
      f.action_tcp = tcps[std::min(i + 1, tcps.size() - 1)];  // RISE's actions are the next TCP poses
      f.joints.assign(7, 0.0);
      f.clutch = 1;
      std::vector<CameraFrame> imgs(serials.size());
      for (size_t c = 0; c < serials.size(); ++c) {
        const auto& st = stamps[c];
        auto it = std::lower_bound(st.begin(), st.end(), ref[i]);
        int64_t best = -1;
        double bd = 1e18;
        for (auto j = (it == st.begin() ? it : it - 1); j != st.end() && j <= it; ++j)
          if (std::abs(static_cast<double>(*j - ref[i])) < bd) { bd = std::abs(static_cast<double>(*j - ref[i])); best = *j; }
        if (best < 0 || bd > opt.sync_tolerance_ms) { ++rep.unmatched_images; continue; }
        stdfs::path cam = demo / ("cam_" + serials[c]);
        stdfs::path cp = cam / "color" / (std::to_string(best) + ".png");
        imgs[c].color = cv::imread(cp.string(), cv::IMREAD_COLOR);
        if (imgs[c].color.empty()) throw Error(cp.string(), "unreadable PNG");
        if (meta.cameras[c].has_depth) {
          stdfs::path dp = cam / "depth" / (std::to_string(best) + ".png");
          imgs[c].depth = cv::imread(dp.string(), cv::IMREAD_UNCHANGED);
          if (imgs[c].depth.empty()) throw Error(dp.string(), "missing or unreadable depth PNG");
          if (imgs[c].depth.type() != CV_16UC1) throw Error(dp.string(), "depth PNG is not 16-bit single channel");
        }
      }
      w.append(f, imgs);
    }
    Annotations ann;
    ann.notes = "imported from RISE; outcome not recorded there";
    w.close(ann);
    Episode ep = Episode::open(epdir);
    bool have_grip = std::none_of(grip.begin(), grip.end(), [](double g) { return std::isnan(g); });
    if (have_grip)
      write_derived(ep, "gripper_width", npy::serialize(npy::from_doubles(grip, {static_cast<int64_t>(grip.size())})),
                    {{"source", (low / "gripper_command").string()}, {"decode", "width_m = command / 1000 * 0.095"}});
    inputs.push_back({"rise_demo", demo.string(), sha256_file(mp.string())});
    inputs.push_back({"rise_extrinsics", ep_.string(), sha256_file(ep_.string())});
    rep.episodes++;
    rep.frames += static_cast<int64_t>(ref.size());
    prog.advance();
  }
  prog.finish();
  Dataset::write_index(out);
  write_provenance(out.string(), inputs, {{"importer", "import-rise"}});
  return rep;
}

}  // namespace dq::episode
