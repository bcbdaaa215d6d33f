#include "data_formats/internal/png.h"

#include <png.h>
#include <zlib.h>

#include <csetjmp>
#include <cstring>

#include "core/error.h"

namespace dq::episode::internal {
namespace {
void on_write(png_structp p, png_bytep data, png_size_t n) {
  auto* out = static_cast<std::vector<uint8_t>*>(png_get_io_ptr(p));
  out->insert(out->end(), data, data + n);
}
void on_flush(png_structp) {}
void on_error(png_structp p, png_const_charp msg) {
  auto* err = static_cast<std::string*>(png_get_error_ptr(p));
  *err = msg;
  longjmp(png_jmpbuf(p), 1);
}
void on_warning(png_structp, png_const_charp) {}
}  // namespace

void encode_png(const cv::Mat& img, int level, std::vector<uint8_t>* out) {
  const bool color = img.type() == CV_8UC3;
  if (!color && img.type() != CV_16UC1) throw Error("PNG encoder: image must be CV_8UC3 or CV_16UC1");
  out->clear();
  out->reserve(static_cast<size_t>(img.total() * img.elemSize() / 2 + 1024));
  std::string err;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &err, on_error, on_warning);
  if (!png) throw Error("PNG encoder: out of memory");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    throw Error("PNG encoder: out of memory");
  }
  std::vector<png_bytep> rows(static_cast<size_t>(img.rows));
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw Error("PNG encoding failed: " + err);
  }
  png_set_write_fn(png, out, on_write, on_flush);
  png_set_IHDR(png, info, static_cast<png_uint_32>(img.cols), static_cast<png_uint_32>(img.rows), color ? 8 : 16,
               color ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_set_filter(png, PNG_FILTER_TYPE_BASE, color ? PNG_FILTER_SUB : PNG_FILTER_UP);
  png_set_compression_level(png, level);
  png_set_compression_strategy(png, Z_DEFAULT_STRATEGY);
  png_write_info(png, info);
  if (color) png_set_bgr(png);
  else png_set_swap(png);  // host little-endian -> PNG big-endian
  for (int r = 0; r < img.rows; ++r) rows[static_cast<size_t>(r)] = const_cast<png_bytep>(img.ptr<uint8_t>(r));
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
}

PngHeader png_header(const uint8_t* b, size_t size) {
  PngHeader h;
  static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size < 26 || std::memcmp(b, sig, 8) != 0 || std::memcmp(b + 12, "IHDR", 4) != 0) return h;
  auto be = [&](int o) { return (uint32_t(b[o]) << 24) | (uint32_t(b[o + 1]) << 16) | (uint32_t(b[o + 2]) << 8) | b[o + 3]; };
  h.width = be(16);
  h.height = be(20);
  h.bit_depth = b[24];
  h.color_type = b[25];
  h.ok = true;
  return h;
}

}  // namespace dq::episode::internal
