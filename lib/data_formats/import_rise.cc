#include "data_formats/import_rise.h"

#include <algorithm>
#include <cmath>
#include <set>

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

bool rise_builtin_intrinsics(const std::string& serial, std::array<double, 4>* out) {
  // rise-policy/RISE dataset/constants.py INTRINSICS (1280x720 colour streams).
  static const std::map<std::string, std::array<double, 4>> k = {
      {"043322070878", {909.72656250, 909.66497803, 645.75042725, 349.66162109}},
      {"750612070851", {922.37457275, 922.46069336, 637.55419922, 368.37557983}}};
  auto it = k.find(serial);
  if (it == k.end()) return false;
  *out = it->second;
  return true;
}

double rise_depth_scale(const std::string& serial) {
  return serial.find('f') == std::string::npos ? 1.0 / 1000.0 : 1.0 / 4000.0;
}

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
  if (!stdfs::exists(p)) throw Error(p.string(), "missing");
  auto v = pickle::load_npy_any(p.string());
  return v->numbers(p.string());
}

// Python's str.rstrip(): trailing blanks of any kind.
std::string rstrip(std::string s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  return s;
}

// Sorted integer timestamps of the PNGs in a directory.
std::vector<int64_t> png_stamps(const stdfs::path& dir) {
  std::vector<int64_t> out;
  std::error_code ec;
  for (const auto& e : stdfs::directory_iterator(dir, ec)) {
    if (e.path().extension() != ".png") continue;
    try {
      size_t used = 0;
      std::string stem = e.path().stem().string();
      out.push_back(std::stoll(stem, &used));
      if (used != stem.size()) throw std::invalid_argument(stem);
    } catch (...) {
      throw Error(e.path().string(), "image name is not a timestamp");
    }
  }
  if (ec) throw Error(dir.string(), "cannot list: " + ec.message());
  std::sort(out.begin(), out.end());
  return out;
}

struct Demo {
  stdfs::path dir;
  std::string part;  // "train" / "val" / "all" / "" (a flat root)
};

std::vector<stdfs::path> demos_in(const stdfs::path& base) {
  std::vector<stdfs::path> demos;
  for (const auto& e : stdfs::directory_iterator(base))
    if (e.is_directory() && stdfs::exists(e.path() / "metadata.json")) demos.push_back(e.path());
  std::sort(demos.begin(), demos.end());
  return demos;
}

std::vector<Demo> find_demos(const stdfs::path& root, const std::string& split) {
  if (split != "train" && split != "val" && split != "all" && split != "every")
    throw Error(root.string(), "split '" + split + "' is not one of train, val, all, every");
  if (!stdfs::is_directory(root)) throw Error(root.string(), "no such directory");
  std::vector<std::string> present;
  for (const char* s : {"train", "val", "all"})
    if (stdfs::is_directory(root / s)) present.push_back(s);
  std::vector<Demo> out;
  if (present.empty()) {  // demos directly under the root
    for (auto& d : demos_in(root)) out.push_back({d, ""});
    return out;
  }
  std::vector<std::string> parts = split == "every" ? present : std::vector<std::string>{split};
  std::set<std::string> seen;
  for (const auto& p : parts) {
    if (!stdfs::is_directory(root / p))
      throw Error((root / p).string(), fmt::format("no '{}' folder (RISE folders here: {})", p, fmt::join(present, ", ")));
    for (auto& d : demos_in(root / p)) {
      // RISE's all/ holds train and val again: a demo is imported once, under its first part.
      if (!seen.insert(d.filename().string()).second) continue;
      out.push_back({d, p});
    }
  }
  return out;
}

// Warnings, each once.
struct Warnings {
  std::vector<std::string>* out;
  std::set<std::string> seen;
  void add(const std::string& w) {
    if (seen.insert(w).second) out->push_back(w);
  }
};

struct Calibration {
  stdfs::path dir, extrinsics;
  std::map<std::string, Mat4> cam_marker;
  Mat4 tcp;
  std::map<std::string, std::array<double, 4>> intrinsics;  // intrinsics.npy
  // Its conversion to a dq calibration folder (written with the first demo that uses it).
  std::string converted_dir, converted_sha256;
  std::map<std::string, nlohmann::json> converted_cameras;  // serial -> the camera's entry
};

std::vector<double> mat_values(const Mat4& m) {
  std::vector<double> v(16);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) v[r * 4 + c] = m(r, c);
  return v;
}

// The RISE calibration as a dq calibration folder (lib/calib's calibration.json, format
// "dq-calibration" v1, plus its .sha256): the imported cameras' base_T_cam, K, size and depth
// scale, and the marker's pose as base_T_board. Episodes cite it like a dq calibrate result.
void convert_calibration(Calibration& cal, const stdfs::path& out, const std::string& ts, const std::vector<CameraInfo>& cams,
                         const Mat4& base_T_marker) {
  if (!cal.converted_dir.empty()) {
    for (const auto& ci : cams)
      if (!cal.converted_cameras.count(ci.serial))
        throw Error(cal.dir.string(), fmt::format("camera {} appears in a later demo than the first one using this "
                                                  "calibration: import the demos with the same set of cameras",
                                                  ci.serial));
    return;
  }
  json jc = json::object();
  for (const auto& ci : cams) {
    json e = {{"name", ci.name},       {"model", ci.model},   {"mount", "fixed"},
              {"width", ci.width},     {"height", ci.height}, {"K", ci.K},
              {"distortion", ci.distortion}, {"depth_scale", ci.depth_scale},
              {"base_T_cam", ci.base_T_cam}};
    jc[ci.serial] = e;
    cal.converted_cameras[ci.serial] = e;
  }
  json j = {{"format", "dq-calibration"},
            {"version", 1},
            {"source", "import-rise"},
            {"rise_calibration", cal.dir.string()},
            {"rise_extrinsics_sha256", sha256_file(cal.extrinsics.string())},
            {"base_frame", "robot base (x forward, y left, z up); camera optical frame x right, y down, z forward"},
            {"base_T_board", mat_values(base_T_marker)},
            {"board_scale", 1.0},
            {"cameras", jc}};
  const std::string rel = "calibrations/rise_" + ts;
  fs::make_dirs(out / rel);
  const std::string text = j.dump(2) + "\n";
  fs::atomic_write(out / rel / "calibration.json", text);
  cal.converted_sha256 = sha256_hex(text);
  fs::atomic_write(out / rel / "calibration.json.sha256", cal.converted_sha256 + "  calibration.json\n");
  cal.converted_dir = rel;
}

Calibration load_calibration(const stdfs::path& dir, const std::string& inhand_serial) {
  Calibration c;
  c.dir = dir;
  c.extrinsics = dir / "extrinsics.npy";
  auto ext = pickle::load_npy_any(c.extrinsics.string());
  if (ext->kind != pickle::Value::Kind::kDict) throw Error(c.extrinsics.string(), "extrinsics is not a dict of serial -> matrix");
  for (const auto& [k, v] : ext->dict) {
    if (k->kind != pickle::Value::Kind::kStr) throw Error(c.extrinsics.string(), "extrinsics key is not a camera serial string");
    c.cam_marker[k->s] = mat4_from(v->numbers(c.extrinsics.string()), c.extrinsics.string() + ": " + k->s);
  }
  if (!c.cam_marker.count(inhand_serial))
    throw Error(c.extrinsics.string(), "no extrinsics for the in-hand camera '" + inhand_serial + "' (name the in-hand camera's serial)");
  c.tcp = pose_to_mat(load_numbers(dir / "tcp.npy"), (dir / "tcp.npy").string());
  stdfs::path ip = dir / "intrinsics.npy";
  if (stdfs::exists(ip)) {
    auto iv = pickle::load_npy_any(ip.string());
    if (iv->kind != pickle::Value::Kind::kDict) throw Error(ip.string(), "intrinsics is not a dict of serial -> matrix");
    for (const auto& [k, v] : iv->dict) {
      if (k->kind != pickle::Value::Kind::kStr) throw Error(ip.string(), "intrinsics key is not a camera serial string");
      auto n = v->numbers(ip.string());
      if (n.size() != 9 && n.size() != 12) throw Error(ip.string(), k->s + ": intrinsics must be 3x3 or 3x4");
      size_t w = n.size() / 3;
      c.intrinsics[k->s] = {n[0], n[w + 1], n[2], n[w + 2]};
    }
  }
  return c;
}

// The cameras of a demo, reference first.
std::vector<std::string> choose_cameras(const stdfs::path& demo, const Calibration& cal, const RiseImportOptions& opt,
                                        Warnings& warn) {
  std::vector<std::string> found;
  for (const auto& e : stdfs::directory_iterator(demo)) {
    std::string n = e.path().filename().string();
    if (e.is_directory() && n.rfind("cam_", 0) == 0 && n.substr(4) != opt.inhand_serial &&
        stdfs::is_directory(e.path() / "color"))
      found.push_back(n.substr(4));
  }
  std::sort(found.begin(), found.end());
  auto skipped = [&](const std::string& s) {
    return std::find(opt.skip_cameras.begin(), opt.skip_cameras.end(), s) != opt.skip_cameras.end();
  };
  std::vector<std::string> cams;
  if (!opt.cameras.empty()) {
    for (const auto& s : opt.cameras) {
      if (skipped(s)) throw Error(s, "camera is both requested and skipped");
      if (std::find(found.begin(), found.end(), s) == found.end())
        throw Error((demo / ("cam_" + s)).string(), "requested camera has no color/ folder in this demo");
      if (!cal.cam_marker.count(s)) throw Error(cal.extrinsics.string(), "no extrinsics for requested camera '" + s + "'");
      cams.push_back(s);
    }
    return cams;
  }
  for (const auto& s : found) {
    if (skipped(s)) continue;
    if (!cal.cam_marker.count(s)) {
      warn.add(fmt::format("{}: no extrinsics for camera '{}' in {}; camera left out (skip it by name to silence this)",
                           (demo / ("cam_" + s)).string(), s, cal.extrinsics.string()));
      continue;
    }
    cams.push_back(s);
  }
  if (cams.empty()) throw Error(demo.string(), "no calibrated global camera folders cam_<serial>/color to import");
  auto obs = std::find(cams.begin(), cams.end(), kRiseObservationCamera);
  if (obs != cams.end()) std::rotate(cams.begin(), obs, obs + 1);
  else
    warn.add(fmt::format("RISE's observation camera {} is not in {}: the reference camera (time base, TCP, gripper) "
                         "is cam_{} (name the reference camera to choose another)",
                         kRiseObservationCamera, demo.string(), cams[0]));
  return cams;
}

std::array<double, 4> intrinsics_of(const std::string& s, const Calibration& cal, const RiseImportOptions& opt,
                                    Warnings& warn) {
  if (opt.intrinsics.count(s)) return opt.intrinsics.at(s);
  std::array<double, 4> builtin{};
  bool have_builtin = rise_builtin_intrinsics(s, &builtin);
  if (cal.intrinsics.count(s)) {
    const auto& k = cal.intrinsics.at(s);
    if (have_builtin) {
      double worst = 0;
      for (int i = 0; i < 4; ++i) worst = std::max(worst, std::abs(k[i] - builtin[i]));
      if (worst > 1e-3)
        warn.add(fmt::format("camera {}: {} (fx fy cx cy {} {} {} {}) and RISE's built-in constants ({} {} {} {}) "
                             "disagree; using intrinsics.npy (RISE's training code uses its constants; intrinsics given "
                             "for the camera override both)",
                             s, (cal.dir / "intrinsics.npy").string(), k[0], k[1], k[2], k[3], builtin[0], builtin[1],
                             builtin[2], builtin[3]));
    }
    return k;
  }
  if (have_builtin) return builtin;
  throw Error(cal.dir.string(), "no intrinsics for camera '" + s + "' (not in intrinsics.npy nor RISE's constants): " +
                                    "give the intrinsics of camera " + s + " (fx, fy, cx, cy)");
}

// The low-dim file of stream `name` at stamp t: the reference camera's folder (as RISE reads
// it), or the demo root for recorders that keep one copy there.
stdfs::path stream_dir(const stdfs::path& demo, const std::string& ref, const std::string& name, Warnings& warn) {
  stdfs::path in_cam = demo / ("cam_" + ref) / name;
  if (stdfs::is_directory(in_cam)) return in_cam;
  if (stdfs::is_directory(demo / name)) {
    warn.add(fmt::format("{}: no {}/ in the reference camera's folder; reading {}", demo.string(), name,
                         (demo / name).string()));
    return demo / name;
  }
  return {};
}

struct DemoResult {
  stdfs::path episode;
  int64_t frames = 0;
};

// The demo's metadata.json, with its numeric finish_time.
json read_demo_metadata(const stdfs::path& mp) {
  json md;
  try {
    md = json::parse(fs::read_file(mp));
  } catch (const json::parse_error& e) {
    throw Error(mp.string(), fmt::format("invalid JSON at byte {}", e.byte));
  }
  if (!md.contains("finish_time") || !md["finish_time"].is_number()) throw Error(mp.string(), "no numeric 'finish_time'");
  return md;
}

// The calibration the demo names (its timestamp.txt's first line, as RISE reads it).
std::string read_calibration_timestamp(const stdfs::path& demo) {
  stdfs::path tsp = demo / "timestamp.txt";
  if (!stdfs::exists(tsp)) throw Error(tsp.string(), "missing (it names the demo's calibration)");
  std::string calib_ts = fs::read_file(tsp);
  calib_ts = rstrip(calib_ts.substr(0, calib_ts.find('\n')));  // f.readline().rstrip()
  if (calib_ts.empty()) throw Error(tsp.string(), "empty calibration timestamp");
  return calib_ts;
}

// Camera s of the demo: its size (from its first frame), intrinsics, depth scale and pose in the
// base frame (through the calibration's chain); its colour frames' stamps up to finish in *stamps.
CameraInfo demo_camera(const stdfs::path& demo, const std::string& s, int64_t finish, const Calibration& cal,
                       const RiseImportOptions& opt, const Mat4& inhand_tcp, Warnings& warn, std::vector<int64_t>* stamps) {
  stdfs::path cam = demo / ("cam_" + s);
  auto st = png_stamps(cam / "color");
  st.erase(std::remove_if(st.begin(), st.end(), [&](int64_t t) { return t > finish; }), st.end());
  if (st.empty()) throw Error((cam / "color").string(), "no frames up to finish_time");
  stdfs::path fp = cam / "color" / (std::to_string(st[0]) + ".png");
  cv::Mat first = cv::imread(fp.string(), cv::IMREAD_COLOR);
  if (first.empty()) throw Error(fp.string(), "unreadable PNG");
  CameraInfo ci;
  ci.name = "cam_" + s;
  ci.serial = s;
  ci.model = "realsense";
  ci.width = first.cols;
  ci.height = first.rows;
  auto k = intrinsics_of(s, cal, opt, warn);
  if (!(k[0] > 0 && k[1] > 0) || k[2] < 0 || k[2] > ci.width || k[3] < 0 || k[3] > ci.height)
    throw Error(fp.string(), fmt::format("intrinsics of camera {} (fx fy cx cy {} {} {} {}) do not fit its {}x{} "
                                         "images (give the intrinsics of camera {}: fx, fy, cx, cy)",
                                         s, k[0], k[1], k[2], k[3], ci.width, ci.height, s));
  ci.K = {k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1};
  ci.depth_scale = opt.depth_scale.count(s) ? opt.depth_scale.at(s) : rise_depth_scale(s);
  Mat4 c_base = cal.cam_marker.at(s) * cal.cam_marker.at(opt.inhand_serial).inverse() * inhand_tcp * cal.tcp.inverse();
  Mat4 base_c = c_base.inverse();
  base_c.row(3) << 0, 0, 0, 1;  // rigid: the general inverse leaves rounding (0.9999999999999998) there
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) ci.base_T_cam[r * 4 + c] = base_c(r, c);
  ci.has_depth = stdfs::is_directory(cam / "depth");
  *stamps = st;
  return ci;
}

// The TCP pose (and, with grip_dir, the gripper command in metres) at each reference stamp.
void read_reference_streams(const std::vector<int64_t>& ref, const stdfs::path& tcp_dir, const stdfs::path& grip_dir,
                            std::vector<std::array<double, 7>>* tcps, std::vector<double>* grip) {
  for (int64_t t : ref) {
    stdfs::path tp = tcp_dir / (std::to_string(t) + ".npy");
    auto v = load_numbers(tp);
    pose_to_mat(v, tp.string());  // validates
    std::array<double, 7> a;
    std::copy(v.begin(), v.begin() + 7, a.begin());
    tcps->push_back(a);
    if (!grip_dir.empty()) {
      stdfs::path gp = grip_dir / (std::to_string(t) + ".npy");
      auto g = load_numbers(gp);
      if (g.empty() || !std::isfinite(g[0])) throw Error(gp.string(), "no finite gripper command");
      grip->push_back(g[0] * kRiseGripperMetresPerCommand);
    }
  }
}

// Each camera's images nearest to the reference stamp t (within the sync tolerance; a camera
// without one is counted in rep.unmatched_images and left empty).
std::vector<CameraFrame> frame_images(const stdfs::path& demo, const std::vector<std::string>& serials,
                                      const std::vector<std::vector<int64_t>>& stamps, const Meta& meta, int64_t t,
                                      const RiseImportOptions& opt, RiseImportReport& rep) {
  std::vector<CameraFrame> imgs(serials.size());
  for (size_t c = 0; c < serials.size(); ++c) {
    const auto& st = stamps[c];
    auto it = std::lower_bound(st.begin(), st.end(), t);
    int64_t best = -1;
    double bd = 1e18;
    for (auto j = (it == st.begin() ? it : it - 1); j != st.end() && j <= it; ++j)
      if (std::abs(static_cast<double>(*j - t)) < bd) { bd = std::abs(static_cast<double>(*j - t)); best = *j; }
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
      if (imgs[c].depth.size() != imgs[c].color.size())
        throw Error(dp.string(), fmt::format("depth is {}x{} but colour is {}x{}: depth must be aligned to colour",
                                             imgs[c].depth.cols, imgs[c].depth.rows, imgs[c].color.cols,
                                             imgs[c].color.rows));
    }
  }
  return imgs;
}

// derived/action_gripper.npy, aligned with action_tcp: frame i's gripper action is the command at frame i+1.
void write_gripper_action(const stdfs::path& epdir, const std::vector<double>& grip, const stdfs::path& grip_dir) {
  std::vector<double> action(grip.size());
  for (size_t i = 0; i < grip.size(); ++i) action[i] = grip[std::min(i + 1, grip.size() - 1)];
  Episode ep = Episode::open(epdir);
  write_derived(ep, "action_gripper",
                npy::serialize(npy::from_doubles(action, {static_cast<int64_t>(action.size())})),
                {{"source", grip_dir.string()},
                 {"meaning", "gripper width action (m) of each frame, aligned with action_tcp: the command at the "
                             "next frame, decoded as command / 1000 * 0.095"}});
}

DemoResult import_demo(const Demo& d, const stdfs::path& root, const stdfs::path& out, const RiseImportOptions& opt,
                       const Mat4& inhand_tcp, std::map<std::string, Calibration>& calibs, RiseImportReport& rep,
                       Warnings& warn, std::vector<InputRecord>& inputs) {
  const stdfs::path& demo = d.dir;
  stdfs::path mp = demo / "metadata.json";
  json md = read_demo_metadata(mp);
  const int64_t finish = md["finish_time"].get<int64_t>();
  const std::string calib_ts = read_calibration_timestamp(demo);
  stdfs::path cdir = root / "calib" / calib_ts;
  if (!stdfs::is_directory(cdir)) throw Error(cdir.string(), "calibration directory named by timestamp.txt not found");
  if (!calibs.count(calib_ts)) {
    calibs.emplace(calib_ts, load_calibration(cdir, opt.inhand_serial));
    inputs.push_back({"rise_extrinsics", calibs.at(calib_ts).extrinsics.string(),
                      sha256_file(calibs.at(calib_ts).extrinsics.string())});
  }
  Calibration& cal = calibs.at(calib_ts);
  const auto serials = choose_cameras(demo, cal, opt, warn);
  const std::string& ref_serial = serials[0];

  Meta meta;
  meta.task = opt.task;
  meta.source = "import-rise";
  meta.operator_name = md.value("operator", "");
  meta.robot = "flexiv_rizon4";
  meta.control_rate_hz = opt.control_rate_hz;
  std::vector<std::vector<int64_t>> stamps;
  for (const auto& s : serials) {
    std::vector<int64_t> st;
    meta.cameras.push_back(demo_camera(demo, s, finish, cal, opt, inhand_tcp, warn, &st));
    stamps.push_back(st);
  }
  // The marker's pose in the base frame, the same through every camera of the chain.
  convert_calibration(cal, out, calib_ts, meta.cameras,
                      cal.tcp * inhand_tcp.inverse() * cal.cam_marker.at(opt.inhand_serial));
  const auto& ref = stamps[0];
  stdfs::path tcp_dir = stream_dir(demo, ref_serial, "tcp", warn);
  if (tcp_dir.empty()) throw Error((demo / ("cam_" + ref_serial)).string(), "no tcp/ folder for the reference camera");
  stdfs::path grip_dir = stream_dir(demo, ref_serial, "gripper_command", warn);
  if (grip_dir.empty())
    warn.add(fmt::format("{}: no gripper_command/ folder; imported without a gripper action", demo.string()));

  std::vector<std::array<double, 7>> tcps;
  std::vector<double> grip;
  read_reference_streams(ref, tcp_dir, grip_dir, &tcps, &grip);
  meta.hand = grip_dir.empty() ? "none" : "gripper";
  meta.extra = {{"rise_demo", demo.string()},
                {"rise_part", d.part},
                {"rise_metadata", md},
                {"calib_timestamp", calib_ts},
                {"reference_camera", ref_serial},
                {"calibration", {{"dir", cal.converted_dir}, {"sha256", cal.converted_sha256}}},
                {"action_tcp", "the TCP pose measured at the next frame (RISE's action)"},
                {"missing_fields", {"joints", "hand", "action_hand"}}};
  meta.notes = "imported from the RISE layout; joints and hand joints are not recorded there (zeros); the arm "
               "action is the next measured TCP pose; the gripper action is derived/action_gripper.npy";
  meta.start_time_unix = ref[0] / 1000.0;
  stdfs::path epdir = out / Dataset::next_episode_name(out);
  Writer w(epdir, meta);
  for (size_t i = 0; i < ref.size(); ++i) {
    Frame f;
    f.t = (ref[i] - ref[0]) / 1000.0;
    f.tcp = tcps[i];
    f.action_tcp = tcps[std::min(i + 1, tcps.size() - 1)];
    f.joints.assign(7, 0.0);
    f.clutch = 1;
    w.append(f, frame_images(demo, serials, stamps, meta, ref[i], opt, rep));
  }
  Annotations ann;
  // RISE's datasets hold the demonstrations it trains on, every one of them: marked success.
  ann.outcome = "success";
  ann.notes = "imported from RISE: a demonstration of its training data (RISE records no outcome; finish_time ends it)";
  w.close(ann);
  if (!grip.empty()) write_gripper_action(epdir, grip, grip_dir);
  inputs.push_back({"rise_demo", demo.string(), sha256_file(mp.string())});
  return {epdir, static_cast<int64_t>(ref.size())};
}

}  // namespace

RiseImportReport import_rise(const stdfs::path& root, const stdfs::path& out, const RiseImportOptions& opt) {
  if (stdfs::exists(out) && !stdfs::is_empty(out)) throw Error(out.string(), "output exists and is not empty");
  auto demos = find_demos(root, opt.split);
  if (demos.empty()) throw Error(root.string(), "no RISE demos found (directories with metadata.json)");
  Mat4 inhand_tcp = mat4_from(std::vector<double>(opt.inhand_cam_tcp.begin(), opt.inhand_cam_tcp.end()), "the in-hand camera's TCP transform");
  {
    Eigen::Matrix3d R = inhand_tcp.block<3, 3>(0, 0);
    if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6 || std::abs(R.determinant() - 1) > 1e-6 ||
        inhand_tcp.row(3) != Eigen::RowVector4d(0, 0, 0, 1))
      throw Error("in-hand camera TCP transform", "not a rigid transform (rotation part must be orthonormal, last row 0 0 0 1)");
  }
  RiseImportReport rep;
  Warnings warn{&rep.warnings, {}};
  std::vector<InputRecord> inputs;
  std::map<std::string, Calibration> calibs;
  std::map<std::string, std::vector<std::string>> parts;  // RISE part -> dq episode names
  Progress prog("import-rise", static_cast<int64_t>(demos.size()), "episodes");
  fs::make_dirs(out);
  for (const auto& d : demos) {
    auto r = import_demo(d, root, out, opt, inhand_tcp, calibs, rep, warn, inputs);
    parts[d.part].push_back(r.episode.filename().string());
    rep.episodes++;
    rep.frames += r.frames;
    prog.advance();
  }
  prog.finish();
  Dataset::write_index(out);
  if (opt.split == "every" && (parts.count("train") || parts.count("val"))) {
    // RISE's own split; demos only in all/ count as training data.
    std::vector<std::string> train = parts["train"], val = parts["val"];
    train.insert(train.end(), parts["all"].begin(), parts["all"].end());
    std::sort(train.begin(), train.end());
    auto ds = Dataset::open(out);
    json j = {{"schema", "dq.split"},
              {"train", train},
              {"val", val},
              {"source", "RISE's train/ and val/ folders"},
              {"provenance", make_provenance({{"dataset", out.string(), ds.fingerprint()}})}};
    stdfs::path sp = out / "splits" / "rise.json";
    fs::make_dirs(sp.parent_path());
    fs::atomic_write(sp, j.dump(2) + "\n");
    rep.split_file = sp.string();
  }
  write_provenance(out.string(), inputs, {{"importer", "import-rise"}, {"split", opt.split}});
  return rep;
}

}  // namespace dq::episode
