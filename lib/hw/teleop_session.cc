// The teleoperated recording loop (teleop_session.h).
#include "hw/teleop_session.h"

#include <algorithm>
#include <chrono>
#include <ctime>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/episode.h"

namespace dq::hw {

namespace {

std::string one_line(const std::exception& e) {
  if (const auto* d = dynamic_cast<const Error*>(&e); d && !d->where().empty()) return d->where() + ": " + d->what();
  return e.what();
}

Eigen::Matrix3d rotation_of(const std::array<double, 7>& tcp) {
  return Eigen::Quaterniond(tcp[3], tcp[4], tcp[5], tcp[6]).normalized().toRotationMatrix();
}

class Session {
 public:
  Session(Backend& b, ArmInput& arm, const HandInput& hand, const TeleopOptions& o)
      : b_(b), arm_(arm), hand_(hand), o_(o), meta_(b.describe()), beat_(b, o.heartbeat_s) {
    if (o.task.empty()) throw Error("dq collect", "a teleoperated recording needs a task name");
    meta_.task = o.task;
    meta_.operator_name = o.operator_name;
    for (auto it = o.extra.begin(); o.extra.is_object() && it != o.extra.end(); ++it) meta_.extra[it.key()] = it.value();
    meta_.extra["teleop"] = arm.describe();
    fs::make_dirs(o.out);
  }

  TeleopReport run() {
    const double dt = 1.0 / meta_.control_rate_hz;
    const double start = xr_clock_s();
    double last_status = start;
    b_.read_state(state_);
    arm_.start(Eigen::Vector3d(state_.tcp[0], state_.tcp[1], state_.tcp[2]), rotation_of(state_.tcp));
    hand_q_ = state_.hand;
    try {
      // Images matched to states by time where the backend stamps them (the real one): each
      // recorded state waits one tick for the images nearest it. Otherwise (sim) the images are
      // the ones captured just before the state read.
      matched_ = b_.capture_nearest(state_.stamp, images_);
      b_.images_received(&seen_received_);
      for (;;) {
        const auto tick0 = std::chrono::steady_clock::now();
        if (beat_.fired())  // the heartbeat's thread has stopped the arm
          throw Error("control loop", fmt::format("no control tick for {:.1f} s (more than the {:.1f} s allowed: a "
                                                  "stalled disk under the recorder, or a device call that blocked); "
                                                  "the arm was stopped",
                                                  beat_.stalled_s(), beat_.limit_s()));
        beat_.beat();
        if (o_.stop_requested && o_.stop_requested()) {
          stop_on_request();
          break;
        }
        const double now = xr_clock_s();
        // Inputs: the arm's, its buttons' edges, the keys, the hand.
        arm_.tick(now, dt);
        TeleopKey key = o_.keys ? o_.keys() : TeleopKey::kNone;
        const uint32_t held = arm_.buttons();
        auto is_held = [held](int b) { return b >= 0 && b < 32 && (held >> b & 1u); };
        const bool a = is_held(arm_.start_button()), bb = is_held(arm_.failure_button());
        if (key == TeleopKey::kNone && a && !a_was_) key = writer_ ? TeleopKey::kSuccess : TeleopKey::kStart;
        if (key == TeleopKey::kNone && bb && !b_was_ && writer_) key = TeleopKey::kFailure;
        a_was_ = a, b_was_ = bb;
        std::array<double, episode::kHandDof> q{};
        if (hand_ && hand_(arm_.xr_frame(), &q)) hand_q_ = q;
        // The last tick's state, now that the images around it have arrived: recorded with the
        // images nearest it.
        if (matched_) {
          b_.capture_nearest(state_.stamp, images_);
          check_image_ages(state_.stamp);
          if (pending_) write_pending();
        }
        // Episode control.
        if (key == TeleopKey::kQuit) {
          if (writer_) end("aborted", "the session was quit while recording");
          rep_.stop = "quit";
          break;
        }
        if (key == TeleopKey::kStart && !writer_) begin(now);
        if (writer_ && key == TeleopKey::kSuccess) end("success", "");
        if (writer_ && key == TeleopKey::kFailure) end("failure", "");
        if (writer_ && key == TeleopKey::kDiscard) end("aborted", "discarded by the operator");
        if (writer_ && now - ep_start_ > o_.max_episode_s)
          end("failure", fmt::format("ended after the episode time limit ({:.0f} s)", o_.max_episode_s));
        if (o_.episodes > 0 && rep_.recorded >= o_.episodes) {
          rep_.stop = "episodes";
          break;
        }
        if (o_.max_session_s > 0 && now - start > o_.max_session_s) {
          if (writer_) end("aborted", "the session time limit was reached while recording");
          rep_.stop = "time limit";
          break;
        }
        // The robot: observe, command, record, wait for the period.
        if (!matched_) b_.capture(images_, nullptr);
        b_.read_state(state_);
        const bool counted = b_.images_received(&received_);
        if (counted)  // each camera's new images since the last tick
          for (size_t i = 0; i < images_.size() && i < received_.size(); ++i) {
            new_images_[i] += received_[i] - seen_received_[i];
            ep_new_images_[i] += received_[i] - seen_received_[i];
            seen_received_[i] = received_[i];
          }
        const Eigen::Vector3d& p = arm_.target_position();
        const Eigen::Quaterniond qt(arm_.target_rotation());
        const std::array<double, 7> target{p.x(), p.y(), p.z(), qt.w(), qt.x(), qt.y(), qt.z()};
        b_.command({target}, hand_q_);
        if (writer_) {
          episode::Frame& f = frame_;
          f.t = now - ep_start_;
          f.tcp = state_.tcp;
          f.joints = state_.joints;
          f.hand = state_.hand;
          f.action_tcp = target;
          f.action_hand = hand_q_;
          f.clutch = arm_.following() ? 1 : 0;
          f.buttons = held;
          pending_ = true;
          pending_stamp_ = state_.stamp;
          if (!matched_) write_pending();
        }
        ++rep_.ticks;
        if (std::chrono::duration<double>(std::chrono::steady_clock::now() - tick0).count() > dt) ++rep_.missed_deadlines;
        if (now - last_status >= 1.0) {
          std::string cams;  // each camera's new images per second since the last status
          for (size_t i = 0; counted && i < images_.size() && i < new_images_.size(); ++i) {
            cams += fmt::format("{}{:.0f}", cams.empty() ? "" : "/", new_images_[i] / (now - last_status));
            new_images_[i] = 0;
          }
          last_status = now;
          if (o_.status)
            o_.status(fmt::format("{} | {} | {} recorded ({} ok) | {} | cameras {} Hz | {} missed deadlines",
                                  writer_ ? fmt::format("recording {} frame {}", name_, frames_)
                                          : fmt::format("idle ({} / s: start)", arm_.start_hint()),
                                  arm_.state(), rep_.recorded, rep_.succeeded, arm_.status(), cams.empty() ? "-" : cams,
                                  rep_.missed_deadlines));
        }
        b_.advance();
      }
    } catch (const std::exception& e) {
      b_.safe_stop();
      rep_.error = one_line(e);
      rep_.stop = rep_.error;
      if (writer_) {
        try {
          if (pending_ && matched_) {  // the last state, with the images there are (if the cameras still answer)
            b_.capture_nearest(pending_stamp_, images_);
            write_pending();
          }
        } catch (const std::exception&) {
          pending_ = false;  // lost: the one frame being written
        }
        try {
          end("aborted", "stopped by a fault: " + rep_.error);
        } catch (const std::exception&) {
          writer_.reset();  // the frames so far are on disk; the episode stays un-annotated
        }
      }
    }
    try {
      episode::Dataset::write_index(o_.out);
    } catch (const std::exception&) {
    }
    return rep_;
  }

 private:
  // Appends the frame being recorded (frame_, its state read at pending_stamp_) with images_, and each
  // camera's image age at that state (state stamp - image stamp: negative for an image taken after
  // the state read) where the backend stamps its images.
  void write_pending() {
    if (b_.image_stamps(&image_stamps_))
      for (size_t i = 0; i < images_.size() && i < image_stamps_.size(); ++i) {
        frame_.image_age_ms[i] = static_cast<float>(1000.0 * (pending_stamp_ - image_stamps_[i]));
        ages_ms_.push_back(frame_.image_age_ms[i]);
      }
    pending_ = false;
    writer_->append(frame_, images_);
    ++frames_;
  }
  // The images matched to the state read at `stamp`: each at most its camera's limit away from it
  // (Backend::image_age_limits) — a camera that stopped streaming hands its last image however
  // old. Throws dq::Error("camera <name>", ...): the session stops the arm.
  void check_image_ages(double stamp) {
    if (!b_.image_age_limits(&age_limits_) || !b_.image_stamps(&image_stamps_)) return;
    for (size_t i = 0; i < images_.size() && i < image_stamps_.size() && i < meta_.cameras.size(); ++i) {
      const double age = stamp - image_stamps_[i];
      if (!(age <= age_limits_[i]))
        throw Error(fmt::format("camera {}", meta_.cameras[i].name),
                    fmt::format("its image nearest the state is {:.0f} ms old, more than the {:.0f} ms allowed (did it "
                                "stop streaming?)",
                                1000 * age, 1000 * age_limits_[i]));
    }
  }
  // A stop request (signal): the arm stopped first, then the frame waiting for its images written
  // with those the cameras give, and the episode closed as aborted.
  void stop_on_request() {
    b_.safe_stop();
    rep_.stop = "stop requested (signal)";
    if (!writer_) return;
    try {
      if (pending_ && matched_) {
        b_.capture_nearest(pending_stamp_, images_);
        write_pending();
      }
    } catch (const std::exception&) {
      pending_ = false;  // lost: the one frame being written
    }
    end("aborted", "the session was stopped by a signal (SIGINT / SIGTERM) while recording; the arm was stopped");
  }
  void begin(double now) {
    name_ = episode::Dataset::next_episode_name(o_.out);
    episode::Meta m = meta_;
    m.start_time_unix = static_cast<double>(std::time(nullptr));
    writer_ = std::make_unique<episode::Writer>(std::filesystem::path(o_.out) / name_, m);
    ep_start_ = now;
    frames_ = 0;
    ep_new_images_.fill(0);
  }
  void end(const std::string& outcome, const std::string& notes) {
    episode::Annotations a;
    a.outcome = outcome;
    a.notes = notes;
    a.extra["frames"] = frames_;
    if (!ages_ms_.empty()) {  // how old the cameras' images were when the state was read (every camera)
      std::sort(ages_ms_.begin(), ages_ms_.end());
      a.extra["camera_to_state_ms"] = {{"median", ages_ms_[ages_ms_.size() / 2]}, {"max", ages_ms_.back()},
                                       {"min", ages_ms_.front()}};
    }
    ages_ms_.clear();
    // Each camera's rate during the episode: new images per second (a camera that drops frames,
    // or streams slower than the loop, shows here).
    const double span = xr_clock_s() - ep_start_;
    if (frames_ > 0 && span > 0 && !images_.empty()) {
      nlohmann::json hz = nlohmann::json::array();
      for (size_t i = 0; i < images_.size() && i < ep_new_images_.size(); ++i) hz.push_back(ep_new_images_[i] / span);
      a.extra["camera_hz"] = hz;
    }
    auto w = std::move(writer_);
    w->close(a);
    rep_.episodes.push_back(name_);
    ++rep_.recorded;
    rep_.succeeded += outcome == "success";
    rep_.failed += outcome == "failure";
    rep_.aborted += outcome == "aborted";
  }

  Backend& b_;
  ArmInput& arm_;
  const HandInput& hand_;
  const TeleopOptions& o_;
  episode::Meta meta_;
  RobotState state_;
  std::vector<episode::CameraFrame> images_;
  std::array<double, episode::kHandDof> hand_q_{};
  std::unique_ptr<episode::Writer> writer_;
  std::string name_;
  double ep_start_ = 0;
  int64_t frames_ = 0;
  bool matched_ = false;  // the backend's images are stamped: each state is recorded with the nearest
  episode::Frame frame_;  // the frame being recorded
  bool pending_ = false;  // frame_ is waiting for its images
  double pending_stamp_ = 0;
  std::array<double, episode::kMaxCameras> image_stamps_{}, age_limits_{};
  std::array<int64_t, episode::kMaxCameras> received_{}, seen_received_{}, new_images_{}, ep_new_images_{};
  std::vector<double> ages_ms_;
  bool a_was_ = false, b_was_ = false;
  TeleopReport rep_;
  Heartbeat beat_;  // last: its thread may stop the arm while the members above are in use
};

}  // namespace

TeleopReport run_teleop_session(Backend& backend, ArmInput& arm, const HandInput& hand, const TeleopOptions& opt) {
  return Session(backend, arm, hand, opt).run();
}

}  // namespace dq::hw
