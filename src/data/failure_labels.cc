#include "data/failure_labels.h"

#include <algorithm>
#include <stdexcept>

#include "core/error.h"
#include "core/geometry.h"
#include "supervisor/trigger.h"

namespace fpc {

DeltaMode parse_delta_mode(const std::string& name) {
  if (name == "action") return DeltaMode::kAction;
  if (name == "state") return DeltaMode::kState;
  if (name == "cumulative") return DeltaMode::kCumulative;
  throw std::invalid_argument("unknown delta mode '" + name + "' (expected action, state or cumulative)");
}

std::string to_string(DeltaMode mode) {
  switch (mode) {
    case DeltaMode::kAction:
      return "action";
    case DeltaMode::kState:
      return "state";
    case DeltaMode::kCumulative:
      return "cumulative";
  }
  return "?";
}

std::vector<int> keyframes(std::span<const double> g, double delta_g) {
  std::vector<int> c;
  for (std::size_t t = 1; t < g.size(); ++t)
    if (is_keyframe(g[t - 1], g[t], delta_g)) c.push_back(static_cast<int>(t));
  return c;
}

std::vector<FrameLabel> label_episode(const Episode& ep, const LabelConfig& config) {
  const int steps = ep.steps();
  std::vector<double> g(steps);
  for (int t = 0; t < steps; ++t) g[t] = ep.actions[t].gripper();
  const std::vector<int> changes = keyframes(g, config.delta_g);
  if (config.delta == DeltaMode::kState && !changes.empty() && static_cast<int>(ep.states.size()) != steps)
    throw DataError("episode " + std::to_string(ep.index) + " ('" + ep.file + "' record " + std::to_string(ep.record) +
                    "): --delta state needs the end-effector pose, which this dataset does not have");

  std::vector<char> retained(steps, 0);
  for (int c : changes)
    for (int t = std::max(0, c - config.window); t <= c; ++t) retained[t] = 1;

  std::vector<FrameLabel> labels;
  std::size_t next = 0;  // index into changes of c*(t)
  for (int t = 0; t < steps; ++t) {
    if (!retained[t]) continue;
    while (changes[next] < t) ++next;  // a retained t always has some c >= t
    const int c = changes[next];
    FrameLabel label;
    label.step = t;
    label.keyframe = c;
    label.event = keyframe_event(g[c - 1], g[c]);
    switch (config.delta) {
      case DeltaMode::kAction: {
        const Action& a = ep.actions[c];
        const Action& b = ep.actions[t];
        label.delta = {a[kDx] - b[kDx], a[kDy] - b[kDy], a[kDz] - b[kDz], a[kDrz] - b[kDrz]};
        break;
      }
      case DeltaMode::kState: {
        const EePose& a = ep.states[c];
        const EePose& b = ep.states[t];
        label.delta = {a.x - b.x, a.y - b.y, a.z - b.z, wrap_angle(a.yaw - b.yaw)};
        break;
      }
      case DeltaMode::kCumulative: {
        AxisDelta d{};
        for (int j = t; j < c; ++j) {
          d[0] += ep.actions[j][kDx];
          d[1] += ep.actions[j][kDy];
          d[2] += ep.actions[j][kDz];
          d[3] += ep.actions[j][kDrz];
        }
        label.delta = d;
        break;
      }
    }
    labels.push_back(label);
  }
  return labels;
}

}  // namespace fpc
