#include "autograd/profile.h"

#include <algorithm>
#include <vector>

#include <fmt/format.h>

namespace dq::ag {
namespace {
thread_local Profile* t_profile = nullptr;
double since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}
}  // namespace

Profile::Profile() : last_(std::chrono::steady_clock::now()), previous_(t_profile) { t_profile = this; }
Profile::~Profile() { t_profile = previous_; }
Profile* Profile::current() { return t_profile; }

void Profile::op_result(const char* op) {
  const auto now = std::chrono::steady_clock::now();
  Op& o = ops_[op];
  ++o.calls;
  o.forward += std::chrono::duration<double>(now - last_).count();
  last_ = now;
}

void Profile::op_backward(const char* op, double seconds) { ops_[op].backward += seconds; }

void Profile::stage_done(const char* name, double seconds) {
  Stage& s = stages_[name];
  ++s.calls;
  s.seconds += seconds;
  last_ = std::chrono::steady_clock::now();
}

std::string Profile::markdown(int64_t steps) const {
  const double per = steps > 0 ? 1e3 / static_cast<double>(steps) : 1e3;  // ms per step
  std::string md = fmt::format("Per step, averaged over {} steps (wall-clock milliseconds).\n\n", steps);
  std::vector<std::pair<std::string, Stage>> st(stages_.begin(), stages_.end());
  std::sort(st.begin(), st.end(), [](const auto& a, const auto& b) { return a.second.seconds > b.second.seconds; });
  md += "| stage | ms/step | calls/step |\n|---|---|---|\n";
  for (const auto& [name, s] : st)
    md += fmt::format("| {} | {:.2f} | {:.1f} |\n", name, s.seconds * per, static_cast<double>(s.calls) / std::max<int64_t>(1, steps));
  double total = 0;
  for (const auto& [name, o] : ops_) total += o.forward + o.backward;
  std::vector<std::pair<std::string, Op>> v(ops_.begin(), ops_.end());
  std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) {
    return a.second.forward + a.second.backward > b.second.forward + b.second.backward;
  });
  md += "\n| op | forward ms/step | backward ms/step | share of op time | calls/step |\n|---|---|---|---|---|\n";
  for (const auto& [name, o] : v)
    md += fmt::format("| {} | {:.2f} | {:.2f} | {:.1f}% | {:.1f} |\n", name, o.forward * per, o.backward * per,
                      total > 0 ? 100 * (o.forward + o.backward) / total : 0.0,
                      static_cast<double>(o.calls) / std::max<int64_t>(1, steps));
  return md;
}

ProfileStage::ProfileStage(const char* name) : name_(name), prof_(t_profile), t0_(std::chrono::steady_clock::now()) {
  if (prof_) prof_->mark();
}
ProfileStage::~ProfileStage() {
  if (prof_) prof_->stage_done(name_, since(t0_));
}

}  // namespace dq::ag
