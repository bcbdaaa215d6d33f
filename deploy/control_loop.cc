#include "deploy/control_loop.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <mutex>
#include <thread>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "core/error.h"
#include "core/geometry.h"
#include "core/log.h"

namespace dq::deploy {

namespace {
std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) { g_stop.store(true); }

StageStats stats(std::vector<double> v) {
  StageStats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.median_ms = v[v.size() / 2];
  s.p99_ms = v[std::min(v.size() - 1, static_cast<size_t>(std::ceil(0.99 * v.size())) - 1)];
  s.max_ms = v.back();
  return s;
}

// Watches for inference stalls from its own thread.
class Watchdog {
 public:
  Watchdog(hw::Backend& b, double limit_s) : b_(b), limit_(limit_s), th_([this] { loop(); }) {}
  ~Watchdog() {
    {
      std::lock_guard<std::mutex> l(mu_);
      quit_ = true;
    }
    cv_.notify_all();
    th_.join();
  }
  void begin() {
    std::lock_guard<std::mutex> l(mu_);
    busy_ = true;
    since_ = std::chrono::steady_clock::now();
    cv_.notify_all();
  }
  void end() {
    std::lock_guard<std::mutex> l(mu_);
    busy_ = false;
  }
  bool fired() const { return fired_; }

 private:
  void loop() {
    std::unique_lock<std::mutex> l(mu_);
    while (!quit_) {
      cv_.wait_for(l, std::chrono::milliseconds(50));
      if (busy_ && !fired_ &&
          std::chrono::duration<double>(std::chrono::steady_clock::now() - since_).count() > limit_) {
        fired_ = true;
        b_.safe_stop();
      }
    }
  }
  hw::Backend& b_;
  double limit_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool busy_ = false, quit_ = false;
  std::atomic<bool> fired_{false};
  std::chrono::steady_clock::time_point since_;
  std::thread th_;
};

}  // namespace

void request_stop() { g_stop.store(true); }
void reset_stop_request() { g_stop.store(false); }
void install_signal_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

nlohmann::json LoopReport::to_json() const {
  auto st = [](const StageStats& s) { return nlohmann::json{{"median_ms", s.median_ms}, {"p99_ms", s.p99_ms}, {"max_ms", s.max_ms}}; };
  nlohmann::json ph = nlohmann::json::array();
  for (const auto& p : phases) ph.push_back({{"phase", p.name}, {"success", p.success}, {"frame", p.frame}});
  return {{"steps", steps}, {"replans", replans}, {"missed_deadlines", missed_deadlines}, {"period_ms", period_ms},
          {"safety_clipped", clipped}, {"safety_rate_limited", rate_limited}, {"stop_reason", stop_reason},
          {"latency", {{"capture", st(capture)}, {"cloud", st(cloud)}, {"inference", st(inference)},
                       {"command", st(command)}, {"tick", st(tick)}}},
          {"phases", ph}};
}

std::string LoopReport::summary() const {
  std::string s = fmt::format("{} ticks, {} policy calls, stopped: {}\n", steps, replans, stop_reason);
  s += fmt::format("latency ms (median / p99 / max): capture {:.1f}/{:.1f}/{:.1f}, cloud {:.1f}/{:.1f}/{:.1f}, "
                   "inference {:.1f}/{:.1f}/{:.1f}, command {:.2f}/{:.2f}/{:.2f}, tick {:.1f}/{:.1f}/{:.1f}\n",
                   capture.median_ms, capture.p99_ms, capture.max_ms, cloud.median_ms, cloud.p99_ms, cloud.max_ms,
                   inference.median_ms, inference.p99_ms, inference.max_ms, command.median_ms, command.p99_ms,
                   command.max_ms, tick.median_ms, tick.p99_ms, tick.max_ms);
  s += fmt::format("missed deadlines ({:.0f} ms period): {} of {} ticks; safety: {} clipped, {} rate-limited", period_ms,
                   missed_deadlines, steps, clipped, rate_limited);
  for (const auto& p : phases) s += fmt::format("\nphase {}: {}", p.name, p.success ? "success" : "not reached");
  return s;
}

LoopReport run_loop(hw::Backend& backend, PolicyRunner& policy, const LoopConfig& cfg, episode::Writer* recorder) {
  using clock = std::chrono::steady_clock;
  auto ms = [](clock::time_point a, clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  if (cfg.replan_every < 1 || cfg.replan_every > policy.horizon())
    throw UsageError(fmt::format("replan interval must be 1..{} (the horizon)", policy.horizon()));
  const episode::Meta meta = backend.describe();
  const double period_ms = 1000.0 / meta.control_rate_hz;
  const int dim = policy.ensemble_dim();
  const int max_chunks = (policy.horizon() + cfg.replan_every - 1) / cfg.replan_every + 1;
  TemporalEnsemble ens(cfg.ensemble, dim, policy.horizon(), max_chunks, cfg.act_k, cfg.hato_tau);
  SafetyFilter safety(cfg.safety);
  Rng rng(cfg.seed);
  LoopReport rep;
  rep.period_ms = period_ms;
  std::vector<double> t_cap, t_cloud, t_inf, t_cmd, t_tick;
  for (auto* v : {&t_cap, &t_cloud, &t_inf, &t_cmd, &t_tick}) v->reserve(static_cast<size_t>(cfg.max_steps));
  rep.codes.reserve(static_cast<size_t>(cfg.max_steps));
  std::vector<episode::CameraFrame> frames;
  std::vector<double> action(static_cast<size_t>(dim));
  std::vector<std::array<double, 7>> path;
  path.reserve(SafetyResult::kMaxSteps);
  DecodedChunk chunk;
  SafetyResult sr;
  Watchdog dog(backend, cfg.watchdog_s);

  hw::RobotState s0 = backend.state();
  TcpPose start;
  start.p = {s0.tcp[0], s0.tcp[1], s0.tcp[2]};
  start.R = geom::quat_to_matrix({s0.tcp[3], s0.tcp[4], s0.tcp[5], s0.tcp[6]});
  safety.reset(start);
  std::array<double, 6> hand_cmd = s0.hand;
  rep.stop_reason = "max steps";
  for (int t = 0; t < cfg.max_steps; ++t) {
    if (g_stop.load()) {
      rep.stop_reason = "stop requested (signal)";
      backend.safe_stop();
      break;
    }
    if (dog.fired()) {
      rep.stop_reason = fmt::format("watchdog: inference stalled > {:.1f} s", cfg.watchdog_s);
      break;
    }
    auto a = clock::now();
    double stamp = 0;
    backend.capture(frames, &stamp);
    hw::RobotState st = backend.state();
    auto b = clock::now();
    double cloud_ms = 0, inf_ms = 0;
    if (t % cfg.replan_every == 0) {
      StageTimes times;
      dog.begin();
      policy.predict(frames, meta.cameras, rng, &chunk, &times);
      dog.end();
      ens.add(chunk.values.data(), t);
      cloud_ms = times.cloud_ms;
      inf_ms = times.inference_ms;
      rep.replans++;
    }
    auto c = clock::now();
    std::array<double, 7> tcp;
    int code = -1;
    if (ens.get(t, action.data())) {
      policy.to_command(action.data(), &tcp, &hand_cmd, &code);
      TcpPose target;
      target.p = {tcp[0], tcp[1], tcp[2]};
      target.R = geom::quat_to_matrix({tcp[3], tcp[4], tcp[5], tcp[6]});
      safety.filter(target, &sr);
      rep.clipped += sr.clipped;
      rep.rate_limited += sr.rate_limited;
      path.clear();
      for (int i = 0; i < sr.n; ++i) {
        auto q = geom::matrix_to_quat(sr.steps[i].R);
        path.push_back({sr.steps[i].p.x(), sr.steps[i].p.y(), sr.steps[i].p.z(), q[0], q[1], q[2], q[3]});
      }
    } else {
      path.clear();  // nothing to do: hold
    }
    backend.command(path, hand_cmd);
    rep.codes.push_back(code);
    auto d = clock::now();
    if (recorder) {
      episode::Frame f;
      f.t = stamp > 0 ? stamp : 1e-3 * (t + 1);
      f.tcp = st.tcp;
      f.joints = st.joints;
      f.hand = st.hand;
      f.action_tcp = path.empty() ? st.tcp : path.back();
      f.action_hand = hand_cmd;
      f.clutch = 1;
      recorder->append(f, frames);
    }
    double tick_ms = ms(a, d);
    t_cap.push_back(ms(a, b));
    if (t % cfg.replan_every == 0) {
      t_cloud.push_back(cloud_ms);
      t_inf.push_back(inf_ms);
    }
    t_cmd.push_back(ms(c, d));
    t_tick.push_back(tick_ms);
    if (tick_ms > period_ms) rep.missed_deadlines++;
    rep.steps = t + 1;
    backend.advance();
    if (cfg.stop_when_task_over && backend.task_over()) {
      rep.stop_reason = "task over";
      break;
    }
  }
  if (dog.fired() && rep.stop_reason.rfind("watchdog", 0) != 0)
    rep.stop_reason = fmt::format("watchdog: inference stalled > {:.1f} s", cfg.watchdog_s);
  rep.capture = stats(t_cap);
  rep.cloud = stats(t_cloud);
  rep.inference = stats(t_inf);
  rep.command = stats(t_cmd);
  rep.tick = stats(t_tick);
  rep.phases = backend.phases();
  return rep;
}

}  // namespace dq::deploy
