// Internal: fast PNG encoding for the episode writer, through libpng directly: a fixed filter
// (Sub for colour, Up for depth) instead of OpenCV's per-row adaptive choice, which costs more
// than the compression it buys on camera images. The output is an ordinary PNG (8-bit RGB from
// a BGR image; 16-bit grey, big-endian as PNG requires).
#pragma once
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace dq::episode::internal {

// img: CV_8UC3 (BGR) or CV_16UC1. level: zlib 0..9. Throws dq::Error on failure.
void encode_png(const cv::Mat& img, int level, std::vector<uint8_t>* out);

}  // namespace dq::episode::internal
