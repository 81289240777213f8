// Labelling of the failure prediction and correction dataset (paper Sec. 3.4), with 0-based
// steps and g in [0, 1] (1 = closed):
//   C = {t >= 1 : |g_t - g_{t-1}| > delta_g}                  keyframes (gripper changes)
//   R = union over c in C of {c-k .. c} within the episode     retained frames
//   c*(t) = min {c in C : c >= t}, event = close if g rises at c*, else open
//   delta(t) = a_{c*} - a_t (action) | state_{c*} - state_t (state) | sum_{j=t}^{c*-1} a_j (cumulative)
#pragma once

#include <span>
#include <string>
#include <vector>

#include "data/episode.h"
#include "supervisor/answer.h"
#include "supervisor/prompt.h"

namespace fpc {

enum class DeltaMode {
  kAction,      // the paper as written: a_{c*} - a_t
  kState,       // end-effector pose difference state_{c*} - state_t
  kCumulative,  // sum of the delta actions from t to c*-1: where the arm will have moved by c*
};
DeltaMode parse_delta_mode(const std::string& name);  // action | state | cumulative
std::string to_string(DeltaMode mode);

struct LabelConfig {
  double delta_g = 0.5;
  int window = 3;  // k
  DeltaMode delta = DeltaMode::kAction;
};

struct FrameLabel {
  int step = 0;
  int keyframe = 0;  // c*
  GripperEvent event = GripperEvent::kClose;
  AxisDelta delta{};  // dx, dy, dz, drz
};

std::vector<int> keyframes(std::span<const double> gripper, double delta_g);
// One label per retained frame, in step order. Throws DataError for state mode without states.
std::vector<FrameLabel> label_episode(const Episode& episode, const LabelConfig& config);

}  // namespace fpc
