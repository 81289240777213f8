#include "runtime/safety.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fpc::runtime {

void SafetyConfig::validate() const {
  if (!(max_translation > 0)) throw std::invalid_argument("safety: max_translation must be > 0");
  if (!(max_rotation > 0)) throw std::invalid_argument("safety: max_rotation must be > 0");
  if (debounce_steps < 0) throw std::invalid_argument("safety: debounce_steps must be >= 0");
}

Action SafetyLayer::apply(const Action& proposed, int t, const std::array<double, 3>& commanded,
                          const Workspace& workspace) {
  bool finite = true;
  for (int d = 0; d < kActionDim; ++d) finite = finite && std::isfinite(proposed[d]);
  Action a;
  if (!finite) {  // hold: no motion, the gripper as it is
    ++events_.non_finite;
    a.gripper() = gripper_;
    return a;
  }
  a = proposed;
  bool clamped = false;
  for (int d = 0; d < kPoseDim; ++d) {
    const double limit = d < 3 ? config_.max_translation : config_.max_rotation;
    const double c = std::clamp(a[d], -limit, limit);
    clamped = clamped || c != a[d];
    a[d] = c;
  }
  events_.clamped += clamped;
  if (config_.workspace) {
    bool bounded = false;
    for (int d = 0; d < 3; ++d) {
      const double target = std::clamp(commanded[d] + a[d], workspace.lo[d], workspace.hi[d]);
      const double c = target - commanded[d];
      bounded = bounded || std::abs(c - a[d]) > 1e-12;
      a[d] = c;
    }
    events_.workspace += bounded;
  }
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
