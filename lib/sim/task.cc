#include "sim/task.h"

#include <fmt/format.h>

#include <cmath>

#include "core/config.h"
#include "core/error.h"
#include "sim/internal/assets.h"
#include "sim/internal/tasks.h"
#include "sim/task_file.h"

namespace dq::sim {

std::vector<std::string> task_names() { return {"pick_place", "open_jar", "open_oven", "pour", "toast_bread"}; }

namespace {
std::unique_ptr<Task> builtin_file(const std::string& text, const std::string& file) {
  const std::string where = file + " (built in)";
  return parse_task_file(config::parse_yaml(text, where), where, ".");
}
}  // namespace

std::unique_ptr<Task> make_task(const std::string& name) {
  if (is_task_file(name)) return load_task_file(name);
  if (name == "pick_place") return builtin_file(internal::asset_pick_place_yaml(), "pick_place.yaml");
  if (name == "toast_bread") return builtin_file(internal::asset_toast_bread_yaml(), "toast_bread.yaml");
  if (name == "open_jar") return internal::make_open_jar();
  if (name == "open_oven") return internal::make_open_oven();
  if (name == "pour") return internal::make_pour();
  std::string known;
  for (auto& n : task_names()) known += (known.empty() ? "" : ", ") + n;
  throw dq::UsageError(fmt::format("unknown task '{}' (known: {}; or a task file, FILE.yaml)", name, known));
}

PhaseTracker::PhaseTracker(const Task& task, int dwell) : task_(task), dwell_(dwell), names_(task.phases()) {
  frames_.assign(names_.size(), -1);
}

void PhaseTracker::update(const Cell& cell, int64_t frame) {
  if (all_reached()) return;
  if (task_.phase_condition(reached_, cell)) {
    if (++streak_ >= dwell_) {
      frames_[reached_] = frame;
      ++reached_;
      streak_ = 0;
    }
  } else {
    streak_ = 0;
  }
}

namespace body_state {
Eigen::Vector3d pos(const Cell& c, int body) { return Eigen::Map<const Eigen::Vector3d>(c.data()->xpos + 3 * body); }
Eigen::Quaterniond quat(const Cell& c, int body) {
  const double* q = c.data()->xquat + 4 * body;
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
}
static bool in_subtree(const mjModel* m, int body, int root) {
  while (body > 0) {
    if (body == root) return true;
    body = m->body_parentid[body];
  }
  return body == root;
}
int contacts_between(const Cell& c, int a, int b, bool a_subtree) {
  const mjModel* m = c.model();
  const mjData* d = c.data();
  int n = 0;
  for (int i = 0; i < d->ncon; ++i) {
    int b1 = m->geom_bodyid[d->contact[i].geom1], b2 = m->geom_bodyid[d->contact[i].geom2];
    auto is_a = [&](int bb) { return a_subtree ? in_subtree(m, bb, a) : bb == a; };
    if ((is_a(b1) && b2 == b) || (is_a(b2) && b1 == b)) ++n;
  }
  return n;
}
bool touching(const Cell& c, int geom, int body) {
  const mjModel* m = c.model();
  const mjData* d = c.data();
  for (int k = 0; k < d->ncon; ++k) {
    const int g1 = d->contact[k].geom1, g2 = d->contact[k].geom2;
    if ((g1 == geom && m->geom_bodyid[g2] == body) || (g2 == geom && m->geom_bodyid[g1] == body)) return true;
  }
  return false;
}
double yaw(const Cell& c, int body) {
  const Eigen::Matrix3d R = quat(c, body).toRotationMatrix();
  return std::atan2(R(1, 0), R(0, 0));
}
}  // namespace body_state

}  // namespace dq::sim
