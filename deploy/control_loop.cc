#include "deploy/control_loop.h"

#include <algorithm>
#include <chrono>
#include <cmath>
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

CountStats count_stats(std::vector<int64_t> v) {
  CountStats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.median = v[v.size() / 2];
  s.max = v.back();
  return s;
}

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


// The asynchronous inference thread. One input slot (the latest observation's cloud, copied in
// by the control thread; a newer one replaces one the thread has not started) and a double
// buffer of decoded chunks (the thread fills `back_`, then swaps it with `front_` under the
// lock; the control thread copies `front_` out under the lock). All buffers are sized in the
// constructor, so post() and take() never allocate; neither waits for the policy.
class InferenceWorker {
 public:
  InferenceWorker(ActionSource& policy, Watchdog& dog, uint64_t seed, int64_t max_points,
                  const std::function<void()>& before_inference)
      : policy_(policy), dog_(dog), rng_(seed), before_(before_inference) {
    for (policy::Cloud* c : {&in_, &work_}) {
      c->coords.reserve(3 * static_cast<size_t>(max_points));
      c->feats.reserve(6 * static_cast<size_t>(max_points));
    }
    const size_t n = static_cast<size_t>(policy.horizon()) * policy.ensemble_dim();
    for (DecodedChunk* c : {&front_, &back_}) {
      c->horizon = policy.horizon();
      c->values.assign(n, 0.0);
    }
    error_.reserve(512);
    th_ = std::thread([this] { run(); });
  }
  ~InferenceWorker() { stop(); }
  // Asks the thread to finish and joins it (waits for a policy call in progress).
  void stop() {
    {
      std::lock_guard<std::mutex> l(mu_);
      quit_ = true;
    }
    cv_.notify_all();
    if (th_.joinable()) th_.join();
  }

  // Control thread: hands over the observation of tick t (copied; no allocation).
  void post(const policy::Cloud& c, int64_t t) {
    {
      std::lock_guard<std::mutex> l(mu_);
      in_.coords.assign(c.coords.begin(), c.coords.end());
      in_.feats.assign(c.feats.begin(), c.feats.end());
      in_t_ = t;
      in_ready_ = true;
    }
    cv_.notify_one();
  }
  // Control thread: copies the newest chunk not yet taken into *out (same size: no allocation).
  bool take(DecodedChunk* out, int64_t* t_obs, StageTimes* times) {
    std::lock_guard<std::mutex> l(mu_);
    if (seq_ == taken_) return false;
    superseded_ += static_cast<int>(seq_ - taken_ - 1);
    taken_ = seq_;
    std::copy(front_.values.begin(), front_.values.end(), out->values.begin());
    *t_obs = front_t_;
    *times = front_times_;
    return true;
  }
  bool busy() {
    std::lock_guard<std::mutex> l(mu_);
    return running_ || in_ready_;
  }
  // The policy call's failure, if any (the thread then stops taking observations).
  bool failed(std::string* what) {
    std::lock_guard<std::mutex> l(mu_);
    if (!failed_) return false;
    if (what) *what = error_;
    return true;
  }
  int superseded() {
    std::lock_guard<std::mutex> l(mu_);
    return superseded_;
  }
  int computed() {  // chunks the policy completed
    std::lock_guard<std::mutex> l(mu_);
    return static_cast<int>(seq_);
  }
  int untaken() {  // completed chunks the control thread has not taken (yet)
    std::lock_guard<std::mutex> l(mu_);
    return static_cast<int>(seq_ - taken_);
  }

 private:
  void run() {
    std::unique_lock<std::mutex> l(mu_);
    for (;;) {
      cv_.wait(l, [this] { return quit_ || in_ready_; });
      if (quit_) return;
      work_.coords.assign(in_.coords.begin(), in_.coords.end());
      work_.feats.assign(in_.feats.begin(), in_.feats.end());
      const int64_t t = in_t_;
      in_ready_ = false;
      running_ = true;
      l.unlock();
      StageTimes times;
      std::string err;
      dog_.begin();
      try {
        if (before_) before_();
        policy_.predict_chunk(work_, t, rng_, &back_, &times);
      } catch (const std::exception& e) {
        err = e.what();
      }
      dog_.end();
      l.lock();
      running_ = false;
      if (!err.empty()) {
        error_ = err;
        failed_ = true;
        return;
      }
      std::swap(front_, back_);
      front_t_ = t;
      front_times_ = times;
      ++seq_;
    }
  }

  ActionSource& policy_;
  Watchdog& dog_;
  Rng rng_;
  std::function<void()> before_;
  std::mutex mu_;
  std::condition_variable cv_;
  policy::Cloud in_, work_;
  int64_t in_t_ = -1, front_t_ = -1;
  bool in_ready_ = false, running_ = false, quit_ = false, failed_ = false;
  DecodedChunk front_, back_;
  StageTimes front_times_;
  uint64_t seq_ = 0, taken_ = 0;
  int superseded_ = 0;
  std::string error_;
  std::thread th_;
};

// The recorder's own thread: the control thread copies each tick's frame (low-dim record and
// camera images) into a free slot of a preallocated ring and goes on; this thread appends the
// slots to the episode::Writer in order (PNG encoding allocates — here, not on the control
// thread). If every slot is full the control thread waits for one (counted: a recording never
// loses a frame, and the wait shows in that tick's latency).
class RecorderThread {
 public:
  static constexpr int kSlots = 16;
  RecorderThread(episode::Writer& w, const std::vector<episode::CameraInfo>& cams, size_t joints) : w_(w) {
    slots_.resize(kSlots);
    for (auto& s : slots_) {
      s.frame.joints.reserve(std::max<size_t>(joints, 16));
      s.images.resize(cams.size());
      for (size_t c = 0; c < cams.size(); ++c) {
        s.images[c].color.create(cams[c].height, cams[c].width, CV_8UC3);
        s.images[c].depth.create(cams[c].height, cams[c].width, CV_16UC1);
      }
    }
    error_.reserve(512);
    th_ = std::thread([this] { run(); });
  }
  ~RecorderThread() { finish(); }

  // Control thread. Returns false if the writer failed (what() says why); waits only when the
  // ring is full.
  bool push(const episode::Frame& f, const std::vector<episode::CameraFrame>& images) {
    std::unique_lock<std::mutex> l(mu_);
    if (count_ == kSlots) {
      ++waits_;
      cv_.wait(l, [this] { return count_ < kSlots || failed_; });
    }
    if (failed_) return false;
    Slot& s = slots_[static_cast<size_t>((head_ + count_) % kSlots)];
    l.unlock();  // the slot is the control thread's until count_ grows
    s.frame.seq = f.seq;
    s.frame.t = f.t;
    s.frame.tcp = f.tcp;
    s.frame.joints.assign(f.joints.begin(), f.joints.end());
    s.frame.hand = f.hand;
    s.frame.action_tcp = f.action_tcp;
    s.frame.action_hand = f.action_hand;
    s.frame.clutch = f.clutch;
    s.frame.buttons = f.buttons;
    for (size_t c = 0; c < s.images.size() && c < images.size(); ++c) {
      images[c].color.copyTo(s.images[c].color);
      images[c].depth.copyTo(s.images[c].depth);
    }
    l.lock();
    ++count_;
    l.unlock();
    cv_.notify_all();
    return true;
  }
  // Writes everything queued, then joins the thread. Returns false if the writer failed.
  bool finish() {
    {
      std::lock_guard<std::mutex> l(mu_);
      quit_ = true;
    }
    cv_.notify_all();
    if (th_.joinable()) th_.join();
    return !failed_;
  }
  const std::string& what() const { return error_; }
  int waits() const { return waits_; }

 private:
  struct Slot {
    episode::Frame frame;
    std::vector<episode::CameraFrame> images;
  };
  void run() {
    std::unique_lock<std::mutex> l(mu_);
    for (;;) {
      cv_.wait(l, [this] { return count_ > 0 || quit_; });
      if (count_ == 0) return;  // quit and drained
      Slot& s = slots_[static_cast<size_t>(head_)];
      l.unlock();
      try {
        w_.append(s.frame, s.images);
      } catch (const std::exception& e) {
        l.lock();
        error_ = e.what();
        failed_ = true;
        cv_.notify_all();
        return;
      }
      l.lock();
      head_ = (head_ + 1) % kSlots;
      --count_;
      cv_.notify_all();
    }
  }
  episode::Writer& w_;
  std::vector<Slot> slots_;
  std::mutex mu_;
  std::condition_variable cv_;
  int head_ = 0, count_ = 0, waits_ = 0;
  bool quit_ = false, failed_ = false;
  std::string error_;
  std::thread th_;
};

}  // namespace

InferenceMode parse_inference_mode(const std::string& s) {
  if (s == "sync") return InferenceMode::kSync;
  if (s == "async") return InferenceMode::kAsync;
  throw UsageError("inference mode must be sync or async (got '" + s + "')");
}

const char* to_string(InferenceMode m) { return m == InferenceMode::kAsync ? "async" : "sync"; }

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
                       {"command", st(command)}, {"record", st(record)}, {"tick", st(tick)}}},
          {"phases", ph},
          {"cloud_sizes", {{"points", {{"median", points.median}, {"max", points.max}}},
                           {"voxels", {{"median", voxels.median}, {"max", voxels.max}}}}},
          {"inference_mode", inference_mode}, {"observations", observations}, {"stale_chunks", stale_chunks},
          {"superseded_chunks", superseded_chunks}, {"inference_in_flight_at_end", inference_in_flight_at_end},
          {"chunks_unused_at_end", unused_at_end}, {"recorder_waits", recorder_waits},
          {"delay_ticks", {{"median", delay_ticks.median_ms}, {"p99", delay_ticks.p99_ms}, {"max", delay_ticks.max_ms}}}};
}

std::string LoopReport::summary() const {
  std::string s = fmt::format("{} ticks, {} policy calls ({} inference), stopped: {}\n", steps, replans, inference_mode, stop_reason);
  s += fmt::format("latency ms (median / p99 / max): capture {:.1f}/{:.1f}/{:.1f}, cloud {:.1f}/{:.1f}/{:.1f}, "
                   "inference {:.1f}/{:.1f}/{:.1f}, command {:.2f}/{:.2f}/{:.2f}, tick {:.1f}/{:.1f}/{:.1f}\n",
                   capture.median_ms, capture.p99_ms, capture.max_ms, cloud.median_ms, cloud.p99_ms, cloud.max_ms,
                   inference.median_ms, inference.p99_ms, inference.max_ms, command.median_ms, command.p99_ms,
                   command.max_ms, tick.median_ms, tick.p99_ms, tick.max_ms);
  if (observations > 0)
    s += fmt::format("cloud per observation (median / max): {} / {} points, {} / {} voxels\n", points.median, points.max,
                     voxels.median, voxels.max);
  if (record.max_ms > 0)
    s += fmt::format("recorder hand-off (inside the tick) ms: {:.2f}/{:.2f}/{:.2f}; {} waits for a free slot\n",
                     record.median_ms, record.p99_ms, record.max_ms, recorder_waits);
  s += fmt::format("missed deadlines ({:.0f} ms period): {} of {} ticks; safety: {} clipped, {} rate-limited", period_ms,
                   missed_deadlines, steps, clipped, rate_limited);
  if (inference_mode == "async")
    s += fmt::format("\nasync inference: {} observations posted, {} chunks computed, delay (ticks from observation to use) "
                     "median {:.0f} / max {:.0f}; {} stale (>= horizon, dropped), {} superseded; at the end {} in flight, {} not used",
                     observations, replans, delay_ticks.median_ms, delay_ticks.max_ms, stale_chunks, superseded_chunks,
                     inference_in_flight_at_end, unused_at_end);
  for (const auto& p : phases) s += fmt::format("\nphase {}: {}", p.name, p.success ? "success" : "not reached");
  return s;
}

LoopReport run_loop(hw::Backend& backend, ActionSource& policy, const LoopConfig& cfg, episode::Writer* recorder) {
  using clock = std::chrono::steady_clock;
  auto ms = [](clock::time_point a, clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  // A chunk with a NaN or infinity (damaged weights, a diverged network) never reaches the
  // robot: the arm stops (the catch below) and the loop ends with one line saying why.
  auto require_finite = [](const DecodedChunk& ch, int64_t t_obs) {
    for (double v : ch.values)
      if (!std::isfinite(v))
        throw Error(fmt::format("the policy produced a non-finite action (observation of tick {}); the arm was "
                                "stopped (damaged weights or a diverged network?)",
                                t_obs));
  };
  if (cfg.replan_every < 1 || cfg.replan_every > policy.horizon())
    throw UsageError(fmt::format("replan interval must be 1..{} (the horizon)", policy.horizon()));
  const bool async = cfg.inference == InferenceMode::kAsync;
  const episode::Meta meta = backend.describe();
  const double period_ms = 1000.0 / meta.control_rate_hz;
  const int dim = policy.ensemble_dim();
  const int H = policy.horizon();
  const int max_chunks = (H + cfg.replan_every - 1) / cfg.replan_every + 1;
  // ---- everything the ticks use, allocated here -------------------------------------------
  TemporalEnsemble ens(cfg.ensemble, dim, H, max_chunks, cfg.act_k, cfg.hato_tau);
  SafetyFilter safety(cfg.safety);
  Rng rng(cfg.seed);
  LoopReport rep;
  rep.period_ms = period_ms;
  rep.inference_mode = to_string(cfg.inference);
  const size_t max_steps = static_cast<size_t>(std::max(0, cfg.max_steps));
  std::vector<double> t_cap, t_cloud, t_inf, t_cmd, t_rec, t_tick, delays;
  for (auto* v : {&t_cap, &t_cloud, &t_inf, &t_cmd, &t_rec, &t_tick, &delays}) v->reserve(max_steps + 1);
  std::vector<int64_t> n_points, n_voxels;  // per observation
  n_points.reserve(max_steps + 1);
  n_voxels.reserve(max_steps + 1);
  rep.codes.reserve(max_steps);
  std::vector<episode::CameraFrame> frames(meta.cameras.size());
  for (size_t c = 0; c < frames.size(); ++c) {  // the backend renders / copies into these
    frames[c].color.create(meta.cameras[c].height, meta.cameras[c].width, CV_8UC3);
    frames[c].depth.create(meta.cameras[c].height, meta.cameras[c].width, CV_16UC1);
  }
  ObservationBuffers obs;
  policy.reserve_observation(meta.cameras, &obs);
  std::vector<double> action(static_cast<size_t>(dim));
  std::vector<std::array<double, 7>> path;
  path.reserve(SafetyResult::kMaxSteps);
  DecodedChunk chunk;
  chunk.horizon = H;
  chunk.values.assign(static_cast<size_t>(H) * dim, 0.0);
  SafetyResult sr;
  hw::RobotState st = backend.state();
  st.joints.reserve(64);
  episode::Frame rec_frame;  // the tick's record, copied into the recorder's ring
  rec_frame.joints.reserve(64);
  Watchdog dog(backend, cfg.watchdog_s);
  std::unique_ptr<InferenceWorker> worker;
  std::unique_ptr<RecorderThread> rec_thread;
  if (recorder) rec_thread = std::make_unique<RecorderThread>(*recorder, meta.cameras, st.joints.size());
  if (async) worker = std::make_unique<InferenceWorker>(policy, dog, cfg.seed, obs.max_points, cfg.before_inference);

  TcpPose start;
  start.p = {st.tcp[0], st.tcp[1], st.tcp[2]};
  start.R = geom::quat_to_matrix({st.tcp[3], st.tcp[4], st.tcp[5], st.tcp[6]});
  safety.reset(start);
  std::array<double, 6> hand_cmd = st.hand;
  rep.stop_reason = "max steps";
  std::string failure;
  try {
    for (int t = 0; t < cfg.max_steps; ++t) {
      if (cfg.on_tick) cfg.on_tick(t);
      if (g_stop.load()) {
        rep.stop_reason = "stop requested (signal)";
        backend.safe_stop();
        break;
      }
      if (dog.fired()) {
        rep.stop_reason = fmt::format("watchdog: inference stalled > {:.1f} s", cfg.watchdog_s);
        break;
      }
      if (async && worker->failed(&failure)) {
        backend.safe_stop();
        break;
      }
      auto a = clock::now();
      double stamp = 0;
      backend.capture(frames, &stamp);
      backend.read_state(st);
      auto b = clock::now();
      const bool replan = t % cfg.replan_every == 0;
      if (replan) {
        StageTimes times;
        policy.build_observation(frames, meta.cameras, &obs, &times);
        t_cloud.push_back(times.cloud_ms);
        n_points.push_back(times.points);
        n_voxels.push_back(times.voxels);
        rep.observations++;
        if (async) {
          worker->post(obs.cloud, t);
        } else {
          dog.begin();
          if (cfg.before_inference) cfg.before_inference();
          policy.predict_chunk(obs.cloud, t, rng, &chunk, &times);
          dog.end();
          require_finite(chunk, t);
          ens.add(chunk.values.data(), t);
          t_inf.push_back(times.inference_ms);
          delays.push_back(0);
          rep.replans++;
        }
      }
      if (async) {
        int64_t t_obs = 0;
        StageTimes times;
        if (worker->take(&chunk, &t_obs, &times)) {
          const int64_t d = t - t_obs;  // ticks since the chunk's observation
          t_inf.push_back(times.inference_ms);
          delays.push_back(static_cast<double>(d));
          require_finite(chunk, t_obs);
          if (d >= H)
            rep.stale_chunks++;
          else
            ens.add(chunk.values.data(), t_obs, static_cast<int>(d));  // its step d is this tick's
        }
      }
      auto c = clock::now();
      std::array<double, 7> tcp;
      int code = -1;
      path.clear();  // empty = nothing to do: hold
      if (ens.get(t, action.data())) {
        policy.to_command(action.data(), &tcp, &hand_cmd, &code);
        TcpPose target;
        target.p = {tcp[0], tcp[1], tcp[2]};
        target.R = geom::quat_to_matrix({tcp[3], tcp[4], tcp[5], tcp[6]});
        safety.filter(target, &sr);
        rep.clipped += sr.clipped;
        rep.rate_limited += sr.rate_limited;
        for (int i = 0; i < sr.n; ++i) {
          auto q = geom::matrix_to_quat(sr.steps[i].R);
          path.push_back({sr.steps[i].p.x(), sr.steps[i].p.y(), sr.steps[i].p.z(), q[0], q[1], q[2], q[3]});
        }
      }
      backend.command(path, hand_cmd);
      rep.codes.push_back(code);
      auto d = clock::now();
      if (recorder) {
        episode::Frame& f = rec_frame;
        f.t = stamp > 0 ? stamp : 1e-3 * (t + 1);
        f.tcp = st.tcp;
        f.joints = st.joints;
        f.hand = st.hand;
        f.action_tcp = path.empty() ? st.tcp : path.back();
        f.action_hand = hand_cmd;
        f.clutch = 1;
        if (!rec_thread->push(f, frames)) {
          backend.safe_stop();
          rec_thread->finish();
          throw Error("recording failed: " + rec_thread->what());
        }
      }
      auto e = clock::now();
      double tick_ms = ms(a, e);
      t_cap.push_back(ms(a, b));
      t_cmd.push_back(ms(c, d));
      if (recorder) t_rec.push_back(ms(d, e));
      t_tick.push_back(tick_ms);
      if (tick_ms > period_ms) rep.missed_deadlines++;
      rep.steps = t + 1;
      backend.advance();
      if (cfg.stop_when_task_over && backend.task_over()) {
        rep.stop_reason = "task over";
        break;
      }
    }
  } catch (...) {
    backend.safe_stop();  // whatever failed, the arm stops (the inference thread is joined by ~worker)
    throw;
  }
  if (rec_thread) {
    rep.recorder_waits = rec_thread->waits();
    if (!rec_thread->finish()) {  // all queued frames written (the episode is complete)
      backend.safe_stop();
      throw Error("recording failed: " + rec_thread->what());
    }
  }
  if (worker) {
    rep.inference_in_flight_at_end = worker->busy() ? 1 : 0;
    worker->stop();  // joins the inference thread (after a policy call in progress)
    rep.superseded_chunks = worker->superseded();
    rep.replans = worker->computed();
    rep.unused_at_end = worker->untaken();
    if (worker->failed(&failure)) {
      backend.safe_stop();
      throw Error("inference failed: " + failure);
    }
  }
  if (dog.fired() && rep.stop_reason.rfind("watchdog", 0) != 0)
    rep.stop_reason = fmt::format("watchdog: inference stalled > {:.1f} s", cfg.watchdog_s);
  rep.capture = stats(t_cap);
  rep.cloud = stats(t_cloud);
  rep.inference = stats(t_inf);
  rep.command = stats(t_cmd);
  rep.record = stats(t_rec);
  rep.tick = stats(t_tick);
  rep.delay_ticks = stats(delays);
  rep.points = count_stats(std::move(n_points));
  rep.voxels = count_stats(std::move(n_voxels));
  rep.phases = backend.phases();
  return rep;
}

}  // namespace dq::deploy
