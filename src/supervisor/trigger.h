// The supervisor trigger (paper Eq. g, Algorithm 2): a keyframe is a step where the gripper
// command changes by more than delta_g. The same rule defines the dataset's change set C.
#pragma once

#include <cmath>

#include "supervisor/prompt.h"

namespace fpc {

struct TriggerConfig {
  double delta_g = 0.5;
};

inline bool is_keyframe(double g_previous, double g, double delta_g) { return std::abs(g - g_previous) > delta_g; }

// The event a keyframe asks about: the gripper closes when g rises (1 = closed).
inline GripperEvent keyframe_event(double g_previous, double g) {
  return g > g_previous ? GripperEvent::kClose : GripperEvent::kOpen;
}

// Per-episode trigger state: g_{t-1}, initialised to 0 (open) as in Algorithm 2.
struct GripperTrigger {
  double previous = 0.0;
  // Returns whether step t (with fused gripper g) is a keyframe, then remembers g.
  bool update(double g, const TriggerConfig& config) {
    const bool keyframe = is_keyframe(previous, g, config.delta_g);
    previous = g;
    return keyframe;
  }
};

}  // namespace fpc
