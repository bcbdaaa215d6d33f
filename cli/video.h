// dq CLI: a video of a recording (`dq collect --video`, `dq eval --video`): every camera's colour
// image side by side, one video frame per control tick. MP4 (mp4v) when OpenCV has an encoder,
// otherwise a PNG strip of one frame per second stacked vertically.
#pragma once
#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "data_formats/episode.h"

namespace dq::cli {

class VideoSink {
 public:
  // Writes <base>.mp4 (or <base>.png) at `fps` frames per second.
  VideoSink(const std::filesystem::path& base, double fps) : base_(base), fps_(fps) {}
  void add(const std::vector<episode::CameraFrame>& images);
  // Closes the file and returns its path (empty if no frame was added).
  std::filesystem::path finish();

 private:
  std::filesystem::path base_;
  double fps_;
  cv::VideoWriter writer_;
  bool png_ = false;
  int64_t count_ = 0;
  std::vector<cv::Mat> strip_;
  cv::Mat row_;
};

}  // namespace dq::cli
