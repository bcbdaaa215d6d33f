// Browser-playable videos (exports/video.h): the codec tag, size, frame count and pixel format
// the file's own boxes declare; the frames decoded back (OpenCV's FFmpeg reader); the index moved
// first; and, in headless Chromium (installed by scripts/install-deps.sh), a page that plays the
// H.264 file: its readyState and currentTime advance and the decoded picture is the frame of that
// time.
#include "exports/video.h"

#include <gtest/gtest.h>

#include <cmath>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "tests/testing/browser.h"
#include "tests/testing/static_server.h"
#include "tests/testing/testing.h"

namespace dq::exports {
namespace {

namespace stdfs = std::filesystem;
using dq::testing::TempDir;

// Frame i: a flat colour whose red level ramps 8 per frame (BGR), with a white square that
// moves right 2 px per frame.
cv::Mat frame(int i, cv::Size size) {
  cv::Mat m(size, CV_8UC3, cv::Scalar(40, 90, 8 * i));
  cv::rectangle(m, cv::Rect(2 * i % (size.width - 4), 2, 4, 4), cv::Scalar(255, 255, 255), cv::FILLED);
  return m;
}

stdfs::path write_video(const stdfs::path& base, VideoCodec c, int n, cv::Size size, double fps = 10) {
  VideoWriter w(base, fps, c);
  for (int i = 0; i < n; ++i) w.write(frame(i, size));
  EXPECT_EQ(w.frames(), n);
  return w.finish();
}

TEST(Video, H264IsAvc1Yuv420pWithItsIndexFirstAndDecodesToTheFrames) {
  TempDir d;
  // An odd size (two 33x25 cameras would not fit 4:2:0): padded to 34x26.
  const auto p = write_video(d / "trial", VideoCodec::h264, 30, {33, 25});
  EXPECT_EQ(p, d / "trial.mp4");
  const Mp4Info info = probe_mp4(p);
  EXPECT_EQ(info.codec, "avc1");
  EXPECT_EQ(info.pix_fmt, "yuv420p");
  EXPECT_EQ(info.width, 34);
  EXPECT_EQ(info.height, 26);
  EXPECT_EQ(info.frames, 30);
  EXPECT_NEAR(info.duration_s, 3.0, 0.11);
  EXPECT_TRUE(info.moov_first);
  EXPECT_FALSE(stdfs::exists(d / "trial.mp4.tmp.mp4"));
  // Decoded back: 30 frames, the colour of each within H.264's loss.
  cv::VideoCapture cap(p.string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(cap.isOpened());
  cv::Mat m;
  int n = 0;
  while (cap.read(m)) {
    ASSERT_EQ(m.cols, 34);
    const cv::Vec3b px = m.at<cv::Vec3b>(20, 16);  // away from the square
    EXPECT_NEAR(px[2], 8 * n, 12) << "frame " << n;
    EXPECT_NEAR(px[1], 90, 12) << "frame " << n;
    ++n;
  }
  EXPECT_EQ(n, 30);
}

TEST(Video, Av1IsAv01Yuv420p) {
  TempDir d;
  const auto p = write_video(d / "trial", VideoCodec::av1, 4, {32, 24});
  const Mp4Info info = probe_mp4(p);
  EXPECT_EQ(info.codec, "av01");
  EXPECT_EQ(info.pix_fmt, "yuv420p");
  EXPECT_EQ(info.frames, 4);
  EXPECT_TRUE(info.moov_first);
}

TEST(Video, PngStripHasOneFramePerSecond) {
  TempDir d;
  const auto p = write_video(d / "trial", VideoCodec::png, 25, {33, 25});  // 10 fps: frames 0, 10, 20
  EXPECT_EQ(p, d / "trial.png");
  cv::Mat s = cv::imread(p.string());
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s.cols, 33);
  EXPECT_EQ(s.rows, 3 * 25);
  EXPECT_EQ(s.at<cv::Vec3b>(25 + 20, 16)[2], 80);  // frame 10
}

TEST(Video, FaststartMovesTheIndexOfAnOpenCvFileAndKeepsItsFrames) {
  TempDir d;
  const std::string p = (d / "plain.mp4").string();
  {
    cv::VideoWriter w(p, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('a', 'v', 'c', '1'), 10, {32, 24});
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 12; ++i) w.write(frame(i, {32, 24}));
  }
  ASSERT_FALSE(probe_mp4(p).moov_first);  // what OpenCV writes: the index last
  const std::string before = fs::read_file(p);
  mp4_faststart(p);
  const Mp4Info info = probe_mp4(p);
  EXPECT_TRUE(info.moov_first);
  EXPECT_EQ(info.frames, 12);
  EXPECT_EQ(fs::read_file(p).size(), before.size());
  cv::VideoCapture cap(p, cv::CAP_FFMPEG);
  cv::Mat m;
  int n = 0;
  while (cap.read(m)) EXPECT_NEAR(m.at<cv::Vec3b>(20, 16)[2], 8 * n++, 12);
  EXPECT_EQ(n, 12);
  mp4_faststart(p);  // already first: unchanged
  EXPECT_TRUE(probe_mp4(p).moov_first);
}

TEST(Video, BadInputsAreRefusedInOneLineNamingTheFile) {
  TempDir d;
  EXPECT_THROW(parse_video_codec("mp4v"), UsageError);
  EXPECT_EQ(parse_video_codec("av1"), VideoCodec::av1);
  fs::atomic_write(d / "x.mp4", "not a video at all");
  try {
    probe_mp4(d / "x.mp4");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.where(), (d / "x.mp4").string());
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
  }
  VideoWriter w(d / "v", 10, VideoCodec::h264);
  w.write(frame(0, {32, 24}));
  EXPECT_THROW(w.write(frame(1, {30, 24})), Error);
}

// The H.264 file in a <video> element of a page, served over HTTP (as dq's own pages and any
// web server serve it) to headless Chromium, driven through the DevTools protocol.
TEST(Video, H264PlaysInChromium) {
  const std::string exe = testing::find_chromium();
  ASSERT_FALSE(exe.empty()) << "chromium is not installed (scripts/install-deps.sh installs Debian's chromium)";
  TempDir d;
  write_video(d / "trial", VideoCodec::h264, 30, {64, 48});
  fs::atomic_write(d / "index.html", R"(<!doctype html><html><body>
<video id="v" src="trial.mp4" muted playsinline></video><canvas id="c" width="64" height="48"></canvas>
</body></html>)");
  testing::StaticServer server(d.path());
  testing::Browser browser(exe);
  ASSERT_GT(browser.port, 0);
  const std::string ws_path = testing::first_page_path(browser.port);
  ASSERT_FALSE(ws_path.empty());
  testing::DevTools dt(browser.port, ws_path);
  dt.call("Page.enable");
  dt.call("Page.navigate", {{"url", server.url("index.html")}});
  auto eval = [&](const std::string& js) {
    const auto r = dt.call("Runtime.evaluate", {{"expression", js}, {"returnByValue", true}, {"awaitPromise", true}});
    return r["result"]["result"].value("value", nlohmann::json());
  };
  ASSERT_TRUE(testing::wait_for([&] { return eval("document.getElementById('v') !== null") == true; }, 10.0));
  // play() resolves once playback starts; a codec the browser lacks rejects it (or sets v.error).
  const auto started = eval("Promise.race([document.getElementById('v').play().then(() => 'playing', e => 'refused: ' + "
                            "e.message), new Promise(r => setTimeout(() => r('not started in 15 s'), 15000))])");
  ASSERT_EQ(started, "playing") << "video error: " << eval("JSON.stringify(document.getElementById('v').error)");
  ASSERT_TRUE(testing::wait_for([&] { return eval("document.getElementById('v').currentTime > 1.0") == true; }, 15.0))
      << "currentTime " << eval("document.getElementById('v').currentTime");
  const auto st = eval(R"((() => { const v = document.getElementById('v'); v.pause();
    const c = document.getElementById('c').getContext('2d'); c.drawImage(v, 0, 0);
    const p = c.getImageData(40, 40, 1, 1).data;
    return {ready: v.readyState, t: v.currentTime, w: v.videoWidth, h: v.videoHeight, r: p[0], g: p[1], b: p[2],
            err: v.error ? v.error.code : 0}; })())");
  EXPECT_GE(st["ready"].get<int>(), 2) << st.dump();  // HAVE_CURRENT_DATA
  EXPECT_EQ(st["w"], 64);
  EXPECT_EQ(st["h"], 48);
  EXPECT_EQ(st["err"], 0);
  // The picture shown is the frame of the current time (red ramps 8 per frame at 10 fps).
  const double t = st["t"].get<double>();
  const double want_r = 8 * std::floor(t * 10 + 1e-6);
  EXPECT_NEAR(st["r"].get<double>(), want_r, 20) << st.dump();
  EXPECT_NEAR(st["g"].get<double>(), 90, 14) << st.dump();
  EXPECT_NEAR(st["b"].get<double>(), 40, 14) << st.dump();
}

}  // namespace
}  // namespace dq::exports
