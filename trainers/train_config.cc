#include "trainers/train_config.h"

#include <fmt/format.h>

#include "core/config_table.h"
#include "core/error.h"

namespace dq::trainers {

template <class F>
void fields(DataSection& d, F&& f) {
  f("voxel_size", d.voxel_size);
  f("workspace_min", d.workspace_min);
  f("workspace_max", d.workspace_max);
  f("min_depth_m", d.min_depth_m);
  f("max_depth_m", d.max_depth_m);
  f("stride", d.stride);
  f("horizon", d.horizon);
  f("action_source", d.action_source);
  f("successful_only", d.successful_only);
  f("val_fraction", d.val_fraction);
}
template <class F>
void fields(TrainSection& t, F&& f) {
  f("epochs", t.epochs);
  f("batch_size", t.batch_size);
  f("lr", t.lr);
  f("betas", t.betas);
  f("weight_decay", t.weight_decay);
  f("warmup_steps", t.warmup_steps);
  f("min_lr", t.min_lr);
  f("grad_clip", t.grad_clip);
  f("ema", t.ema);
  f("ema_decay", t.ema_decay);
  f("save_every", t.save_every);
  f("val_every", t.val_every);
  f("seed", t.seed);
}
template <class F>
void fields(AugmentSection& a, F&& f) {
  f("enabled", a.enabled);
  f("translation", a.translation);
  f("rotation_deg", a.rotation_deg);
  f("translation_axes", a.translation_axes);
  f("rotation_axes", a.rotation_axes);
  f("jitter_prob", a.jitter_prob);
  f("jitter", a.jitter);
  f("norm_margin", a.norm_margin);
}
template <class F>
void fields(TrainConfig& c, F&& f) {
  f("preset", c.preset);
  f("policy", c.policy);
  f("data", c.data);
  f("train", c.train);
  f("augment", c.augment);
  f("deploy", c.deploy);
}

TrainConfig parse_train_config(const nlohmann::json& cfg, const std::string& where) {
  TrainConfig c;
  config_table::from_json(cfg, c, where);
  auto bad = [&](const std::string& key, const std::string& what) { throw Error(where + " " + key, what); };
  if (c.preset != "small" && c.preset != "default") bad("preset", "must be small or default");
  if (!c.policy.is_object()) bad("policy", "must be an object of policy.json overrides");
  if (c.data.workspace_min.size() != 3 || c.data.workspace_max.size() != 3)
    bad("data.workspace_min/max", "need 3 numbers each");
  if (c.train.betas.size() != 2) bad("train.betas", "needs 2 numbers");
  if (c.augment.jitter.size() != 4) bad("augment.jitter", "needs 4 numbers");
  if (c.augment.translation_axes.size() != 3) bad("augment.translation_axes", "needs 3 numbers (x, y, z)");
  if (c.augment.rotation_axes.size() != 3) bad("augment.rotation_axes", "needs 3 numbers (x, y, z)");
  const std::string& ens = c.deploy.ensemble;
  if (ens != "new" && ens != "old" && ens != "avg" && ens != "act" && ens != "hato")
    bad("deploy.ensemble", fmt::format("'{}' must be new, old, avg, act or hato", ens));
  if (c.deploy.replan_every < 1 || c.deploy.replan_every > c.data.horizon)
    bad("deploy.replan_every", fmt::format("{} must be in [1, data.horizon = {}]", c.deploy.replan_every, c.data.horizon));
  if (c.deploy.inference_steps < 0) bad("deploy.inference_steps", "must be >= 0 (0: the trained value)");
  return c;
}

}  // namespace dq::trainers
