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

// A PNG's size and format from its signature and IHDR chunk (the first 26 bytes), read before
// anything is decoded: a file that claims a huge size is refused without allocating for it.
struct PngHeader {
  bool ok = false;  // a PNG signature followed by IHDR
  uint32_t width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
};
PngHeader png_header(const uint8_t* bytes, size_t size);

}  // namespace dq::episode::internal
