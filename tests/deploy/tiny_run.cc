#include "tests/deploy/tiny_run.h"

#include <string>
#include <vector>

#include "tests/testing/testing.h"

namespace dq::testing {

bool make_tiny_run(const std::filesystem::path& d, std::string* err) {
  const std::vector<std::vector<std::string>> steps = {
      {"collect", "--task", "pick_place", "--episodes", "2", "--resolution", "64x48", "--out", (d / "data").string()},
      {"quantize", (d / "data").string(), "-o", (d / "quant").string(), "--epochs", "40", "--kmeans-restarts", "1"},
      {"reindex", (d / "data").string(), "-q", (d / "quant").string()},
      {"train", "--data", (d / "data").string(), "--quant", (d / "quant").string(), "--hand", "code", "--out",
       (d / "run").string(), "--epochs", "1", "--batch-size", "8", "--set", "data.voxel_size=0.02", "--set",
       "data.horizon=8", "--set", "augment.enabled=false", "--set", "data.val_fraction=0", "--set",
       "policy.encoder.init_dim=8", "--set", "policy.encoder.planes=[8, 16]", "--set", "policy.encoder.out_channels=32",
       "--set", "policy.transformer.d_model=32", "--set", "policy.transformer.heads=4", "--set",
       "policy.transformer.encoder_layers=1", "--set", "policy.transformer.dim_feedforward=64", "--set",
       "policy.unet.down_dims=[32]", "--set", "policy.unet.n_groups=4", "--set", "policy.unet.step_embed_dim=16", "--set",
       "policy.diffusion.num_inference_steps=4"}};
  for (const auto& args : steps) {
    auto r = run_dq(args);
    if (r.code != 0) {
      *err = args[0] + ": " + r.err;
      return false;
    }
  }
  return true;
}

void copy_run(const std::filesystem::path& from, const std::filesystem::path& to) {
  std::filesystem::copy(from, to, std::filesystem::copy_options::recursive);
}

}  // namespace dq::testing
