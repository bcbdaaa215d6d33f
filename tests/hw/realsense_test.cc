// The RealSense driver (lib/hw/realsense_camera.cc) through librealsense2 itself, with no camera
// attached: a recording is made here with librealsense's software device and recorder (a Z16 depth
// stream and an RGB8 colour stream at 30 Hz, every pixel of frame k saying k), then played by the
// driver (`driver: realsense, source: x.bag`) through the same pipeline, alignment, intrinsics,
// depth scale and stamping as a device. Built only when CMake finds librealsense2, as the driver is.
#include <librealsense2/hpp/rs_internal.hpp>
#include <librealsense2/rs.hpp>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <set>
#include <thread>

#include <opencv2/core.hpp>

#include "core/error.h"
#include "hw/camera.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

constexpr int W = 64, H = 48, kFrames = 45;

void write_recording(const std::string& path) {
  rs2::software_device dev;
  dev.register_info(RS2_CAMERA_INFO_NAME, "Intel RealSense D435");
  dev.register_info(RS2_CAMERA_INFO_SERIAL_NUMBER, "123456789012");
  auto depth = dev.add_sensor("Stereo Module");
  auto color = dev.add_sensor("RGB Camera");
  // One set of intrinsics and identity extrinsics: depth aligned to colour keeps every pixel.
  const rs2_intrinsics in{W, H, 31.5f, 23.5f, 60.f, 61.f, RS2_DISTORTION_BROWN_CONRADY, {0, 0, 0, 0, 0}};
  auto dp = depth.add_video_stream({RS2_STREAM_DEPTH, 0, 0, W, H, 30, 2, RS2_FORMAT_Z16, in});
  auto cp = color.add_video_stream({RS2_STREAM_COLOR, 0, 1, W, H, 30, 3, RS2_FORMAT_RGB8, in});
  depth.add_read_only_option(RS2_OPTION_DEPTH_UNITS, 0.001f);
  dp.register_extrinsics_to(cp, {{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 0}});
  dev.create_matcher(RS2_MATCHER_DEFAULT);
  {
    rs2::recorder rec(path, dev);
    rs2::syncer sync;
    depth.open(dp);
    color.open(cp);
    depth.start(sync);
    color.start(sync);
    for (int k = 0; k < kFrames; ++k) {
      auto* d = new uint16_t[W * H];
      auto* c = new uint8_t[W * H * 3];
      for (int p = 0; p < W * H; ++p) {
        d[p] = static_cast<uint16_t>(1000 + k);  // 1 m + k mm
        c[3 * p] = 200, c[3 * p + 1] = 100, c[3 * p + 2] = static_cast<uint8_t>(k);  // R G B
      }
      const double ms = k * 1000.0 / 30;
      // Stamped in the global time domain, as a D400 streams by default: of the recording's time
      // (here the epoch's first seconds), not the playing host's.
      depth.on_video_frame({d, [](void* p) { delete[] static_cast<uint16_t*>(p); }, W * 2, 2, ms,
                            RS2_TIMESTAMP_DOMAIN_GLOBAL_TIME, k, dp, 0.001f});
      color.on_video_frame({c, [](void* p) { delete[] static_cast<uint8_t*>(p); }, W * 3, 3, ms,
                            RS2_TIMESTAMP_DOMAIN_GLOBAL_TIME, k, cp});
      sync.wait_for_frames(1000);
      // A recording is played at the pace it was recorded (its capture times, not the frames'
      // stamps): record at 30 Hz.
      std::this_thread::sleep_for(std::chrono::microseconds(33333));
    }
    depth.stop();
    color.stop();
    depth.close();
    color.close();
  }  // the recorder writes the file as it closes
}

TEST(RealSense, PlaysARecordingThroughTheDriver) {
  testing::TempDir tmp("realsense");
  const std::string bag = (tmp / "cam.bag").string();
  write_recording(bag);
  CameraSpec spec;
  spec.name = "global_left";
  spec.driver = "realsense";
  spec.source = bag;
  auto cam = make_camera(spec, "rig.yaml");
  EXPECT_EQ(cam->driver(), "realsense");
  const episode::CameraInfo& in = cam->info();
  EXPECT_EQ(in.width, W);
  EXPECT_EQ(in.height, H);
  EXPECT_EQ(in.serial, "123456789012");
  EXPECT_EQ(in.model, "D435");
  EXPECT_NEAR(in.K[0], 60, 1e-6);
  EXPECT_NEAR(in.K[4], 61, 1e-6);
  EXPECT_NEAR(in.K[2], 31.5, 1e-6);
  EXPECT_NEAR(in.K[5], 23.5, 1e-6);
  EXPECT_NEAR(in.depth_scale, 0.001, 1e-9);
  EXPECT_TRUE(in.distortion.empty());  // all-zero coefficients
  // Frames as the control loop reads them: BGR (the recording's RGB turned), depth aligned to
  // colour and from the same frame (1000 + k mm beside colour k), stamps increasing, about 30 new
  // frames a second.
  episode::CameraFrame f;
  double t0 = 0, t = 0, last = -1;
  const int64_t n0 = cam->grab(f, &t0, 5.0);
  // Stamped on this host's steady clock at arrival, not at the recording's global times.
  const double now = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
  EXPECT_NEAR(t0, now, 0.5);
  std::set<int> seen;
  for (int i = 0; i < 10; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    cam->grab(f, &t);
    ASSERT_EQ(f.color.type(), CV_8UC3);
    ASSERT_EQ(f.depth.type(), CV_16UC1);
    ASSERT_EQ(f.color.cols, W);
    ASSERT_EQ(f.depth.rows, H);
    const cv::Vec3b bgr = f.color.at<cv::Vec3b>(H / 2, W / 2);
    EXPECT_EQ(bgr[1], 100);
    EXPECT_EQ(bgr[2], 200);
    EXPECT_EQ(f.depth.at<uint16_t>(H / 2, W / 2), 1000 + bgr[0]) << "frame " << int(bgr[0]);
    EXPECT_GE(t, last);
    last = t;
    seen.insert(bgr[0]);
  }
  EXPECT_GE(seen.size(), 5u);  // 0.5 s of a 30 Hz recording
  double t1 = 0;
  const int64_t n1 = cam->grab(f, &t1);
  EXPECT_NEAR((n1 - n0) / (t1 - t0), 30.0, 8.0);
  // The frame nearest a time is one the camera held.
  double near = 0;
  cam->grab_nearest(t1 - 0.1, f, &near);
  EXPECT_NEAR(near, t1 - 0.1, 0.03);
}

TEST(RealSense, RefusesARecordingThatIsNotThere) {
  CameraSpec spec;
  spec.name = "global_left";
  spec.driver = "realsense";
  spec.source = "/nonexistent/cam.bag";
  try {
    make_camera(spec, "rig.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "rig.yaml");
    EXPECT_NE(std::string(e.what()).find("no RealSense recording /nonexistent/cam.bag"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dq::hw
