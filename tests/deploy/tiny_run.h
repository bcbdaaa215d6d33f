// Test helper: a tiny trained run on two scripted pick_place demonstrations (64x48 cameras),
// as the deploy / eval tests need: <dir>/data (2 episodes, re-indexed), <dir>/quant, <dir>/run
// (--hand code, one epoch, 4 DDIM steps). Takes a few seconds.
#pragma once
#include <filesystem>
#include <string>

namespace dq::testing {

// Returns false (with the failing command's stderr in *err) if a step failed.
bool make_tiny_run(const std::filesystem::path& dir, std::string* err);

// A copy of a run folder (weights, run.json, its quantizer copy, checkpoints).
void copy_run(const std::filesystem::path& from, const std::filesystem::path& to);

}  // namespace dq::testing
