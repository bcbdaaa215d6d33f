// An Intel RealSense RGB-D camera through librealsense2 (camera.h), compiled only when CMake finds
// realsense2 (it is not a Debian package). Colour BGR8 and depth Z16 at the rig's width, height and
// rate; depth aligned to colour (rs2::align), so the episode's intrinsics are the colour stream's;
// the depth scale from the depth sensor; each frame stamped on the steady clock — from the
// camera's hardware clock when it runs in the global time domain (system-clock correlated),
// otherwise at arrival. With a `source` (a .bag recording from the RealSense Viewer or rs-record)
// the recording is played instead of a device, in real time and looped, through the same path:
// its streams as recorded (colour BGR8 or RGB8, turned to BGR), its serial and intrinsics.
#include <librealsense2/rs.hpp>

#include <chrono>
#include <exception>
#include <filesystem>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/log.h"
#include "hw/internal/recent_frames.h"
#include "hw/internal/realsense_camera.h"

namespace dq::hw::internal {

namespace {

double steady_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
double system_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
}

class RealSenseCamera : public Camera {
 public:
  RealSenseCamera(const CameraSpec& spec, const std::string& rig_path)
      : where_(fmt::format("camera {} (realsense {})", spec.name,
                           !spec.source.empty() ? spec.source : spec.serial.empty() ? "any" : spec.serial)),
        align_(RS2_STREAM_COLOR) {
    try {
      if (!spec.source.empty()) {
        open_recording(spec, rig_path);
        return;
      }
      rs2::context ctx;
      const rs2::device_list devs = ctx.query_devices();
      std::string serial = spec.serial, attached;
      bool found = false;
      for (uint32_t i = 0; i < devs.size(); ++i) {
        const std::string s = devs[i].get_info(RS2_CAMERA_INFO_SERIAL_NUMBER);
        attached += (attached.empty() ? "" : ", ") + s;
        found = found || s == serial;
      }
      if (serial.empty()) {
        if (devs.size() != 1)
          throw Error(rig_path, fmt::format("camera {}: no serial given and {} RealSense devices attached ({})", spec.name,
                                            devs.size(), attached.empty() ? "none" : attached));
        serial = devs[0].get_info(RS2_CAMERA_INFO_SERIAL_NUMBER);
      } else if (!found) {
        throw Error(rig_path, fmt::format("camera {}: no RealSense with serial {} (attached: {})", spec.name, serial,
                                          attached.empty() ? "none" : attached));
      }
      rs2::config cfg;
      cfg.enable_device(serial);
      cfg.enable_stream(RS2_STREAM_COLOR, spec.width, spec.height, RS2_FORMAT_BGR8, spec.fps);
      cfg.enable_stream(RS2_STREAM_DEPTH, spec.width, spec.height, RS2_FORMAT_Z16, spec.fps);
      profile_ = pipe_.start(cfg, [this](const rs2::frame& f) { on_frames(f); });
      started_ = true;
      describe(spec, serial);
    } catch (const rs2::error& e) {
      throw Error(where_, fmt::format("librealsense2: {} ({})", e.what(), e.get_failed_function()));
    }
  }
  ~RealSenseCamera() override {
    if (!started_) return;
    try {
      pipe_.stop();  // no callback runs after this returns
    } catch (const std::exception&) {
    }
  }

  std::string driver() const override { return "realsense"; }
  const episode::CameraInfo& info() const override { return info_; }

  int64_t grab(episode::CameraFrame& f, double* stamp, double timeout_s) override {
    return recent_.copy_newest(f, stamp, timeout_s, where_);
  }
  int64_t grab_nearest(double target, episode::CameraFrame& f, double* stamp, double timeout_s) override {
    return recent_.copy_nearest(target, f, stamp, timeout_s, where_);
  }

 private:
  // A .bag recording instead of a device: its own streams (a recording has the profiles it was
  // made with; asking for others fails), played in real time and looped.
  void open_recording(const CameraSpec& spec, const std::string& rig_path) {
    if (!std::filesystem::is_regular_file(spec.source))
      throw Error(rig_path, fmt::format("camera {}: no RealSense recording {}", spec.name, spec.source));
    rs2::config cfg;
    cfg.enable_device_from_file(spec.source, /*repeat_playback=*/true);
    cfg.enable_stream(RS2_STREAM_COLOR);
    cfg.enable_stream(RS2_STREAM_DEPTH);
    // The colour format is known before the first frame arrives on librealsense's thread.
    const rs2_format fmt = cfg.resolve(pipe_).get_stream(RS2_STREAM_COLOR).format();
    if (fmt != RS2_FORMAT_BGR8 && fmt != RS2_FORMAT_RGB8)
      throw Error(where_, fmt::format("colour stream in {}: BGR8 or RGB8 is needed", rs2_format_to_string(fmt)));
    rgb_ = fmt == RS2_FORMAT_RGB8;
    from_file_ = true;
    profile_ = pipe_.start(cfg, [this](const rs2::frame& f) { on_frames(f); });
    started_ = true;
    const rs2::device dev = profile_.get_device();
    describe(spec, dev.supports(RS2_CAMERA_INFO_SERIAL_NUMBER) ? dev.get_info(RS2_CAMERA_INFO_SERIAL_NUMBER) : "");
  }

  void describe(const CameraSpec& spec, const std::string& serial) {
    const auto vsp = profile_.get_stream(RS2_STREAM_COLOR).as<rs2::video_stream_profile>();
    const rs2_intrinsics in = vsp.get_intrinsics();
    info_.name = spec.name;
    info_.serial = serial;
    const rs2::device dev = profile_.get_device();
    std::string model = dev.supports(RS2_CAMERA_INFO_NAME) ? dev.get_info(RS2_CAMERA_INFO_NAME) : "RealSense";
    const std::string prefix = "Intel RealSense ";
    if (model.rfind(prefix, 0) == 0) model = model.substr(prefix.size());
    info_.model = model;
    info_.width = in.width;
    info_.height = in.height;
    info_.K = {in.fx, 0, in.ppx, 0, in.fy, in.ppy, 0, 0, 1};
    bool any = false;
    for (float c : in.coeffs) any = any || c != 0.0f;
    if (any && in.model == RS2_DISTORTION_BROWN_CONRADY) {
      info_.distortion.assign(in.coeffs, in.coeffs + 5);  // k1 k2 p1 p2 k3, OpenCV's order
    } else if (any) {
      log::warn("{}: colour distortion model {} is not plumb-bob; recorded without distortion", where_,
                rs2_distortion_to_string(in.model));
    }
    info_.depth_scale = dev.first<rs2::depth_sensor>().get_depth_scale();
    info_.has_color = info_.has_depth = true;
  }

  // On librealsense's thread: align depth to colour, copy both, stamp.
  void on_frames(const rs2::frame& f) {
    try {
      const auto fs = f.as<rs2::frameset>();
      if (!fs) return;
      rs2::frameset aligned = align_.process(fs);
      const rs2::video_frame c = aligned.get_color_frame();
      const rs2::depth_frame d = aligned.get_depth_frame();
      if (!c || !d) return;
      // How long ago the camera took it, from its system-correlated clock: a live device's stamp in
      // the global time domain, when it is within a second of now (otherwise the clocks are not
      // correlated). A recording's stamps are of when it was made: its frames are stamped at
      // arrival, as it plays in real time.
      double at = steady_s();
      if (!from_file_ && c.get_frame_timestamp_domain() == RS2_TIMESTAMP_DOMAIN_GLOBAL_TIME) {
        const double ago_ms = system_ms() - c.get_timestamp();
        if (ago_ms > -1000 && ago_ms < 1000) at -= ago_ms / 1000.0;
      }
      const cv::Mat color(c.get_height(), c.get_width(), CV_8UC3, const_cast<void*>(c.get_data()),
                          static_cast<size_t>(c.get_stride_in_bytes()));
      const cv::Mat depth(d.get_height(), d.get_width(), CV_16UC1, const_cast<void*>(d.get_data()),
                          static_cast<size_t>(d.get_stride_in_bytes()));
      recent_.publish(at, [&](episode::CameraFrame& out) {
        if (rgb_)
          cv::cvtColor(color, out.color, cv::COLOR_RGB2BGR);
        else
          color.copyTo(out.color);
        depth.copyTo(out.depth);
      });
    } catch (...) {
      recent_.fail(std::current_exception());
    }
  }

  std::string where_;
  episode::CameraInfo info_;
  rs2::align align_;
  rs2::pipeline pipe_;
  rs2::pipeline_profile profile_;
  bool started_ = false;
  bool rgb_ = false;        // the colour stream is RGB8 (a recording's), turned to BGR
  bool from_file_ = false;  // playing a recording
  RecentFrames recent_;
};

}  // namespace

std::unique_ptr<Camera> make_realsense_camera(const CameraSpec& spec, const std::string& rig_path) {
  return std::make_unique<RealSenseCamera>(spec, rig_path);
}

}  // namespace dq::hw::internal
