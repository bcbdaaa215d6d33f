// dq/autograd: where the time of a training step goes, per op and per stage.
//
//   ag::Profile prof;                       // records on this thread while alive
//   { ag::ProfileStage s("forward"); ... }  // a stage's wall time (nested stages add up
//                                           // separately: "forward" holds its ops)
//   prof.markdown()                         // the tables (per stage, per op)
//
// Per op: the forward time is the wall time from the previous op's result (or the start of
// the enclosing stage) to this op's result on the recording thread — the op's kernel and
// whatever ran between the two (thin glue, almost always); the backward time is the wall time
// of the op's backward closure. Kernels that use the thread pool are timed on the calling
// thread, i.e. as wall time. Off (one thread-local pointer test per op) while no Profile lives.
// dq train --profile writes RUN/profile.md from one of these (trainers/policy_trainer.h).
#pragma once
#include <chrono>
#include <cstdint>
#include <map>
#include <string>

namespace dq::ag {

class Profile {
 public:
  Profile();
  ~Profile();
  Profile(const Profile&) = delete;
  Profile& operator=(const Profile&) = delete;
  static Profile* current();  // this thread's, or nullptr

  struct Op {
    int64_t calls = 0;
    double forward = 0, backward = 0;  // seconds
  };
  struct Stage {
    int64_t calls = 0;
    double seconds = 0;
  };
  const std::map<std::string, Op>& ops() const { return ops_; }
  const std::map<std::string, Stage>& stages() const { return stages_; }
  // Per-stage and per-op tables, most expensive first; `steps` divides the totals.
  std::string markdown(int64_t steps) const;

  // Called by the engine.
  void op_result(const char* op);
  void op_backward(const char* op, double seconds);
  void stage_done(const char* name, double seconds);
  void mark() { last_ = std::chrono::steady_clock::now(); }

 private:
  std::map<std::string, Op> ops_;
  std::map<std::string, Stage> stages_;
  std::chrono::steady_clock::time_point last_;
  Profile* previous_;
};

// A stage of the step (data, forward, backward, optimiser, ...), timed while a Profile records.
class ProfileStage {
 public:
  explicit ProfileStage(const char* name);
  ~ProfileStage();
  ProfileStage(const ProfileStage&) = delete;
  ProfileStage& operator=(const ProfileStage&) = delete;

 private:
  const char* name_;
  Profile* prof_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace dq::ag
