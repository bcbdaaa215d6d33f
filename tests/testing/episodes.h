// Test helpers: synthetic episodes written through the real writer.
#pragma once
#include <filesystem>
#include <vector>

#include "data_formats/episode.h"

namespace dq::testing {

// Meta for a synthetic episode with `cams` cameras of w x h pixels.
episode::Meta synthetic_meta(int cams = 2, int w = 32, int h = 24, const std::string& task = "pick_place");

// Deterministic frame i (values depend on i and seed) and its images.
episode::Frame synthetic_frame(int64_t i, uint64_t seed = 0, int arm_dof = 7);
std::vector<episode::CameraFrame> synthetic_images(int64_t i, const episode::Meta& m, uint64_t seed = 0);

// Writes a closed episode of n frames; returns the frames as written.
std::vector<episode::Frame> write_synthetic_episode(const std::filesystem::path& dir, int64_t n, int cams = 2,
                                                    uint64_t seed = 0, const std::string& outcome = "success",
                                                    const std::string& task = "pick_place");

}  // namespace dq::testing
