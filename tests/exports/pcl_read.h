// Test helper: a PLY file read by PCL's own reader (pcl::io::loadPLYFile), compiled on its own at
// the baseline ISA as lib/perception/internal/pcl_voxel.cc is (PCL's Debian build ABI). Plain types
// only cross this boundary.
#pragma once
#include <string>
#include <vector>

namespace dq::testing {

// Points as x y z r g b (colour 0..255) rows; returns false (with PCL's complaint) if unreadable.
bool pcl_read_ply(const std::string& path, std::vector<float>* xyzrgb, std::string* err);

}  // namespace dq::testing
