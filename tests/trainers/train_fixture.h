// Tiny synthetic training data and a tiny training configuration for the dq train tests:
// episodes of a plane seen by two cameras with a straight TCP path, and a network small
// enough to train in seconds.
#pragma once
#include <filesystem>
#include <string>

#include <fmt/format.h>

#include "data_formats/episode.h"
#include "tests/perception/scene.h"
#include "trainers/policy_trainer.h"

namespace dq::trainers::testing {

namespace stdfs = std::filesystem;

inline void write_dataset(const stdfs::path& ds, int episodes) {
  for (int e = 0; e < episodes; ++e) {
    episode::Meta m;
    m.task = "t";
    m.cameras = {perception::testing::look_at_camera("a", {1.0, -0.6, 0.7}, {0.3, 0, 0}, 32, 24),
                 perception::testing::look_at_camera("b", {-0.4, 0.7, 0.9}, {0.3, 0, 0}, 32, 24)};
    episode::Writer w(ds / fmt::format("ep_{:06d}", e), m);
    std::vector<episode::CameraFrame> imgs(2);
    for (int c = 0; c < 2; ++c) perception::testing::render_plane(m.cameras[c], &imgs[c].depth, &imgs[c].color);
    for (int i = 0; i < 8; ++i) {
      episode::Frame f;
      f.t = 0.1 * i;
      f.joints.assign(7, 0.0);
      f.action_tcp = {0.3 + 0.02 * i, 0.01 * e, 0.2 - 0.01 * i, 1, 0, 0, 0};
      f.tcp = f.action_tcp;
      for (int j = 0; j < 6; ++j) f.action_hand[j] = 0.1 * i;
      w.append(f, imgs);
    }
    episode::Annotations a;
    a.outcome = "success";
    w.close(a);
  }
}

inline TrainOptions tiny(const stdfs::path& ds, const stdfs::path& out, int epochs) {
  TrainOptions o;
  o.data = ds.string();
  o.out = out.string();
  o.hand = "raw";
  o.overrides = {"train.epochs=" + std::to_string(epochs), "train.batch_size=4", "train.warmup_steps=2",
                 "train.lr=0.001", "train.save_every=2", "data.horizon=4", "data.voxel_size=0.02",
                 "data.val_fraction=0.25", "augment.enabled=false",
                 "policy.encoder.init_dim=8", "policy.encoder.planes=[8, 16]", "policy.encoder.out_channels=32",
                 "policy.transformer.d_model=32", "policy.transformer.heads=4", "policy.transformer.encoder_layers=1",
                 "policy.transformer.dim_feedforward=64", "policy.transformer.dropout=0.0",
                 "policy.unet.down_dims=[64]", "policy.unet.n_groups=4", "policy.unet.step_embed_dim=16"};
  return o;
}

// tiny()'s configuration as `dq train` arguments.
inline std::string tiny_args(const stdfs::path& ds, const stdfs::path& out, int epochs, const std::string& hand = "raw") {
  TrainOptions o = tiny(ds, out, epochs);
  o.hand = hand;
  std::string a = fmt::format("--data '{}' --out '{}' --hand {}", o.data, o.out, o.hand);
  for (const auto& s : o.overrides) a += fmt::format(" --set '{}'", s);
  return a;
}

}  // namespace dq::trainers::testing
