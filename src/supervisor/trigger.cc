#include "supervisor/trigger.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace fpc {

HesitationRule parse_hesitation_rule(std::string_view name) {
  if (name == "still") return HesitationRule::kStill;
  if (name == "disagree") return HesitationRule::kDisagree;
  if (name == "either") return HesitationRule::kEither;
  throw std::invalid_argument("--hesitation-rule '" + std::string(name) + "': expected still, disagree or either");
}

std::string_view to_string(HesitationRule rule) {
  switch (rule) {
    case HesitationRule::kStill:
      return "still";
    case HesitationRule::kDisagree:
      return "disagree";
    case HesitationRule::kEither:
      break;
  }
  return "either";
}

const std::vector<std::string>& trigger_names() {
  static const std::vector<std::string> names = {"gripper", "hesitation", "after-grasp"};
  return names;
}

std::vector<std::string> parse_trigger_names(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream ss(list);
  for (std::string name; std::getline(ss, name, ',');) out.push_back(name);
  if (!list.empty() && list.back() == ',') out.emplace_back();  // "gripper," names an empty trigger
  return out;
}

bool TriggerConfig::uses(std::string_view name) const {
  return std::find(names.begin(), names.end(), name) != names.end();
}

void TriggerConfig::validate() const {
  std::string list;
  for (const std::string& n : names) list += (list.empty() ? "" : ",") + n;
  const std::string where = "--triggers '" + list + "' (triggers=)";
  for (std::size_t i = 0; i < names.size(); ++i) {
    const std::string& n = names[i];
    if (std::find(trigger_names().begin(), trigger_names().end(), n) == trigger_names().end())
      throw std::invalid_argument(where + ": unknown trigger '" + n + "' (expected gripper, hesitation, after-grasp)");
    if (std::find(names.begin(), names.begin() + static_cast<std::ptrdiff_t>(i), n) !=
        names.begin() + static_cast<std::ptrdiff_t>(i))
      throw std::invalid_argument(where + ": '" + n + "' named twice");
  }
  if (!uses("gripper"))
    throw std::invalid_argument(where + ": must name gripper, the paper's trigger (the others are added to it)");
  const HesitationConfig& h = hesitation;
  if (h.steps < 1)
    throw std::invalid_argument("--hesitation-steps (hesitation_steps=) must be >= 1, got " + std::to_string(h.steps));
  if (!(std::isfinite(h.motion) && h.motion >= 0))
    throw std::invalid_argument("--hesitation-motion (hesitation_motion=) must be a finite number >= 0");
  if (h.cooldown < 1)
    throw std::invalid_argument("--hesitation-cooldown (hesitation_cooldown=) must be >= 1, got " +
                                std::to_string(h.cooldown));
  if (!(h.agreement >= -1 && h.agreement <= 1))
    throw std::invalid_argument("--hesitation-agreement (hesitation_agreement=) must lie in [-1, 1] (a cosine)");
  if (after_grasp.steps < 1)
    throw std::invalid_argument("--after-grasp-steps (after_grasp_steps=) must be >= 1, got " +
                                std::to_string(after_grasp.steps));
  if (!(after_grasp.min_closure >= 0 && after_grasp.min_closure <= 1))
    throw std::invalid_argument("--after-grasp-closure (after_grasp_closure=) must be in [0, 1], got " +
                                std::to_string(after_grasp.min_closure));
}

std::optional<GripperEvent> GripperTrigger::update(const TriggerInput& in) {
  const double g = in.proposed.gripper();
  if (!in.proposal || !std::isfinite(g) || !is_keyframe(in.gripper, g, delta_g_)) return std::nullopt;
  return keyframe_event(in.gripper, g);
}

void HesitationTrigger::reset() {
  window_.clear();
  last_asked_ = -1;
}

bool HesitationTrigger::still() const {
  std::array<double, 3> sum{};
  for (const Past& p : window_) {
    if (p.gripper != window_.back().gripper) return false;  // the gripper changed inside the window
    for (std::size_t i = 0; i < 3; ++i) sum[i] += p.translation[i];
  }
  // Net, not path length: a hand that goes back and forth hesitates too.
  return std::sqrt(sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]) < c_.motion;
}

bool HesitationTrigger::disagreeing() const {
  double sum = 0;
  for (const Past& p : window_) {
    if (!std::isfinite(p.agreement)) return false;  // a step without two predictions to compare
    sum += p.agreement;
  }
  return sum / static_cast<double>(window_.size()) < c_.agreement;
}

std::optional<GripperEvent> HesitationTrigger::update(const TriggerInput& in) {
  // The window: the N steps before this one as executed (the gripper, the commanded translation),
  // and the agreement of the N proposals up to this one.
  if (in.step > 0) {
    window_.push_back({in.gripper, {in.executed[kDx], in.executed[kDy], in.executed[kDz]}, in.agreement});
    if (static_cast<int>(window_.size()) > c_.steps) window_.pop_front();
  }
  if (!in.can_ask || !in.proposal || static_cast<int>(window_.size()) < c_.steps) return std::nullopt;
  if (in.proposed.gripper() != in.gripper) return std::nullopt;  // a gripper change: the paper's trigger asks
  if (last_asked_ >= 0 && in.step - last_asked_ < c_.cooldown) return std::nullopt;
  const bool hesitating = c_.rule == HesitationRule::kStill      ? still()
                          : c_.rule == HesitationRule::kDisagree ? disagreeing()
                                                                 : still() || disagreeing();
  if (!hesitating) return std::nullopt;
  last_asked_ = in.step;
  return in.gripper > 0.5 ? GripperEvent::kOpen : GripperEvent::kClose;
}

void AfterGraspTrigger::reset() {
  previous_ = 0.0;
  due_ = -1;
}

std::optional<GripperEvent> AfterGraspTrigger::update(const TriggerInput& in) {
  const bool closed = in.gripper > 0.5;
  if (closed && !(previous_ > 0.5)) due_ = in.step - 1 + c_.steps;  // the close executed at the previous step
  if (!closed) due_ = -1;                                           // reopened: nothing left to check
  previous_ = in.gripper;
  if (due_ < 0 || in.step < due_ || !in.can_ask || !in.proposal) return std::nullopt;
  if (in.proposed.gripper() != in.gripper) return std::nullopt;  // an open: the paper's trigger asks
  due_ = -1;
  // The closure gate: fingers that stopped short of it hold something (an unknown closure asks).
  if (c_.min_closure > 0 && std::isfinite(in.closure) && in.closure < c_.min_closure) return std::nullopt;
  return GripperEvent::kClose;
}

std::vector<std::unique_ptr<Trigger>> make_triggers(const TriggerConfig& config) {
  std::vector<std::unique_ptr<Trigger>> out;
  out.push_back(std::make_unique<GripperTrigger>(config.delta_g));
  if (config.uses("hesitation")) out.push_back(std::make_unique<HesitationTrigger>(config.hesitation));
  if (config.uses("after-grasp")) out.push_back(std::make_unique<AfterGraspTrigger>(config.after_grasp));
  return out;
}

}  // namespace fpc
