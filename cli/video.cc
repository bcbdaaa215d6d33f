#include "cli/video.h"

namespace dq::cli {

void VideoSink::add(const std::vector<episode::CameraFrame>& images) {
  if (images.empty()) return;
  std::vector<cv::Mat> colors;
  for (auto& im : images) colors.push_back(im.color);
  cv::hconcat(colors, row_);
  writer_.write(row_);
}

}  // namespace dq::cli
