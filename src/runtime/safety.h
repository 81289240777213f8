// Safety limits, applied last to every executed action (issue: the closed loop): non-finite
// actions are rejected (the step holds position and keeps the gripper), the commanded position
// stays inside the workspace, per-step translation and rotation are clamped after that, and the
// gripper may not change again within `debounce_steps` of its last change.
//
// The guarantee, whatever the policy, the supervisor or a client sends: every action is finite,
// |dx|, |dy|, |dz| <= max_translation, |drx|, |dry|, |drz| <= max_rotation, and g is 0 or 1. A
// commanded position that is not finite, or a workspace that is NaN or inverted (lo > hi), holds
// the step (counted as invalid_context); a commanded position outside the workspace is led back
// into it at most max_translation per axis and step (tests/runtime_test.cc: Safety.*).
#pragma once

#include <array>

#include "core/action.h"
#include "runtime/env.h"

namespace fpc::runtime {

struct SafetyConfig {
  double max_translation = 0.1;  // metres per step, per axis
  double max_rotation = 0.5;     // radians per step, per axis
  bool workspace = true;         // keep the commanded position inside Env::workspace()
  int debounce_steps = 2;        // steps a gripper change must stand before the next one
  void validate() const;
};

struct SafetyEvents {
  int non_finite = 0;       // actions rejected (held)
  int clamped = 0;          // steps with a translation or rotation clamp
  int workspace = 0;        // steps stopped at the workspace bound
  int debounced = 0;        // gripper changes suppressed
  int invalid_context = 0;  // steps held: the commanded position not finite, or the workspace NaN or inverted
};

// A workspace fpc can bound with: no NaN, lo <= hi on every axis (infinite bounds are allowed).
bool valid_workspace(const Workspace& workspace);
bool finite_position(const std::array<double, 3>& position);

class SafetyLayer {
 public:
  explicit SafetyLayer(const SafetyConfig& config) : config_(config) {}
  // The action to execute at step t given the proposed one, the commanded position and the
  // workspace. Remembers the executed gripper.
  Action apply(const Action& proposed, int t, const std::array<double, 3>& commanded, const Workspace& workspace);
  double gripper() const { return gripper_; }  // the last executed gripper command
  const SafetyEvents& events() const { return events_; }

 private:
  SafetyConfig config_;
  SafetyEvents events_;
  double gripper_ = 0.0;
  int last_change_ = -1000000;
};

}  // namespace fpc::runtime
