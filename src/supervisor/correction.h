// From a parsed answer to an action change (paper Sec. 3.5, Algorithm 2): each clause's
// magnitude maps to a step size, and a' = a_hat + [dx, dy, dz, 0, 0, drz, 0].
#pragma once

#include "core/action.h"
#include "supervisor/answer.h"

namespace fpc {

struct CorrectionConfig {
  double small_step = 0.01;  // metres / radians for "Small" (default delta_small)
  double large_step = 0.1;   // for "Large" (default delta_large)
  void validate() const;
};

// [dx, dy, dz, drz] of the answer's clauses (zeros for an approval or a bare "No.").
AxisDelta correction_delta(const Answer& answer, const CorrectionConfig& config);
// The 7-D change [dx, dy, dz, 0, 0, drz, 0] of a delta [dx, dy, dz, drz].
Action delta_action(const AxisDelta& delta);
// The 7-D change of the answer's clauses.
Action correction_action(const Answer& answer, const CorrectionConfig& config);
// a' = a_hat + correction (Algorithm 2, line 10).
inline Action apply_correction(const Action& fused, const Answer& answer, const CorrectionConfig& config) {
  return fused + correction_action(answer, config);
}

}  // namespace fpc
