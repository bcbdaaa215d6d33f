// dq/sim: the scripted operator — a stand-in for a person at the teleop rig. It watches
// the scene (the simulator's object poses, as a person's eyes would), and drives the robot
// only through TeleopInput: a controller pose with the clutch button, and six glove
// channels. Its demonstrations vary like a person's: approach offsets and angles, speed
// and pauses, and above all hand closure; fingers move smoothly and continuously between
// grasp shapes (pinch, power grasp, hook, index press), so hand states form continuous
// clusters the way glove data does.
#pragma once
#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "sim/cell.h"
#include "sim/task.h"
#include "sim/teleop.h"

namespace dq::sim {

// Glove-space hand shapes (0 open .. 1 bent, ROHand order).
using HandShape = std::array<double, kHandDof>;
namespace shapes {
HandShape open(double thumb_rot);
HandShape power();
HandShape pinch();
HandShape hook();
HandShape index_press();
HandShape blend(const HandShape& a, const HandShape& b, double w);
}  // namespace shapes

// The discrete gestures of a keyboard-style hand interface (as HATO and TypeTele define them
// at collection time): open (thumb mid-rotation), power, pinch, hook, index_press.
struct Gesture {
  const char* name;
  HandShape shape;
};
const std::vector<Gesture>& gestures();
// The gesture nearest (Euclidean, glove space) to a shape.
int nearest_gesture(const HandShape& shape);

class ScriptedOperator {
 public:
  virtual ~ScriptedOperator() = default;
  // Called once per control tick with the current state; returns the teleop input.
  virtual TeleopInput act(const Cell& cell, const TeleopMapper& mapper) = 0;
  // The plan is exhausted (the operator thinks it is done).
  virtual bool finished() const = 0;
  // What the operator did differently in this demo (for the episode's metadata).
  virtual nlohmann::json style() const = 0;
};

// How the operator's hand reaches the glove. kScripted: smooth shapes, little sensor noise —
// a clean hand. kHuman: what a person's glove stream looks like — each finger follows its
// shape with its own lag, the channels carry stronger correlated noise and occasional
// glitches (a finger's reading jumps for a few ticks), grasps come in distinct styles
// (pinch or power, not a continuum), and the grip shifts once while the object is carried
// (a regrasp: the fingers not holding move). The arm's motion is the same kind in both.
// kGesture: the hand through K discrete gestures chosen at collection time (gestures()): when
// a segment asks for a hand shape the operator presses the key of the nearest gesture, and
// the glove channels jump to it exactly — the collection-time quantization the paper's Q4
// compares with quantizing free glove data afterwards. The arm is the scripted operator's.
enum class HandStyle { kScripted, kHuman, kGesture };
// "scripted" | "human" | "gesture"; throws UsageError on anything else.
HandStyle parse_hand_style(const std::string& name);
const char* hand_style_name(HandStyle s);

// The scripted operator for a task (seeded: the same seed gives the same demo).
std::unique_ptr<ScriptedOperator> make_scripted_operator(const Task& task, const Cell& cell, Rng rng,
                                                         HandStyle style = HandStyle::kScripted);

}  // namespace dq::sim
