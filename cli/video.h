// dq CLI: a video of a recording (`dq collect --video`, `dq eval --video`): every camera's colour
// image side by side, one video frame per control tick. H.264 MP4 (`avc1`, yuv420p: plays in
// browsers) by default; AV1 MP4 or a PNG strip of one frame per second (exports/video.h).
#pragma once
#include <filesystem>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "data_formats/episode.h"
#include "exports/video.h"

namespace dq::cli {

class VideoSink {
 public:
  // Writes <base>.mp4 (or <base>.png) at `fps` frames per second.
  VideoSink(const std::filesystem::path& base, double fps, exports::VideoCodec codec = exports::VideoCodec::h264)
      : writer_(base, fps, codec) {}
  void add(const std::vector<episode::CameraFrame>& images);
  // Closes the file and returns its path (empty if no frame was added).
  std::filesystem::path finish() { return writer_.finish(); }

 private:
  exports::VideoWriter writer_;
  cv::Mat row_;
};

}  // namespace dq::cli
