// dq/exports: videos a browser plays. H.264 (ISO BMFF sample entry `avc1`, libx264 through
// OpenCV's FFmpeg backend) by default, AV1 (`av01`) as an option, both yuv420p; or a PNG strip
// (one frame per second stacked vertically) where no video is wanted. Frames are BGR; odd
// sizes are padded to even (4:2:0 needs it) with black.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "data_formats/episode.h"

namespace dq::exports {

enum class VideoCodec { h264, av1, png };

// "h264", "av1" or "png"; throws dq::UsageError naming `option` otherwise.
VideoCodec parse_video_codec(const std::string& s, const std::string& option = "--video-format");
const char* to_string(VideoCodec c);
// The file name ending the codec writes: ".mp4" or ".png".
const char* video_extension(VideoCodec c);

class VideoWriter {
 public:
  // Writes <base>.mp4 (h264, av1) or <base>.png (png) at `fps` frames per second.
  VideoWriter(const std::filesystem::path& base, double fps, VideoCodec codec = VideoCodec::h264);
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;
  // Every frame must have the size of the first. Throws dq::Error naming the file when the
  // encoder cannot be opened (OpenCV built without FFmpeg / libx264) or the size changes.
  void write(const cv::Mat& bgr);
  // Closes the file and returns its path (empty if no frame was written). An MP4's index
  // (moov) is moved before its data, so a browser plays it while it downloads.
  std::filesystem::path finish();
  int64_t frames() const { return count_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  double fps_;
  VideoCodec codec_;
  cv::VideoWriter writer_;
  cv::Size size_;
  int64_t count_ = 0;
  std::vector<cv::Mat> strip_;
  cv::Mat padded_;
};

// A recording's video (`dq collect --video`, `dq eval --video`): every camera's colour image side
// by side, one video frame per control tick, through a VideoWriter.
class VideoSink {
 public:
  // Writes <base>.mp4 (or <base>.png) at `fps` frames per second.
  VideoSink(const std::filesystem::path& base, double fps, VideoCodec codec = VideoCodec::h264)
      : writer_(base, fps, codec) {}
  void add(const std::vector<episode::CameraFrame>& images);
  // Closes the file and returns its path (empty if no frame was added).
  std::filesystem::path finish() { return writer_.finish(); }

 private:
  VideoWriter writer_;
  cv::Mat row_;
};

// What an MP4 file's first video track says about itself (read from its boxes, no decoder).
struct Mp4Info {
  std::string codec;    // the sample entry's type: "avc1", "av01", "mp4v", ...
  int width = 0, height = 0;
  int64_t frames = 0;   // samples in the track
  double duration_s = 0;
  std::string pix_fmt;  // "yuv420p" when the stream says 8-bit 4:2:0 (avcC's SPS, av1C), else what it says
  bool moov_first = false;  // the index precedes the media data (plays while downloading)
};
// Throws dq::Error naming the file if it is not an MP4 with a video track.
Mp4Info probe_mp4(const std::filesystem::path& path);

// Moves a finished MP4's moov box before its mdat (fixing the chunk offsets), in place and
// atomically. No-op when it already is. Throws dq::Error naming the file.
void mp4_faststart(const std::filesystem::path& path);

}  // namespace dq::exports
