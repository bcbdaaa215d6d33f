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
    s.frame.image_age_ms = f.image_age_ms;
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
bool stop_requested() { return g_stop.load(); }
void install_signal_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

std::string LoopReport::stop_reason() const {
  switch (stop) {
    case StopReason::kMaxSteps: return "max steps";
    case StopReason::kTaskOver: return "task over";
    case StopReason::kSignal: return "stop requested (signal)";
    case StopReason::kWatchdog: return fmt::format("watchdog: inference stalled > {:.1f} s", watchdog_s);
    case StopReason::kHeartbeat:
      return fmt::format("heartbeat: no control tick for {:.1f} s (limit {:.1f} s); the arm was stopped", stalled_s,
                         heartbeat_s);
  }
  return "?";
}

nlohmann::json LoopReport::to_json() const {
  auto st = [](const StageStats& s) { return nlohmann::json{{"median_ms", s.median_ms}, {"p99_ms", s.p99_ms}, {"max_ms", s.max_ms}}; };
  nlohmann::json ph = nlohmann::json::array();
  for (const auto& p : phases) ph.push_back({{"phase", p.name}, {"success", p.success}, {"frame", p.frame}});
  return {{"steps", steps}, {"replans", replans}, {"missed_deadlines", missed_deadlines}, {"period_ms", period_ms},
          {"safety_clipped", clipped}, {"safety_rate_limited", rate_limited}, {"stop_reason", stop_reason()},
          {"latency", {{"capture", st(capture)}, {"cloud", st(cloud)}, {"inference", st(inference)},
                       {"command", st(command)}, {"record", st(record)}, {"tick", st(tick)}}},
          {"phases", ph},
          {"cloud_sizes", {{"points", {{"median", points.median}, {"max", points.max}}},
                           {"voxels", {{"median", voxels.median}, {"max", voxels.max}}}}},
          {"inference_mode", to_string(inference_mode)}, {"observations", observations}, {"stale_chunks", stale_chunks},
          {"superseded_chunks", superseded_chunks}, {"inference_in_flight_at_end", inference_in_flight_at_end},
          {"chunks_unused_at_end", unused_at_end}, {"recorder_waits", recorder_waits},
          {"paused_ticks", paused_ticks}, {"pauses", pauses},
          {"delay_ticks", {{"median", delay_ticks.median_ms}, {"p99", delay_ticks.p99_ms}, {"max", delay_ticks.max_ms}}}};
}

std::string LoopReport::summary() const {
  std::string s = fmt::format("{} ticks, {} policy calls ({} inference), stopped: {}\n", steps, replans, to_string(inference_mode),
                              stop_reason());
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
  if (inference_mode == InferenceMode::kAsync)
    s += fmt::format("\nasync inference: {} observations posted, {} chunks computed, delay (ticks from observation to use) "
                     "median {:.0f} / max {:.0f}; {} stale (>= horizon, dropped), {} superseded; at the end {} in flight, {} not used",
                     observations, replans, delay_ticks.median_ms, delay_ticks.max_ms, stale_chunks, superseded_chunks,
                     inference_in_flight_at_end, unused_at_end);
  if (pauses > 0) s += fmt::format("\npaused {} times, {} ticks in all (the arm held)", pauses, paused_ticks);
  for (const auto& p : phases) s += fmt::format("\nphase {}: {}", p.name, p.success ? "success" : "not reached");
  return s;
}

namespace {

// A chunk with a NaN or infinity (damaged weights, a diverged network) never reaches the robot:
// the arm stops (Loop::run's catch) and the loop ends with one line saying why.
void require_finite(const DecodedChunk& ch, int64_t t_obs) {
  for (double v : ch.values)
    if (!std::isfinite(v))
      throw Error(fmt::format("the policy produced a non-finite action (observation of tick {}); the arm was "
                              "stopped (damaged weights or a diverged network?)",
                              t_obs));
}

using Clock = std::chrono::steady_clock;
double ms_between(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

// One run of the loop: everything the ticks use, sized in the constructor, and the tick's stages
// in the order run() calls them.
class Loop {
 public:
  Loop(hw::Backend& backend, ActionSource& policy, const LoopConfig& cfg, episode::Writer* recorder)
      : backend_(backend), policy_(policy), cfg_(cfg), recorder_(recorder), async_(cfg.inference == InferenceMode::kAsync),
        meta_(backend.describe()), dim_(policy.ensemble_dim()), H_(policy.horizon()),
        ens_(cfg.ensemble, dim_, H_, (H_ + cfg.replan_every - 1) / cfg.replan_every + 1, cfg.act_k, cfg.hato_tau),
        safety_(cfg.safety, meta_.control_rate_hz), rng_(cfg.seed), dog_(backend, cfg.watchdog_s),
        beat_(backend, cfg.heartbeat_s) {
    check_ages_ = backend.image_age_limits(&age_limits_);
    rep_.period_ms = 1000.0 / meta_.control_rate_hz;
    rep_.inference_mode = cfg.inference;
    rep_.watchdog_s = cfg.watchdog_s;
    rep_.heartbeat_s = cfg.heartbeat_s;
    const size_t max_steps = static_cast<size_t>(std::max(0, cfg.max_steps));
    for (auto* v : {&t_cap_, &t_cloud_, &t_inf_, &t_cmd_, &t_rec_, &t_tick_, &delays_}) v->reserve(max_steps + 1);
    n_points_.reserve(max_steps + 1);
    n_voxels_.reserve(max_steps + 1);
    rep_.codes.reserve(max_steps);
    frames_.resize(meta_.cameras.size());
    for (size_t c = 0; c < frames_.size(); ++c) {  // the backend renders / copies into these
      frames_[c].color.create(meta_.cameras[c].height, meta_.cameras[c].width, CV_8UC3);
      frames_[c].depth.create(meta_.cameras[c].height, meta_.cameras[c].width, CV_16UC1);
    }
    policy.reserve_observation(meta_.cameras, &obs_);
    action_.resize(static_cast<size_t>(dim_));
    path_.reserve(SafetyResult::kMaxSteps);
    chunk_.horizon = H_;
    chunk_.values.assign(static_cast<size_t>(H_) * dim_, 0.0);
    st_ = backend.state();
    st_.joints.reserve(64);
    rec_frame_.joints.reserve(64);
    if (recorder) rec_thread_ = std::make_unique<RecorderThread>(*recorder, meta_.cameras, st_.joints.size());
    if (async_) worker_ = std::make_unique<InferenceWorker>(policy, dog_, cfg.seed, obs_.max_points, cfg.before_inference);
    safety_.reset(tcp_from_array(st_.tcp));
    hand_cmd_ = st_.hand;
  }

  LoopReport run() {
    try {
      for (int t = 0; t < cfg_.max_steps; ++t) {
        beat_.beat();
        if (cfg_.on_tick) cfg_.on_tick(t);
        if (should_stop()) break;
        const auto a = Clock::now();
        double stamp = 0;
        backend_.capture(frames_, &stamp);
        backend_.read_state(st_);
        if (check_ages_) check_image_ages(t);
        const auto b = Clock::now();
        const bool hold = cfg_.enabled && !cfg_.enabled();
        if (hold) {
          pause(t);
        } else {
          if (holding_) resume(t);
          if ((t - resume_t_) % cfg_.replan_every == 0) plan(t);
          if (async_) take_async(t);
        }
        const auto c = Clock::now();
        if (hold) {
          path_.clear();  // an empty path holds the arm
          backend_.command(path_, hand_cmd_);
          rep_.codes.push_back(-1);
        } else {
          command(t);
        }
        const auto d = Clock::now();
        if (recorder_) record(t, stamp);
        const auto e = Clock::now();
        const double tick_ms = ms_between(a, e);
        t_cap_.push_back(ms_between(a, b));
        t_cmd_.push_back(ms_between(c, d));
        if (recorder_) t_rec_.push_back(ms_between(d, e));
        t_tick_.push_back(tick_ms);
        if (tick_ms > rep_.period_ms) rep_.missed_deadlines++;
        rep_.steps = t + 1;
        backend_.advance();
        if (cfg_.stop_when_task_over && backend_.task_over()) {
          rep_.stop = StopReason::kTaskOver;
          break;
        }
      }
    } catch (...) {
      backend_.safe_stop();  // whatever failed, the arm stops (the inference thread is joined by ~worker)
      throw;
    }
    finish();
    return rep_;
  }

 private:
  // A stop request (signal), the watchdog, or a failed inference thread end the loop.
  bool should_stop() {
    if (g_stop.load()) {
      rep_.stop = StopReason::kSignal;
      backend_.safe_stop();
      return true;
    }
    if (dog_.fired()) {
      rep_.stop = StopReason::kWatchdog;
      return true;
    }
    if (beat_.fired()) {  // the heartbeat's thread has stopped the arm
      rep_.stop = StopReason::kHeartbeat;
      rep_.stalled_s = beat_.stalled_s();
      return true;
    }
    if (async_ && worker_->failed(&failure_)) {
      backend_.safe_stop();
      return true;
    }
    return false;
  }

  // Every tick, before anything is planned or sent: each camera's image at most its limit old at
  // the state read (a camera that stopped streaming hands its last image again, however old).
  // NaN-safe: an age that is not a number fails the comparison too.
  void check_image_ages(int t) {
    if (!backend_.image_stamps(&image_stamps_)) return;
    for (size_t c = 0; c < frames_.size() && c < image_stamps_.size(); ++c) {
      const double age = st_.stamp - image_stamps_[c];
      if (!(age <= age_limits_[c])) {
        backend_.safe_stop();
        throw Error(fmt::format("camera {}", meta_.cameras[c].name),
                    fmt::format("its newest image is {:.0f} ms old at tick {}, more than the {:.0f} ms allowed (did it "
                                "stop streaming?); the arm was stopped",
                                1000 * age, t, 1000 * age_limits_[c]));
      }
    }
  }

  // A paused tick: the ensemble forgets what was planned before the pause, and async chunks that
  // arrive meanwhile are dropped.
  void pause(int t) {
    if (!holding_) {
      holding_ = true;
      rep_.pauses++;
      ens_.reset();
    }
    rep_.paused_ticks++;
    if (async_) take_async(t);
  }
  // The first tick after a pause (the ensemble is still empty): the safety filter restarts from
  // where the arm is; the policy replans now (resume_t_ shifts the replan schedule).
  void resume(int t) {
    holding_ = false;
    resume_t_ = t;
    safety_.reset(tcp_from_array(st_.tcp));
  }

  // A replan tick: the observation's cloud; sync runs the policy here, async posts the cloud.
  void plan(int t) {
    StageTimes times;
    policy_.build_observation(frames_, meta_.cameras, &obs_, &times);
    t_cloud_.push_back(times.cloud_ms);
    n_points_.push_back(times.points);
    n_voxels_.push_back(times.voxels);
    rep_.observations++;
    if (async_) {
      worker_->post(obs_.cloud, t);
      return;
    }
    beat_.hold();  // the inference watchdog bounds this call
    dog_.begin();
    if (cfg_.before_inference) cfg_.before_inference();
    policy_.predict_chunk(obs_.cloud, t, rng_, &chunk_, &times);
    dog_.end();
    beat_.beat();
    require_finite(chunk_, t);
    ens_.add(chunk_.values.data(), t);
    t_inf_.push_back(times.inference_ms);
    delays_.push_back(0);
    rep_.replans++;
  }

  // Async: a chunk the inference thread finished enters the ensemble, its first d steps dropped.
  void take_async(int t) {
    int64_t t_obs = 0;
    StageTimes times;
    if (!worker_->take(&chunk_, &t_obs, &times)) return;
    if (holding_ || t_obs < resume_t_) return;  // observed before or during a pause: dropped
    const int64_t d = t - t_obs;  // ticks since the chunk's observation
    t_inf_.push_back(times.inference_ms);
    delays_.push_back(static_cast<double>(d));
    require_finite(chunk_, t_obs);
    if (d >= H_)
      rep_.stale_chunks++;
    else
      ens_.add(chunk_.values.data(), t_obs, static_cast<int>(d));  // its step d is this tick's
  }

  // The ensembled action -> safety filter -> the backend (an empty path holds the arm).
  void command(int t) {
    int code = -1;
    path_.clear();
    if (ens_.get(t, action_.data())) {
      TcpPose target;
      policy_.to_command(action_.data(), &target, &hand_cmd_, &code);
      safety_.filter(target, &sr_);
      rep_.clipped += sr_.clipped;
      rep_.rate_limited += sr_.rate_limited;
      for (int i = 0; i < sr_.n; ++i) path_.push_back(to_array(sr_.steps[i]));
    }
    backend_.command(path_, hand_cmd_);
    rep_.codes.push_back(code);
  }

  // The tick as an episode frame, handed to the recorder thread.
  void record(int t, double stamp) {
    episode::Frame& f = rec_frame_;
    f.t = stamp > 0 ? stamp : 1e-3 * (t + 1);
    f.tcp = st_.tcp;
    f.joints = st_.joints;
    f.hand = st_.hand;
    f.action_tcp = path_.empty() ? st_.tcp : path_.back();
    f.action_hand = hand_cmd_;
    f.clutch = holding_ ? 0 : 1;
    // How old each camera's image was at the state read, when the backend measures it (a rig).
    if (backend_.image_stamps(&image_stamps_))
      for (size_t c = 0; c < frames_.size() && c < image_stamps_.size(); ++c)
        f.image_age_ms[c] = static_cast<float>(1000.0 * (st_.stamp - image_stamps_[c]));
    if (!rec_thread_->push(f, frames_)) {
      backend_.safe_stop();
      rec_thread_->finish();
      throw Error("recording failed: " + rec_thread_->what());
    }
  }

  // After the last tick: the recorder drained, the inference thread joined, the statistics.
  void finish() {
    if (rec_thread_) {
      rep_.recorder_waits = rec_thread_->waits();
      if (!rec_thread_->finish()) {  // all queued frames written (the episode is complete)
        backend_.safe_stop();
        throw Error("recording failed: " + rec_thread_->what());
      }
    }
    if (worker_) {
      rep_.inference_in_flight_at_end = worker_->busy() ? 1 : 0;
      worker_->stop();  // joins the inference thread (after a policy call in progress)
      rep_.superseded_chunks = worker_->superseded();
      rep_.replans = worker_->computed();
      rep_.unused_at_end = worker_->untaken();
      if (worker_->failed(&failure_)) {
        backend_.safe_stop();
        throw Error("inference failed: " + failure_);
      }
    }
    if (dog_.fired()) rep_.stop = StopReason::kWatchdog;
    if (beat_.fired() && rep_.stop != StopReason::kHeartbeat) {  // fired during the last tick
      rep_.stop = StopReason::kHeartbeat;
      rep_.stalled_s = beat_.stalled_s();
    }
    rep_.capture = stats(t_cap_);
    rep_.cloud = stats(t_cloud_);
    rep_.inference = stats(t_inf_);
    rep_.command = stats(t_cmd_);
    rep_.record = stats(t_rec_);
    rep_.tick = stats(t_tick_);
    rep_.delay_ticks = stats(delays_);
    rep_.points = count_stats(std::move(n_points_));
    rep_.voxels = count_stats(std::move(n_voxels_));
    rep_.phases = backend_.phases();
  }

  hw::Backend& backend_;
  ActionSource& policy_;
  const LoopConfig& cfg_;
  episode::Writer* recorder_;
  const bool async_;
  const episode::Meta meta_;
  const int dim_, H_;
  TemporalEnsemble ens_;
  SafetyFilter safety_;
  Rng rng_;
  LoopReport rep_;
  std::vector<double> t_cap_, t_cloud_, t_inf_, t_cmd_, t_rec_, t_tick_, delays_;
  std::vector<int64_t> n_points_, n_voxels_;  // per observation
  std::vector<episode::CameraFrame> frames_;
  ObservationBuffers obs_;
  std::vector<double> action_;
  std::vector<std::array<double, 7>> path_;
  DecodedChunk chunk_;
  SafetyResult sr_;
  hw::RobotState st_;
  episode::Frame rec_frame_;  // the tick's record, copied into the recorder's ring
  std::array<double, 6> hand_cmd_{};
  std::string failure_;
  bool holding_ = false;  // paused (LoopConfig::enabled false)
  std::array<double, episode::kMaxCameras> image_stamps_{};
  std::array<double, episode::kMaxCameras> age_limits_{};  // per camera, s (Backend::image_age_limits)
  bool check_ages_ = false;
  int resume_t_ = 0;      // the tick the loop last resumed at: replans count from it
  Watchdog dog_;
  hw::Heartbeat beat_;
  std::unique_ptr<InferenceWorker> worker_;     // after dog_: it uses the watchdog
  std::unique_ptr<RecorderThread> rec_thread_;
};

}  // namespace

LoopReport run_loop(hw::Backend& backend, ActionSource& policy, const LoopConfig& cfg, episode::Writer* recorder) {
  if (cfg.replan_every < 1 || cfg.replan_every > policy.horizon())
    throw UsageError(fmt::format("replan interval must be 1..{} (the horizon)", policy.horizon()));
  Loop loop(backend, policy, cfg, recorder);
  return loop.run();
}

}  // namespace dq::deploy
