#include "supervisor/correction.h"

#include <cmath>
#include <stdexcept>

namespace fpc {

void CorrectionConfig::validate() const {
  if (!(std::isfinite(small_step) && small_step >= 0))
    throw std::invalid_argument("correction config: small_step must be >= 0");
  if (!(std::isfinite(large_step) && large_step >= 0))
    throw std::invalid_argument("correction config: large_step must be >= 0");
}

AxisDelta correction_delta(const Answer& answer, const CorrectionConfig& config) {
  AxisDelta delta{};
  if (answer.approve) return delta;
  for (int i = 0; i < kAxes; ++i) {
    const AxisClause& c = answer.axes[i];
    if (!c.present()) continue;
    delta[i] = c.sign * (c.magnitude == Magnitude::kLarge ? config.large_step : config.small_step);
  }
  return delta;
}

Action correction_action(const Answer& answer, const CorrectionConfig& config) {
  return delta_action(correction_delta(answer, config));
}

Action delta_action(const AxisDelta& d) {
  Action a;
  a[kDx] = d[0];
  a[kDy] = d[1];
  a[kDz] = d[2];
  a[kDrz] = d[3];
  return a;
}

}  // namespace fpc
