#include "perception/cloud.h"

#include <algorithm>

#include <fmt/format.h>

#include "core/error.h"

namespace dq::perception {

PointCloud backproject(const cv::Mat& depth, const cv::Mat& color, const episode::CameraInfo& cam,
                       const BackprojectOptions& opt) {
  if (depth.type() != CV_16UC1 || depth.cols != cam.width || depth.rows != cam.height)
    throw Error(cam.name, fmt::format("depth must be {}x{} uint16, got {}x{} type {}", cam.width, cam.height, depth.cols,
                                      depth.rows, depth.type()));
  bool has_color = !color.empty();
  if (has_color && (color.type() != CV_8UC3 || color.size() != depth.size()))
    throw Error(cam.name, "color image does not match the depth image");
  if (opt.stride < 1) throw UsageError("stride must be >= 1");
  const double fx = cam.K[0], fy = cam.K[4], cx = cam.K[2], cy = cam.K[5];
  if (!(fx > 0 && fy > 0)) throw Error(cam.name, "intrinsics have non-positive focal length");
  const float scale = static_cast<float>(cam.depth_scale);
  PointCloud out;
  const int64_t cap = static_cast<int64_t>((depth.rows + opt.stride - 1) / opt.stride) * ((depth.cols + opt.stride - 1) / opt.stride);
  out.xyz.resize(cap, 3);
  out.rgb.resize(cap, 3);
  int64_t n = 0;
  const float ifx = static_cast<float>(1.0 / fx), ify = static_cast<float>(1.0 / fy);
  for (int v = 0; v < depth.rows; v += opt.stride) {
    const uint16_t* d = depth.ptr<uint16_t>(v);
    const cv::Vec3b* c = has_color ? color.ptr<cv::Vec3b>(v) : nullptr;
    const float yv = (static_cast<float>(v) - static_cast<float>(cy)) * ify;
    for (int u = 0; u < depth.cols; u += opt.stride) {
      if (!d[u]) continue;
      float z = d[u] * scale;
      if (z < opt.min_depth_m || z > opt.max_depth_m) continue;
      out.xyz(n, 0) = (static_cast<float>(u) - static_cast<float>(cx)) * ifx * z;
      out.xyz(n, 1) = yv * z;
      out.xyz(n, 2) = z;
      if (c) {
        out.rgb(n, 0) = c[u][2] / 255.0f;
        out.rgb(n, 1) = c[u][1] / 255.0f;
        out.rgb(n, 2) = c[u][0] / 255.0f;
      } else {
        out.rgb.row(n).setZero();
      }
      ++n;
    }
  }
  out.xyz.conservativeResize(n, 3);
  out.rgb.conservativeResize(n, 3);
  return out;
}

Eigen::Matrix4d to_matrix(const std::array<double, 16>& a) {
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = a[r * 4 + c];
  return m;
}

void transform_in_place(PointCloud& cloud, const std::array<double, 16>& T) {
  Eigen::Matrix4d m = to_matrix(T);
  Eigen::Matrix3f R = m.block<3, 3>(0, 0).cast<float>();
  Eigen::RowVector3f t = m.block<3, 1>(0, 3).transpose().cast<float>();
  cloud.xyz = (cloud.xyz * R.transpose()).rowwise() + t;
}

PointCloud crop(const PointCloud& cloud, const Box& box) {
  PointCloud out;
  out.xyz.resize(cloud.size(), 3);
  out.rgb.resize(cloud.size(), 3);
  int64_t n = 0;
  for (int64_t i = 0; i < cloud.size(); ++i) {
    if (!box.contains(cloud.xyz.row(i).transpose())) continue;
    out.xyz.row(n) = cloud.xyz.row(i);
    out.rgb.row(n) = cloud.rgb.row(i);
    ++n;
  }
  out.xyz.conservativeResize(n, 3);
  out.rgb.conservativeResize(n, 3);
  return out;
}

PointCloud concat(const std::vector<PointCloud>& clouds) {
  int64_t n = 0;
  for (const auto& c : clouds) n += c.size();
  PointCloud out;
  out.xyz.resize(n, 3);
  out.rgb.resize(n, 3);
  int64_t o = 0;
  for (const auto& c : clouds) {
    out.xyz.middleRows(o, c.size()) = c.xyz;
    out.rgb.middleRows(o, c.size()) = c.rgb;
    o += c.size();
  }
  return out;
}

PointCloud frames_cloud(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                        const Box& workspace, const BackprojectOptions& opt, const std::vector<int>& cameras) {
  if (frames.size() != infos.size())
    throw Error(fmt::format("{} camera frames for {} cameras", frames.size(), infos.size()));
  std::vector<int> cams = cameras;
  if (cams.empty())
    for (int c = 0; c < static_cast<int>(infos.size()); ++c)
      if (infos[c].has_depth) cams.push_back(c);
  std::vector<PointCloud> parts;
  for (int c : cams) {
    if (frames.at(c).depth.empty()) continue;
    PointCloud p = backproject(frames[c].depth, frames[c].color, infos[c], opt);
    transform_in_place(p, infos[c].base_T_cam);
    parts.push_back(crop(p, workspace));
  }
  return concat(parts);
}

void CloudBuffer::reserve(int64_t cap) {
  n = 0;
  if (cap <= capacity()) return;
  xyz.resize(cap, 3);
  rgb.resize(cap, 3);
}

namespace {
int64_t frame_points(int w, int h, int stride) {
  return static_cast<int64_t>((h + stride - 1) / stride) * ((w + stride - 1) / stride);
}
void check_frame(const cv::Mat& depth, const cv::Mat& color, const episode::CameraInfo& cam, const BackprojectOptions& opt) {
  if (depth.type() != CV_16UC1 || depth.cols != cam.width || depth.rows != cam.height)
    throw Error(cam.name, fmt::format("depth must be {}x{} uint16, got {}x{} type {}", cam.width, cam.height, depth.cols,
                                      depth.rows, depth.type()));
  if (!color.empty() && (color.type() != CV_8UC3 || color.size() != depth.size()))
    throw Error(cam.name, "color image does not match the depth image");
  if (opt.stride < 1) throw UsageError("stride must be >= 1");
  if (!(cam.K[0] > 0 && cam.K[4] > 0)) throw Error(cam.name, "intrinsics have non-positive focal length");
}
}  // namespace

int64_t CloudBuffer::max_points(const std::vector<episode::CameraInfo>& infos, const BackprojectOptions& opt,
                                const std::vector<int>& cameras) {
  if (opt.stride < 1) throw UsageError("stride must be >= 1");
  int64_t n = 0;
  for (int c = 0; c < static_cast<int>(infos.size()); ++c) {
    bool use = cameras.empty() ? infos[c].has_depth : std::find(cameras.begin(), cameras.end(), c) != cameras.end();
    if (use) n += frame_points(infos[c].width, infos[c].height, opt.stride);
  }
  return n;
}

void frames_cloud_into(const std::vector<episode::CameraFrame>& frames, const std::vector<episode::CameraInfo>& infos,
                       const Box& workspace, const BackprojectOptions& opt, const std::vector<int>& cameras,
                       CloudBuffer* out) {
  if (frames.size() != infos.size())
    throw Error(fmt::format("{} camera frames for {} cameras", frames.size(), infos.size()));
  const int ncam = static_cast<int>(infos.size());
  int64_t need = 0;
  for (int c = 0; c < ncam; ++c) {
    bool use = cameras.empty() ? infos[c].has_depth : std::find(cameras.begin(), cameras.end(), c) != cameras.end();
    if (use && !frames[c].depth.empty()) need += frame_points(frames[c].depth.cols, frames[c].depth.rows, std::max(1, opt.stride));
  }
  if (need > out->capacity()) out->reserve(need);
  out->n = 0;
  int64_t n = 0;
  for (int c = 0; c < ncam; ++c) {
    bool use = cameras.empty() ? infos[c].has_depth : std::find(cameras.begin(), cameras.end(), c) != cameras.end();
    if (!use) continue;
    const cv::Mat& depth = frames[c].depth;
    const cv::Mat& color = frames[c].color;
    if (depth.empty()) continue;
    const episode::CameraInfo& cam = infos[c];
    check_frame(depth, color, cam, opt);
    const bool has_color = !color.empty();
    const float cx = static_cast<float>(cam.K[2]), cy = static_cast<float>(cam.K[5]);
    const float ifx = static_cast<float>(1.0 / cam.K[0]), ify = static_cast<float>(1.0 / cam.K[4]);
    const float scale = static_cast<float>(cam.depth_scale);
    const auto& T = cam.base_T_cam;
    float R[9], t[3];
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) R[3 * r + k] = static_cast<float>(T[4 * r + k]);
      t[r] = static_cast<float>(T[4 * r + 3]);
    }
    for (int v = 0; v < depth.rows; v += opt.stride) {
      const uint16_t* d = depth.ptr<uint16_t>(v);
      const cv::Vec3b* col = has_color ? color.ptr<cv::Vec3b>(v) : nullptr;
      const float yv = (static_cast<float>(v) - cy) * ify;
      for (int u = 0; u < depth.cols; u += opt.stride) {
        if (!d[u]) continue;
        const float z = d[u] * scale;
        if (z < opt.min_depth_m || z > opt.max_depth_m) continue;
        const float x = (static_cast<float>(u) - cx) * ifx * z, y = yv * z;
        const Eigen::Vector3f p(R[0] * x + R[1] * y + R[2] * z + t[0], R[3] * x + R[4] * y + R[5] * z + t[1],
                                R[6] * x + R[7] * y + R[8] * z + t[2]);
        if (!workspace.contains(p)) continue;
        out->xyz(n, 0) = p[0];
        out->xyz(n, 1) = p[1];
        out->xyz(n, 2) = p[2];
        if (col) {
          out->rgb(n, 0) = col[u][2] / 255.0f;
          out->rgb(n, 1) = col[u][1] / 255.0f;
          out->rgb(n, 2) = col[u][0] / 255.0f;
        } else {
          out->rgb(n, 0) = out->rgb(n, 1) = out->rgb(n, 2) = 0.0f;
        }
        ++n;
      }
    }
  }
  out->n = n;
}

PointCloud episode_cloud(const episode::Episode& ep, int64_t frame, const Box& workspace, const BackprojectOptions& opt,
                         const std::vector<int>& cameras) {
  std::vector<episode::CameraFrame> frames(ep.meta().cameras.size());
  std::vector<int> cams = cameras;
  if (cams.empty())
    for (int c = 0; c < static_cast<int>(ep.meta().cameras.size()); ++c)
      if (ep.meta().cameras[c].has_depth) cams.push_back(c);
  for (int c : cams) frames[c] = ep.images(frame, c);
  return frames_cloud(frames, ep.meta().cameras, workspace, opt, cams);
}

}  // namespace dq::perception
