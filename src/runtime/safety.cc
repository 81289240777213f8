#include "runtime/safety.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fpc::runtime {

void SafetyConfig::validate() const {
  if (!(max_translation > 0 && std::isfinite(max_translation)))
    throw std::invalid_argument("safety: max_translation must be a finite number > 0");
  if (!(max_rotation > 0 && std::isfinite(max_rotation)))
    throw std::invalid_argument("safety: max_rotation must be a finite number > 0");
  if (debounce_steps < 0) throw std::invalid_argument("safety: debounce_steps must be >= 0");
}

bool valid_workspace(const Workspace& w) {
  for (int d = 0; d < 3; ++d)
    if (std::isnan(w.lo[d]) || std::isnan(w.hi[d]) || !(w.lo[d] <= w.hi[d])) return false;
  return true;
}

bool finite_position(const std::array<double, 3>& p) {
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

Action SafetyLayer::apply(const Action& proposed, int t, const std::array<double, 3>& commanded,
                          const Workspace& workspace) {
  bool finite = true;
  for (int d = 0; d < kActionDim; ++d) finite = finite && std::isfinite(proposed[d]);
  Action a;
  // The workspace bound needs a position to add the delta to and a box to keep it in: without
  // either (non-finite, inverted) the step holds rather than guess.
  const bool context = !config_.workspace || (finite_position(commanded) && valid_workspace(workspace));
  if (!finite || !context) {  // hold: no motion, the gripper as it is
    ++(finite ? events_.invalid_context : events_.non_finite);
    a.gripper() = gripper_;
    return a;
  }
  a = proposed;
  bool clamped = false;
  auto clamp_step = [&] {
    for (int d = 0; d < kPoseDim; ++d) {
      const double limit = d < 3 ? config_.max_translation : config_.max_rotation;
      const double c = std::clamp(a[d], -limit, limit);
      clamped = clamped || c != a[d];
      a[d] = c;
    }
  };
  clamp_step();
  if (config_.workspace) {
    bool bounded = false;
    for (int d = 0; d < 3; ++d) {
      const double target = std::clamp(commanded[d] + a[d], workspace.lo[d], workspace.hi[d]);
      const double c = target - commanded[d];
      bounded = bounded || std::abs(c - a[d]) > 1e-12;
      a[d] = std::isfinite(c) ? c : 0.0;  // |commanded| near DBL_MAX: the sum overflowed
    }
    events_.workspace += bounded;
    // A commanded position outside the box is led back into it at most one step's limit at a
    // time: the per-step limits hold again after the bound, so nothing comes after them.
    clamp_step();
  }
  events_.clamped += clamped;
  a.gripper() = a.gripper() > 0.5 ? 1.0 : 0.0;
  if (a.gripper() != gripper_) {
    if (t - last_change_ < config_.debounce_steps) {
      ++events_.debounced;
      a.gripper() = gripper_;
    } else {
      last_change_ = t;
    }
  }
  gripper_ = a.gripper();
  return a;
}

}  // namespace fpc::runtime
