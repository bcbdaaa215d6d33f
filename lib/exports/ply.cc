#include "exports/ply.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::exports {

namespace {

std::string one_line(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  return s;
}

uint8_t to_u8(float v) { return static_cast<uint8_t>(std::lround(std::clamp(std::isfinite(v) ? v : 0.f, 0.f, 1.f) * 255.f)); }

}  // namespace

void write_ply(const std::filesystem::path& path, const float* xyz, const float* rgb, int64_t n, const std::string& comment) {
  std::string s = "ply\nformat binary_little_endian 1.0\ncomment written by dq\n";
  if (!comment.empty()) s += "comment " + one_line(comment) + "\n";
  s += fmt::format("element vertex {}\nproperty float x\nproperty float y\nproperty float z\n"
                   "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
                   n);
  const size_t head = s.size();
  s.resize(head + static_cast<size_t>(n) * 15);
  char* p = s.data() + head;
  for (int64_t i = 0; i < n; ++i, p += 15) {
    std::memcpy(p, xyz + 3 * i, 12);  // x86: little-endian floats as they are
    for (int k = 0; k < 3; ++k) p[12 + k] = static_cast<char>(rgb ? to_u8(rgb[3 * i + k]) : 128);
  }
  fs::atomic_write(path, s, false);
}

void write_box_ply(const std::filesystem::path& path, const perception::Box& box, const std::string& comment) {
  std::string s = "ply\nformat ascii 1.0\ncomment written by dq: a box's corners and edges\n";
  if (!comment.empty()) s += "comment " + one_line(comment) + "\n";
  s += "element vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
       "element edge 12\nproperty int vertex1\nproperty int vertex2\nend_header\n";
  for (int c = 0; c < 8; ++c)
    s += fmt::format("{:.6g} {:.6g} {:.6g}\n", (c & 1 ? box.max : box.min)[0], (c & 2 ? box.max : box.min)[1],
                     (c & 4 ? box.max : box.min)[2]);
  for (int c = 0; c < 8; ++c)
    for (int bit : {1, 2, 4})
      if (!(c & bit)) s += fmt::format("{} {}\n", c, c | bit);
  fs::atomic_write(path, s, false);
}

perception::PointCloud read_ply(const std::filesystem::path& path) {
  const std::string where = path.string();
  const std::string b = fs::read_file(path);
  const size_t end = b.find("end_header\n");
  if (b.rfind("ply\n", 0) != 0 || end == std::string::npos) throw Error(where, "not a PLY file");
  std::istringstream h(b.substr(0, end));
  std::string line;
  int64_t n = -1;
  bool binary = false;
  while (std::getline(h, line)) {
    if (line.rfind("format binary_little_endian", 0) == 0) binary = true;
    if (line.rfind("element vertex ", 0) == 0) n = std::stoll(line.substr(15));
  }
  const size_t body = end + 11;
  if (!binary || n < 0 || b.size() != body + static_cast<size_t>(n) * 15)
    throw Error(where, "not a PLY cloud as dq writes it (binary x y z red green blue)");
  perception::PointCloud c;
  c.xyz.resize(n, 3);
  c.rgb.resize(n, 3);
  for (int64_t i = 0; i < n; ++i) {
    const char* p = b.data() + body + 15 * i;
    std::memcpy(c.xyz.row(i).data(), p, 12);
    for (int k = 0; k < 3; ++k) c.rgb(i, k) = static_cast<uint8_t>(p[12 + k]) / 255.f;
  }
  return c;
}

}  // namespace dq::exports
