// robomimic's HDF5 layout (robomimic/utils/dataset.py, docs "datasets/overview"): one file,
//   data            attrs total (samples), env_args (JSON: env_name, type, env_kwargs)
//   data/demo_N     attrs num_samples; obs/<key>, next_obs/<key> (the following frame's, the last
//                   repeated), actions, rewards (1 at the last frame of a successful episode),
//                   dones (1 at the last frame), states (the low-dim state)
//   mask/train, mask/valid   demo names (fixed-length byte strings, as robomimic's filter keys)
// obs keys: robot0_eef_pos (3), robot0_eef_quat (4, x y z w as robosuite orders it), robot0_joint_pos
// (arm_dof), robot0_hand_pos (6 hand joints, rad), tcp (dq's x y z qw qx qy qz), optional
// <camera>_image (H x W x 3 uint8 RGB; attrs K, base_T_cam, depth_scale) and point_cloud (P x 6).
// actions: action_tcp (x y z qw qx qy qz) + action_hand (rad): absolute targets, not robosuite's
// normalised deltas.
#include <hdf5.h>

#include <algorithm>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "exports/dataset_export.h"
#include "exports/internal/common.h"

namespace dq::exports {

namespace stdfs = std::filesystem;
using nlohmann::json;

namespace {

// An HDF5 handle closed by its owner.
struct H {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  H(hid_t i, herr_t (*c)(hid_t), const std::string& where, const std::string& what) : id(i), close(c) {
    if (id < 0) throw Error(where, "HDF5: could not " + what);
  }
  ~H() {
    if (id >= 0 && close) close(id);
  }
  H(const H&) = delete;
  H& operator=(const H&) = delete;
  operator hid_t() const { return id; }
};

class File {
 public:
  explicit File(const stdfs::path& p) : where_(p.string()), f_(H5Fcreate(where_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose, where_, "create the file") {}
  hid_t id() const { return f_; }
  const std::string& where() const { return where_; }

  hid_t group(hid_t parent, const std::string& name) {
    groups_.push_back(std::make_unique<H>(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                                          where_, "create group " + name));
    return *groups_.back();
  }
  // A whole dataset of doubles / floats / bytes with this shape.
  void write(hid_t parent, const std::string& name, hid_t type, const std::vector<hsize_t>& shape, const void* data,
             const json& attrs = nullptr) {
    H space(H5Screate_simple(static_cast<int>(shape.size()), shape.data(), nullptr), H5Sclose, where_, "make a dataspace");
    H plist(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, where_, "make a property list");
    hsize_t total = 1;
    for (auto d : shape) total *= d;
    if (shape.size() >= 3 && total > 0) {  // images, clouds: one chunk per frame, deflated
      std::vector<hsize_t> chunk = shape;
      chunk[0] = 1;
      H5Pset_chunk(plist, static_cast<int>(chunk.size()), chunk.data());
      H5Pset_deflate(plist, 4);
    }
    H d(H5Dcreate2(parent, name.c_str(), type, space, H5P_DEFAULT, plist, H5P_DEFAULT), H5Dclose, where_,
        "create dataset " + name);
    if (total > 0 && H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
      throw Error(where_, "HDF5: could not write dataset " + name);
    if (attrs.is_object())
      for (const auto& [k, v] : attrs.items()) attr(d, k, v);
  }
  // An attribute: integers and numbers as scalars, arrays of numbers as 1-D or 2-D float64,
  // anything else as a variable-length UTF-8 string (objects as JSON).
  void attr(hid_t obj, const std::string& name, const json& v) {
    if (v.is_number_integer()) {
      const int64_t x = v.get<int64_t>();
      H s(H5Screate(H5S_SCALAR), H5Sclose, where_, "make a dataspace");
      H a(H5Acreate2(obj, name.c_str(), H5T_NATIVE_INT64, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose, where_, "create attribute " + name);
      H5Awrite(a, H5T_NATIVE_INT64, &x);
    } else if (v.is_array() && !v.empty() && (v[0].is_number() || v[0].is_array())) {
      std::vector<double> flat;
      std::vector<hsize_t> shape = {v.size()};
      if (v[0].is_array()) shape.push_back(v[0].size());
      for (const auto& r : v)
        if (r.is_array()) for (const auto& x : r) flat.push_back(x.get<double>());
        else flat.push_back(r.get<double>());
      H s(H5Screate_simple(static_cast<int>(shape.size()), shape.data(), nullptr), H5Sclose, where_, "make a dataspace");
      H a(H5Acreate2(obj, name.c_str(), H5T_NATIVE_DOUBLE, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose, where_, "create attribute " + name);
      H5Awrite(a, H5T_NATIVE_DOUBLE, flat.data());
    } else {
      const std::string text = v.is_string() ? v.get<std::string>() : v.dump();
      H t(H5Tcopy(H5T_C_S1), H5Tclose, where_, "make a string type");
      H5Tset_size(t, H5T_VARIABLE);
      H5Tset_cset(t, H5T_CSET_UTF8);
      H s(H5Screate(H5S_SCALAR), H5Sclose, where_, "make a dataspace");
      H a(H5Acreate2(obj, name.c_str(), t, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose, where_, "create attribute " + name);
      const char* p = text.c_str();
      H5Awrite(a, t, &p);
    }
  }
  // Fixed-length byte strings (robomimic's filter keys).
  void strings(hid_t parent, const std::string& name, const std::vector<std::string>& v) {
    size_t w = 1;
    for (const auto& s : v) w = std::max(w, s.size());
    std::string buf(v.size() * w, '\0');
    for (size_t i = 0; i < v.size(); ++i) std::copy(v[i].begin(), v[i].end(), buf.begin() + static_cast<long>(i * w));
    H t(H5Tcopy(H5T_C_S1), H5Tclose, where_, "make a string type");
    H5Tset_size(t, w);
    H5Tset_strpad(t, H5T_STR_NULLPAD);
    write(parent, name, t, {v.size()}, buf.data());
  }

 private:
  std::string where_;
  H f_;
  std::vector<std::unique_ptr<H>> groups_;
};

}  // namespace

void export_robomimic(const ExportOptions& o, const stdfs::path& out) {
  auto eps = internal::open_episodes(o.episodes, o.images);
  const auto& m0 = eps.front().meta();
  const int dof = m0.arm_dof;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors become dq::Error lines, not HDF5's stack dumps
  if (stdfs::exists(out)) throw Error(out.string(), "exists (choose another output file)");
  if (!out.parent_path().empty()) fs::make_dirs(out.parent_path());
  const stdfs::path tmp = out.string() + ".partial";
  int64_t total = 0;
  std::vector<std::string> train, valid;
  {
    File f(tmp);
    const hid_t data = f.group(f.id(), "data");
    json cams = json::array();
    for (const auto& c : m0.cameras) cams.push_back(internal::camera_json(c));
    Progress prog("export robomimic", static_cast<int64_t>(eps.size()), "episodes");
    for (size_t e = 0; e < eps.size(); ++e) {
      const auto& ep = eps[e];
      const int64_t n = ep.num_frames();
      const std::string demo = fmt::format("demo_{}", e);
      (std::find(o.valid.begin(), o.valid.end(), ep.name()) != o.valid.end() ? valid : train).push_back(demo);
      const hid_t g = f.group(data, demo);
      f.attr(g, "num_samples", n);
      f.attr(g, "dq_episode", ep.name());
      f.attr(g, "outcome", ep.annotations().outcome);
      const hid_t obs = f.group(g, "obs"), next = f.group(g, "next_obs");
      // Low-dim, row k of frame k (next_obs: of frame k + 1, the last repeated).
      auto lowdim = [&](hid_t grp, int64_t shift) {
        std::vector<double> pos, quat, joints, hand, tcp;
        for (int64_t k = 0; k < n; ++k) {
          const auto& fr = ep.frame(std::min(k + shift, n - 1));
          pos.insert(pos.end(), fr.tcp.begin(), fr.tcp.begin() + 3);
          quat.insert(quat.end(), {fr.tcp[4], fr.tcp[5], fr.tcp[6], fr.tcp[3]});
          joints.insert(joints.end(), fr.joints.begin(), fr.joints.end());
          hand.insert(hand.end(), fr.hand.begin(), fr.hand.end());
          tcp.insert(tcp.end(), fr.tcp.begin(), fr.tcp.end());
        }
        const hsize_t N = static_cast<hsize_t>(n);
        f.write(grp, "robot0_eef_pos", H5T_NATIVE_DOUBLE, {N, 3}, pos.data());
        f.write(grp, "robot0_eef_quat", H5T_NATIVE_DOUBLE, {N, 4}, quat.data());
        f.write(grp, "robot0_joint_pos", H5T_NATIVE_DOUBLE, {N, static_cast<hsize_t>(dof)}, joints.data());
        f.write(grp, "robot0_hand_pos", H5T_NATIVE_DOUBLE, {N, episode::kHandDof}, hand.data());
        f.write(grp, "tcp", H5T_NATIVE_DOUBLE, {N, 7}, tcp.data());
        for (size_t c = 0; o.images && c < m0.cameras.size(); ++c) {
          const auto& cam = m0.cameras[c];
          if (!cam.has_color) continue;
          std::string px;
          for (int64_t k = 0; k < n; ++k) px += internal::rgb_bytes(ep.images(std::min(k + shift, n - 1), static_cast<int>(c)).color);
          if (px.size() != N * static_cast<hsize_t>(cam.width * cam.height * 3))
            throw Error(ep.dir().string(), "camera " + cam.name + ": image size differs from its meta.json");
          const json cj = internal::camera_json(cam);
          f.write(grp, cam.name + "_image", H5T_NATIVE_UINT8,
                  {N, static_cast<hsize_t>(cam.height), static_cast<hsize_t>(cam.width), 3}, px.data(),
                  {{"K", cj["K"]}, {"base_T_cam", cj["base_T_cam"]}, {"depth_scale", cam.depth_scale}});
        }
        if (o.cloud_points > 0) {
          std::vector<float> pts;
          for (int64_t k = 0; k < n; ++k) {
            const auto c = fixed_size_cloud(ep, std::min(k + shift, n - 1), o.cloud, o.cloud_points);
            pts.insert(pts.end(), c.begin(), c.end());
          }
          f.write(grp, "point_cloud", H5T_NATIVE_FLOAT, {N, static_cast<hsize_t>(o.cloud_points), 6}, pts.data(),
                  {{"columns", "x y z (m, base frame) r g b (0..1)"}});
        }
      };
      lowdim(obs, 0);
      lowdim(next, 1);
      std::vector<double> actions, states, rewards(static_cast<size_t>(n), 0.0);
      std::vector<int64_t> dones(static_cast<size_t>(n), 0);
      for (const auto& fr : ep.frames()) {
        actions.insert(actions.end(), fr.action_tcp.begin(), fr.action_tcp.end());
        actions.insert(actions.end(), fr.action_hand.begin(), fr.action_hand.end());
        states.insert(states.end(), fr.tcp.begin(), fr.tcp.end());
        states.insert(states.end(), fr.hand.begin(), fr.hand.end());
      }
      if (n > 0) {
        dones.back() = 1;
        if (ep.annotations().outcome == "success") rewards.back() = 1.0;
      }
      const hsize_t N = static_cast<hsize_t>(n);
      f.write(g, "actions", H5T_NATIVE_DOUBLE, {N, kStateDim}, actions.data(),
              {{"columns", "action_tcp x y z qw qx qy qz (m, base frame) + action_hand (rad)"}});
      f.write(g, "states", H5T_NATIVE_DOUBLE, {N, kStateDim}, states.data(),
              {{"columns", "tcp x y z qw qx qy qz + hand (rad)"}});
      f.write(g, "rewards", H5T_NATIVE_DOUBLE, {N}, rewards.data());
      f.write(g, "dones", H5T_NATIVE_INT64, {N}, dones.data());
      total += n;
      prog.advance();
    }
    prog.finish();
    f.attr(data, "total", total);
    f.attr(data, "env_args", json{{"env_name", m0.task},
                                  {"type", 0},
                                  {"env_kwargs", {{"source", m0.source}, {"robot", m0.robot}, {"hand", m0.hand},
                                                  {"control_rate_hz", m0.control_rate_hz}, {"cameras", cams}}}}
                                 .dump());
    f.attr(data, "dq_source", o.dataset);
    f.attr(data, "hand_joint_names", json(episode::kHandJointNames).dump());
    const hid_t mask = f.group(f.id(), "mask");
    f.strings(mask, "train", train);
    f.strings(mask, "valid", valid);
  }
  std::error_code ec;
  stdfs::rename(tmp, out, ec);
  if (ec) throw Error(out.string(), "could not move the export into place: " + ec.message());
}

}  // namespace dq::exports
