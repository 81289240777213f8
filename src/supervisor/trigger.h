// Supervisor triggers: the moments the supervisor is asked. The paper's (Eq. g, Algorithm 2): a
// keyframe is a step where the gripper command changes by more than delta_g; the same rule defines
// the dataset's change set C. fpc adds two opt-in triggers beside it (not the paper's, see
// docs/paper-notes.md "Triggers beyond the gripper"): `hesitation` (the hand stalls with the
// gripper unchanged, or the policy's chunks stop agreeing) and `after-grasp` (the close question
// again, k steps after a close: a No means the grasp failed). Every trigger asks one of the
// paper's two questions (close / open), so the prompt and the answer grammar stay the paper's.
//
// A trigger is configuration (its parameters) plus per-episode state (reset()), updated once a
// step by the controller (runtime/controller.h), which composes the configured ones.
#pragma once

#include <array>
#include <cmath>
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/action.h"
#include "supervisor/prompt.h"

namespace fpc {

enum class HesitationRule {
  kStill,     // the gripper unchanged for N steps while the commanded translation over them stays small
  kDisagree,  // the fusion's agreement (mean cosine similarity of the chunks) over the last N steps is low
  kEither,    // either of the two
};
HesitationRule parse_hesitation_rule(std::string_view name);  // still | disagree | either
std::string_view to_string(HesitationRule rule);

// fpc's `hesitation` trigger. Defaults are untuned (chosen before measuring; the ceiling
// measurements decide them), in the units of the controller's actions (metres in fpc's convention).
struct HesitationConfig {
  int steps = 8;         // N: the window (steps without a gripper change; the motion and agreement over it)
  double motion = 0.01;  // still: the net commanded translation over the window (|sum of dx, dy, dz|) below this
  int cooldown = 20;     // W: at most one question per W steps
  HesitationRule rule = HesitationRule::kStill;
  double agreement = 0.0;  // disagree: the window's mean agreement below this (a cosine, in [-1, 1])
};

// fpc's `after-grasp` trigger (the paper's slip case, Limitations): k steps after an executed close.
struct AfterGraspConfig {
  int steps = 5;  // k
  // fpc's closure gate (off at 0, the default): ask only when the fingers closed at least this far
  // (the measured closure, 1 = shut): fingers stopped short hold something, and are not asked.
  double min_closure = 0;
};

struct TriggerConfig {
  double delta_g = 0.5;  // the paper's trigger
  // The triggers that ask: gripper (the paper's, always, evaluated first), then hesitation and
  // after-grasp, when named, in this order.
  std::vector<std::string> names = {"gripper"};
  HesitationConfig hesitation;
  AfterGraspConfig after_grasp;
  // Throws std::invalid_argument naming the option (--triggers, --hesitation-steps, ...).
  void validate() const;
  bool uses(std::string_view name) const;
};

// "gripper,hesitation" -> {"gripper", "hesitation"} (checked by TriggerConfig::validate).
std::vector<std::string> parse_trigger_names(const std::string& list);
const std::vector<std::string>& trigger_names();  // every trigger fpc knows, gripper first

inline bool is_keyframe(double g_previous, double g, double delta_g) { return std::abs(g - g_previous) > delta_g; }

// The event a keyframe asks about: the gripper closes when g rises (1 = closed).
inline GripperEvent keyframe_event(double g_previous, double g) {
  return g > g_previous ? GripperEvent::kClose : GripperEvent::kOpen;
}

// What a trigger sees of one control step.
struct TriggerInput {
  int step = 0;
  double gripper = 0;            // g_{t-1}: the gripper command executed last (0 or 1, 1 = closed)
  Action proposed;               // this step's proposal: the fused action, its gripper binarised (a correction's
                                 // own step while settling, its gripper the executed one: a path's own gripper,
                                 // a regrasp's open or a committed change, is no proposal)
  bool proposal = false;         // there is one (the policy answered, or its last chunk has rows left)
  bool settling = false;         // the controller is carrying out a correction, or settling after one
  bool can_ask = false;          // a supervisor is there and free: not settling, no other trigger asking at this
                                 // step, no lookahead query in flight. A trigger that limits its own rate
                                 // answers only when true (the gripper trigger's keyframes count regardless)
  std::array<double, 4> pose{};  // end-effector x, y, z, yaw (base frame)
  // The gripper's measured closure (the observation's state[6]: 0 open, 1 shut); NaN when unknown.
  double closure = std::numeric_limits<double>::quiet_NaN();
  Action executed;  // the action executed at the previous step (zero at the first)
  // The fusion's agreement: the mean cosine similarity of the older chunks' predictions for this
  // step with the newest one's (Algorithm 1's sim_k, k >= 1, over the pose); NaN when it has none.
  double agreement = std::numeric_limits<double>::quiet_NaN();
};

class Trigger {
 public:
  virtual ~Trigger() = default;
  virtual std::string_view name() const = 0;
  virtual void reset() = 0;  // a new episode
  // Called at every step: whether to ask now, and which question.
  virtual std::optional<GripperEvent> update(const TriggerInput& in) = 0;
};

// The paper's trigger: a keyframe is a step whose proposed gripper differs from the executed one
// by more than delta_g; it asks about that change. In the controller, g_{t-1} is the executed
// command, so a change held by a No is asked about again at the next step.
class GripperTrigger final : public Trigger {
 public:
  GripperTrigger() = default;
  explicit GripperTrigger(double delta_g) : delta_g_(delta_g) {}
  std::string_view name() const override { return "gripper"; }
  void reset() override { previous = 0.0; }
  std::optional<GripperEvent> update(const TriggerInput& in) override;

  // Offline (a dataset's commands, fpc.Trigger): step t with gripper g is a keyframe; remembers g.
  // g_{t-1} starts at 0 (open), as in Algorithm 2.
  bool update(double g, const TriggerConfig& config) {
    const bool keyframe = is_keyframe(previous, g, config.delta_g);
    previous = g;
    return keyframe;
  }
  double previous = 0.0;

 private:
  double delta_g_ = 0.5;
};

// fpc's: the policy hesitates (HesitationRule) at a step that proposes no gripper change; asks the
// pending change's question (close when open, open when closed); at most once per cooldown steps.
class HesitationTrigger final : public Trigger {
 public:
  explicit HesitationTrigger(const HesitationConfig& config) : c_(config) {}
  std::string_view name() const override { return "hesitation"; }
  void reset() override;
  std::optional<GripperEvent> update(const TriggerInput& in) override;

 private:
  bool still() const;
  bool disagreeing() const;

  HesitationConfig c_;
  struct Past {
    double gripper;
    std::array<double, 3> translation;
    double agreement;
  };
  std::deque<Past> window_;  // the last N steps, newest last
  int last_asked_ = -1;
};

// fpc's: k steps after an executed close (the executed gripper rising), while it stays closed,
// asks the close question again ("should the gripper be closed here?": a No says the grasp
// failed). Once per close; when it cannot ask at the k-th step, at the first step after it can.
class AfterGraspTrigger final : public Trigger {
 public:
  explicit AfterGraspTrigger(const AfterGraspConfig& config) : c_(config) {}
  std::string_view name() const override { return "after-grasp"; }
  void reset() override;
  std::optional<GripperEvent> update(const TriggerInput& in) override;

 private:
  AfterGraspConfig c_;
  double previous_ = 0.0;  // the executed gripper at the previous update
  int due_ = -1;           // the step to ask at (-1: none pending)
};

// The configured triggers, gripper first (config.validate() first).
std::vector<std::unique_ptr<Trigger>> make_triggers(const TriggerConfig& config);

}  // namespace fpc
