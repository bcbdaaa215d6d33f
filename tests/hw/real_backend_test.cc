// The real backend's parts against emulated peers: the emulated arm (first-order follower: speed
// limit, convergence, workspace clamp, stop, faults), the playback camera (a recorded episode's
// frames at their times, looping, errors naming the episode; the frame nearest a time among the
// last few it holds), and the backend composing them with
// an emulated ROHand on a pseudo-terminal (pacing, the arm following command(), the hand's targets
// written, calibration extrinsics, a device fault thrown naming the device).
#include "hw/backend.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "core/error.h"
#include "hw/arm.h"
#include "hw/camera.h"
#include "hw/internal/recent_frames.h"
#include "hw/rohand.h"
#include "hw/rohand_emulator.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

namespace dq::hw {
namespace {

using std::chrono::milliseconds;

double dist(const std::array<double, 7>& a, const std::array<double, 7>& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}
double angle_between(const std::array<double, 7>& a, const std::array<double, 7>& b) {
  const double d = std::abs(a[3] * b[3] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6]);
  return 2 * std::acos(std::min(1.0, d));
}

TEST(EmulatedArm, FollowsAtLimitedSpeedAndConverges) {
  EmulatedArmOptions o;
  o.max_speed = 0.5;
  EmulatedArm arm(o);
  ArmState s;
  arm.read(s);
  EXPECT_NEAR(dist(s.tcp, o.start), 0, 1e-9);
  EXPECT_TRUE(s.joints.empty());
  // 20 cm away and rotated 60 degrees about z.
  std::array<double, 7> goal = o.start;
  goal[1] += 0.2;
  const Eigen::Quaterniond q = Eigen::AngleAxisd(M_PI / 3, Eigen::Vector3d::UnitZ()) * Eigen::Quaterniond(0, 1, 0, 0);
  goal[3] = q.w(), goal[4] = q.x(), goal[5] = q.y(), goal[6] = q.z();
  const auto t0 = std::chrono::steady_clock::now();
  arm.move_to(goal);
  std::this_thread::sleep_for(milliseconds(100));
  arm.read(s);
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double moved = dist(s.tcp, o.start);
  EXPECT_GT(moved, 0.02);                      // it moves
  EXPECT_LE(moved, o.max_speed * dt + 1e-6);   // never faster than the limit
  std::this_thread::sleep_for(milliseconds(900));
  arm.read(s);
  EXPECT_LT(dist(s.tcp, goal), 1e-3);
  EXPECT_LT(angle_between(s.tcp, goal), 1e-3);
  EXPECT_EQ(arm.targets(), 1);
}

TEST(EmulatedArm, ClampsToTheWorkspaceStopsAndFaults) {
  EmulatedArmOptions o;
  EmulatedArm arm(o);
  std::array<double, 7> out = o.start;
  out[2] = -0.5;  // below the table
  arm.move_to(out);
  EXPECT_EQ(arm.clamped(), 1);
  EXPECT_NEAR(arm.target()[2], o.box_min.z(), 1e-12);
  // stop(): holds where it is, later targets ignored until resume().
  std::array<double, 7> far = o.start;
  far[0] += 0.3;
  arm.move_to(far);
  std::this_thread::sleep_for(milliseconds(50));
  arm.stop();
  ArmState a, b;
  arm.read(a);
  arm.move_to(o.start);
  std::this_thread::sleep_for(milliseconds(100));
  arm.read(b);
  EXPECT_TRUE(arm.stopped());
  EXPECT_LT(dist(a.tcp, b.tcp), 1e-9);
  arm.resume();
  arm.move_to(o.start);
  EXPECT_FALSE(arm.stopped());
  // Non-finite targets are refused; a fault makes every call throw naming the arm.
  std::array<double, 7> bad = o.start;
  bad[0] = std::nan("");
  EXPECT_THROW(arm.move_to(bad), Error);
  arm.inject_fault("emergency stop pressed");
  try {
    arm.read(a);
    FAIL() << "read() after a fault must throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "arm");
    EXPECT_NE(std::string(e.what()).find("emergency stop"), std::string::npos);
  }
  arm.stop();  // still safe to call
}

TEST(EmulatedArm, RigDrivers) {
  DeviceSpec d;
  d.driver = "emulated";
  EXPECT_EQ(make_arm(d, "rig.yaml")->driver(), "emulated");
  d.driver = "flexiv";
  try {
    make_arm(d, "rig.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "rig.yaml");
    EXPECT_NE(std::string(e.what()).find("Flexiv RDK"), std::string::npos);
  }
}

// The synthetic episode's camera 0 colour at frame i: the pixel (0, 0) identifies the frame.
cv::Vec3b pixel_of(const std::filesystem::path& ep, int64_t i) {
  return episode::Episode::open(ep).images(i, 0).color.at<cv::Vec3b>(0, 0);
}

TEST(PlaybackCamera, PlaysTheRecordingAtItsTimesAndLoops) {
  testing::TempDir tmp("playback");
  const auto ep = tmp / "ep_000000";
  testing::write_synthetic_episode(ep, 4, 2);  // frames 0.1 s apart, cameras cam0 / cam1 32x24
  const auto meta = episode::Episode::open(ep).meta();
  PlaybackOptions half;
  half.speed = 0.5;  // frames 0.2 s apart: 0.1 s of margin either side of each check below
  auto cam = make_playback_camera(ep.string(), meta.cameras[0].name, half);
  EXPECT_EQ(cam->driver(), "playback");
  EXPECT_EQ(cam->info().width, 32);
  EXPECT_EQ(cam->info().K, meta.cameras[0].K);
  episode::CameraFrame f;
  double t0 = 0, t = 0;
  EXPECT_EQ(cam->grab(f, &t0), 0);
  EXPECT_EQ(f.color.at<cv::Vec3b>(0, 0), pixel_of(ep, 0));
  EXPECT_EQ(f.depth.type(), CV_16UC1);
  // Frame k is due 0.2 k s after the first (t0, on the steady clock): 0.5 s after it frame 2 is
  // the latest. Timed from t0, not from this thread's first grab, which a loaded machine delays.
  const auto at = [&](double s) {
    const double now = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    if (t0 + s > now) std::this_thread::sleep_for(std::chrono::duration<double>(t0 + s - now));
  };
  at(0.5);
  EXPECT_EQ(cam->grab(f, &t), 2);
  EXPECT_EQ(f.color.at<cv::Vec3b>(0, 0), pixel_of(ep, 2));
  EXPECT_NEAR(t - t0, 0.4, 0.08);
  // The held frame nearest a time: frame 1 (due at 0.2 s), and the newest frame's number.
  EXPECT_EQ(cam->grab_nearest(t0 + 0.21, f, &t), 2);
  EXPECT_EQ(f.color.at<cv::Vec3b>(0, 0), pixel_of(ep, 1));
  EXPECT_NEAR(t - t0, 0.2, 0.08);
  // After the last frame (0.6 s) playback starts again at frame 0 one period later (0.8 s).
  at(0.9);
  EXPECT_EQ(cam->grab(f, &t), 4);
  EXPECT_EQ(f.color.at<cv::Vec3b>(0, 0), pixel_of(ep, 0));
}

// A camera's last 8 frames: the one nearest a time (the earlier on a tie), the oldest held for a
// time before them all, the newest for one after; the newest frame's number either way.
TEST(RecentFrames, GivesTheHeldFrameNearestATime) {
  internal::RecentFrames r;
  episode::CameraFrame f;
  double s = -1;
  EXPECT_THROW(r.copy_nearest(0, f, &s, 0.01, "cam"), Error);  // nothing yet
  for (int k = 0; k < 12; ++k)  // frame k stamped 1 + k/8 s (exact in binary), pixels k
    r.publish(1.0 + 0.125 * k, [k](episode::CameraFrame& out) {
      out.color = cv::Mat(2, 3, CV_8UC3, cv::Scalar(k, 0, 0));
      out.depth = cv::Mat(2, 3, CV_16UC1, cv::Scalar(100 + k));
    });
  const auto pick = [&](double target) {
    EXPECT_EQ(r.copy_nearest(target, f, &s, 0.1, "cam"), 11);
    EXPECT_EQ(f.depth.at<uint16_t>(1, 2), 100 + f.color.at<cv::Vec3b>(1, 2)[0]);  // colour and depth of one frame
    return static_cast<int>(f.color.at<cv::Vec3b>(0, 0)[0]);
  };
  EXPECT_EQ(pick(1.0 + 0.125 * 7 + 0.05), 7);
  EXPECT_DOUBLE_EQ(s, 1.875);
  EXPECT_EQ(pick(1.0 + 0.125 * 7 + 0.08), 8);
  EXPECT_EQ(pick(1.0 + 0.125 * 7.5), 7);  // a tie: the earlier
  EXPECT_EQ(pick(0.0), 4);                // frames 0-3 are no longer held: the oldest held
  EXPECT_EQ(pick(99.0), 11);
  EXPECT_DOUBLE_EQ(s, 1.0 + 0.125 * 11);
  EXPECT_EQ(r.copy_newest(f, &s, 0.1, "cam"), 11);
  EXPECT_EQ(f.color.at<cv::Vec3b>(0, 0)[0], 11);
  internal::RecentFrames one(1);  // keeps only the newest
  for (int k = 0; k < 3; ++k)
    one.publish(k, [k](episode::CameraFrame& out) { out.color = cv::Mat(1, 1, CV_8UC3, cv::Scalar(k, 0, 0)); });
  one.copy_nearest(0.0, f, &s, 0.1, "cam");
  EXPECT_EQ(s, 2.0);
  r.fail(std::make_exception_ptr(Error("cam", "unplugged")));
  EXPECT_THROW(r.copy_nearest(1.5, f, &s, 0.1, "cam"), Error);
}

TEST(PlaybackCamera, RefusesWhatItCannotPlay) {
  testing::TempDir tmp("playback");
  const auto ep = tmp / "ep_000000";
  testing::write_synthetic_episode(ep, 2, 1);
  try {
    make_playback_camera(ep.string(), "wrist");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), ep.string());
    EXPECT_NE(std::string(e.what()).find("no camera 'wrist'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(make_playback_camera((tmp / "none").string(), "cam0"), Error);
  CameraSpec c;
  c.name = "global_left";
  c.driver = "realsense";
  try {
    make_camera(c, "rig.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "rig.yaml");
    // Without librealsense2 the driver is not built; with it, no device is attached here.
    const std::string what = e.what();
    EXPECT_TRUE(what.find("needs librealsense2") != std::string::npos ||
                what.find("0 RealSense devices attached") != std::string::npos)
        << what;
  }
}

struct Cell {
  testing::TempDir tmp{"real"};
  std::filesystem::path ep = tmp / "ep_000000";
  RoHandEmulator hand;
  Rig rig;
  Cell() {
    testing::write_synthetic_episode(ep, 5, 2);
    const auto meta = episode::Episode::open(ep).meta();
    rig = parse_rig("backend: real\ncontrol_hz: 20\narm: {driver: emulated}\nhand: {driver: rohand, port: " + hand.port() +
                        "}\ncameras:\n  - {name: " + meta.cameras[0].name + ", driver: playback, source: " + ep.string() +
                        "}\n  - {name: " + meta.cameras[1].name + ", driver: playback, source: " + ep.string() + "}\n",
                    (tmp / "rig.yaml").string());
  }
};

TEST(RealBackend, DrivesTheEmulatedArmAndHandAtTheRigsRate) {
  Cell c;
  RealBackendOptions o;
  o.rig = c.rig;
  auto b = make_real_backend(o);
  EXPECT_EQ(b->name(), "real");
  const episode::Meta m = b->describe();
  EXPECT_EQ(m.source, "real");
  EXPECT_EQ(m.control_rate_hz, 20);
  EXPECT_EQ(m.arm_dof, 0);
  ASSERT_EQ(m.cameras.size(), 2u);
  const auto rec = episode::Episode::open(c.ep).meta();
  EXPECT_EQ(m.cameras[1].base_T_cam, rec.cameras[1].base_T_cam);  // no calibration: the recording's
  EXPECT_EQ(m.extra["rig"]["devices"]["cameras"][0]["driver"], "playback");

  std::vector<episode::CameraFrame> frames;
  double stamp = 0;
  RobotState s0, s;
  b->capture(frames, &stamp);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].color.cols, 32);
  b->read_state(s0);
  std::array<double, 7> goal = s0.tcp;
  goal[0] += 0.05;
  const std::array<double, 6> hand{0.3, 0.5, 0.5, 0.5, 0.5, 0.2};
  const auto t0 = std::chrono::steady_clock::now();
  const int ticks = 10;
  for (int i = 0; i < ticks; ++i) {
    b->capture(frames, &stamp);
    b->read_state(s);
    // First a two-sub-step path to the goal, as the control loop sends an interpolated period;
    // then the goal held.
    std::array<double, 7> mid = s0.tcp;
    mid[0] += 0.025;
    if (i == 0)
      b->command({mid, goal}, hand);
    else
      b->command({goal}, hand);
    b->advance();
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_NEAR(wall, ticks / 20.0, 0.05);  // paced to 20 Hz
  b->read_state(s);
  EXPECT_LT(dist(s.tcp, goal), 2e-3);
  // The hand's targets reached the emulator's POS_TARGET registers, once (unchanged targets are not re-sent).
  const auto& ranges = episode::rohand_default_ranges();
  for (int j = 0; j < 6; ++j)
    EXPECT_EQ(c.hand.reg(rohand_reg::kPosTarget + j), episode::rad_to_rohand_position(hand[j], ranges[j])) << j;
  EXPECT_EQ(c.hand.target_writes(), 1);
  // safe_stop(): later commands do not move the arm.
  b->safe_stop();
  EXPECT_TRUE(b->stopped());
  RobotState held, after;
  b->read_state(held);
  b->command({s0.tcp}, hand);
  b->advance();
  b->advance();
  b->read_state(after);
  EXPECT_LT(dist(held.tcp, after.tcp), 1e-6);
}

// For a recording: a state read, then, a while later, each camera's image nearest that read —
// within half the cameras' period (10 Hz) and earlier than their newest by then.
TEST(RealBackend, PairsAStateWithTheImagesNearestIt) {
  Cell c;
  RealBackendOptions o;
  o.rig = c.rig;
  auto b = make_real_backend(o);
  std::vector<episode::CameraFrame> frames;
  std::array<double, episode::kMaxCameras> nearest{}, newest{};
  std::array<int64_t, episode::kMaxCameras> n0{}, n1{};
  b->capture(frames, nullptr);  // waits for the first frames
  ASSERT_TRUE(b->images_received(&n0));
  std::this_thread::sleep_for(milliseconds(250));
  RobotState s;
  b->read_state(s);
  std::this_thread::sleep_for(milliseconds(200));
  ASSERT_TRUE(b->capture_nearest(s.stamp, frames));
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[1].color.cols, 32);
  ASSERT_TRUE(b->image_stamps(&nearest));
  ASSERT_TRUE(b->images_received(&n1));
  b->capture(frames, nullptr);
  ASSERT_TRUE(b->image_stamps(&newest));
  for (int i = 0; i < 2; ++i) {
    EXPECT_LE(std::abs(nearest[i] - s.stamp), 0.05 + 0.03) << "camera " << i;
    EXPECT_GT(newest[i], nearest[i]) << "camera " << i;
    EXPECT_GE(n1[i] - n0[i], 3) << "camera " << i;  // 0.45 s at 10 Hz: 4 or 5 frames
  }
}

TEST(RealBackend, CalibrationExtrinsicsAndRefusals) {
  Cell c;
  RealBackendOptions o;
  o.rig = c.rig;
  std::array<double, 16> T{1, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1, 0.7, 0, 0, 0, 1};
  o.base_T_cam[c.rig.cameras[0].name] = T;
  o.calibration = {{"dir", "calib/x"}, {"sha256", "00"}};
  try {
    make_real_backend(o);  // the second camera has no extrinsics in the calibration
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), "calib/x");
    EXPECT_NE(std::string(e.what()).find(c.rig.cameras[1].name), std::string::npos);
  }
  o.base_T_cam[c.rig.cameras[1].name] = T;
  const auto m = make_real_backend(o)->describe();
  EXPECT_EQ(m.cameras[0].base_T_cam, T);
  EXPECT_EQ(m.extra["calibration"]["dir"], "calib/x");
  // A rig without a hand, and a hand that does not answer, are refused before anything moves.
  RealBackendOptions no_hand;
  no_hand.rig = c.rig;
  no_hand.rig.hand.reset();
  EXPECT_THROW(make_real_backend(no_hand), Error);
  RealBackendOptions deaf;
  deaf.rig = c.rig;
  deaf.rig.hand->node = 9;
  EXPECT_THROW(make_real_backend(deaf), Error);
}

TEST(RealBackend, AHandThatStopsAnsweringThrowsNamingItsPort) {
  Cell c;
  RealBackendOptions o;
  o.rig = c.rig;
  auto b = make_real_backend(o);
  RobotState s;
  b->read_state(s);
  c.hand.drop_next(1000);
  try {
    b->read_state(s);
    FAIL() << "a hand that does not answer must throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), c.hand.port());
  }
}

// Every target passes one check before any driver sees it (RealBackend::command): a pose with a
// NaN, a finite pose far outside the workspace (1.7e308, which the emulated arm would have clamped
// and a Flexiv would have been sent), a quaternion that is not of unit length, a NaN hand joint.
// Each is refused at command(): the backend is stopped, nothing moves, the hand gets no frame.
TEST(RealBackend, TargetsThatAreNotFiniteOrOutsideTheWorkspaceNeverReachADriver) {
  Cell c;
  RealBackendOptions o;
  o.rig = c.rig;
  const std::array<double, 6> open{};
  struct Case {
    const char* name;
    std::array<double, 7> pose;
    std::array<double, 6> hand;
    const char* device;
    const char* says;
  };
  const double nan = std::nan(""), huge = 1.7e308;
  const std::array<double, 7> home{0.5, 0.0, 0.3, 0, 1, 0, 0};
  std::array<double, 6> nan_hand = open;
  nan_hand[2] = nan;
  const std::vector<Case> cases = {
      {"NaN x", {nan, 0.0, 0.3, 0, 1, 0, 0}, open, "arm", "non-finite"},
      {"huge x", {huge, 0.0, 0.3, 0, 1, 0, 0}, open, "arm", "outside the workspace"},
      {"huge -y", {0.5, -huge, 0.3, 0, 1, 0, 0}, open, "arm", "outside the workspace"},
      {"below the table", {0.5, 0.0, -0.2, 0, 1, 0, 0}, open, "arm", "outside the workspace"},
      {"zero quaternion", {0.5, 0.0, 0.3, 0, 0, 0, 0}, open, "arm", "norm 0"},
      {"NaN hand joint", home, nan_hand, "hand", "non-finite target for joint 2"},
  };
  for (const auto& k : cases) {
    auto b = make_real_backend(o);
    RobotState before, after;
    b->read_state(before);
    const int64_t writes = c.hand.target_writes();
    try {
      b->command({home, k.pose}, k.hand);  // the bad pose is the path's second sub-step
      FAIL() << k.name << ": accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.where(), k.device) << k.name;
      EXPECT_NE(std::string(e.what()).find(k.says), std::string::npos) << k.name << ": " << e.what();
      EXPECT_NE(std::string(e.what()).find("the arm was stopped"), std::string::npos) << k.name << ": " << e.what();
    }
    EXPECT_TRUE(b->stopped()) << k.name;
    b->advance();  // nothing pending: not even the good first sub-step is sent
    b->read_state(after);
    EXPECT_LT(dist(before.tcp, after.tcp), 1e-6) << k.name;
    EXPECT_EQ(c.hand.target_writes(), writes) << k.name;
  }
  // The rig's safety box is the workspace when it has one; a target inside it passes.
  RealBackendOptions boxed = o;
  boxed.rig.safety = SafetySpec{{0.45, -0.05, 0.25}, {0.55, 0.05, 0.35}};
  auto b = make_real_backend(boxed);
  EXPECT_THROW(b->command({{0.6, 0.0, 0.3, 0, 1, 0, 0}}, open), Error);  // inside the default workspace, outside this box
  b.reset();  // one backend on the emulated hand at a time
  b = make_real_backend(boxed);
  EXPECT_THROW(b->command({{0.52, 0.0, 0.3, 0, 2, 0, 0}}, open), Error);  // a quaternion of norm 2 is refused,
  EXPECT_TRUE(b->stopped());
  b.reset();
  b = make_real_backend(boxed);
  b->command({{0.52, 0.0, 0.3, 0, 1.0005, 0, 0}}, open);  // one off by less than 1e-3 is sent normalised
  EXPECT_FALSE(b->stopped());
}

}  // namespace
}  // namespace dq::hw
