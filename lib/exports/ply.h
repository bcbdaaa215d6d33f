// dq/exports: point clouds as PLY (binary little-endian; MeshLab, CloudCompare, pcl_viewer and
// PCL's reader open it): one vertex per point with float x, y, z (metres) and uchar red, green,
// blue. A box (the workspace crop) is written as its own PLY of 8 corners and 12 edges.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>

#include "perception/cloud.h"

namespace dq::exports {

// n points: xyz 3 floats each (metres), rgb 3 floats each in 0..1 (clamped), or nullptr (grey).
// `comment` goes into the header (one line). Written atomically; throws dq::Error naming the file.
void write_ply(const std::filesystem::path& path, const float* xyz, const float* rgb, int64_t n,
               const std::string& comment = "");
inline void write_ply(const std::filesystem::path& path, const perception::PointCloud& c, const std::string& comment = "") {
  write_ply(path, c.xyz.data(), c.rgb.rows() == c.xyz.rows() ? c.rgb.data() : nullptr, c.size(), comment);
}

// The box's 8 corners (x, y, z bits of the corner index: 0 = min, 1 = max) and its 12 edges.
void write_box_ply(const std::filesystem::path& path, const perception::Box& box, const std::string& comment = "");

// Reads back what write_ply wrote (for tests and tools): xyz and rgb (0..1) rows. Throws
// dq::Error naming the file on anything else.
perception::PointCloud read_ply(const std::filesystem::path& path);

}  // namespace dq::exports
