#include "cli/video.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"

namespace dq::cli {

void VideoSink::add(const std::vector<episode::CameraFrame>& images) {
  if (images.empty()) return;
  std::vector<cv::Mat> colors;
  for (auto& im : images) colors.push_back(im.color);
  cv::hconcat(colors, row_);
  if (!writer_.isOpened() && !png_) {
    std::string path = base_.string() + ".mp4";
    writer_.open(path, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps_, row_.size());
    if (!writer_.isOpened()) png_ = true;  // no MP4 encoder here: fall back to a PNG strip
  }
  const int64_t every = std::max<int64_t>(1, std::lround(fps_));  // one strip frame per second
  if (png_) {
    if (count_ % every == 0) strip_.push_back(row_.clone());
  } else {
    writer_.write(row_);
  }
  ++count_;
}

std::filesystem::path VideoSink::finish() {
  if (writer_.isOpened()) {
    writer_.release();
    return base_.string() + ".mp4";
  }
  if (png_ && !strip_.empty()) {
    cv::Mat s;
    cv::vconcat(strip_, s);
    const std::string path = base_.string() + ".png";
    if (!cv::imwrite(path, s)) throw Error(path, "could not write the video strip");
    strip_.clear();
    return path;
  }
  return {};
}

}  // namespace dq::cli
