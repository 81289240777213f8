// The scripted expert: privileged state in, 7-D delta actions out (project conventions), through
// the phases approach, descend, close, lift, carry, lower, open, retreat (drawer: approach,
// descend, close, pull, open, retreat). Optional Gaussian action noise. Per-episode state.
#pragma once

#include <random>
#include <string>

#include "core/action.h"
#include "sim/tasks.h"

namespace fpc::sim {

struct ExpertConfig {
  double max_step = 0.03;      // metres per control step
  double max_yaw_step = 0.25;  // radians per control step
  double noise = 0.0;          // std of Gaussian noise on the translation (m) and yaw (rad x 5)
  // Noise in every phase, or only in free-space transit (approach, lift, carry, retreat): in the
  // contact phases the expert waits for a 6 mm fit that noise of ~1 cm a step rarely allows.
  bool noise_in_contact = false;
  double hover = 0.08;  // approach height above the grasp
  double carry_z = 0.16;
};

enum class ExpertPhase { kApproach, kDescend, kClose, kLift, kCarry, kLower, kOpen, kRetreat, kDone };
std::string to_string(ExpertPhase phase);

class Expert {
 public:
  Expert(const TaskInstance& task, const ExpertConfig& config, std::uint64_t seed);
  // The action for the current state (with the configured noise); advances the phase machine.
  Action act(const Scene& scene);
  // The last action act() returned, without its noise: the label a DART-style recording keeps
  // while the noisy one executes (Laskey et al. 2017), so the data shows recoveries.
  const Action& clean_action() const { return clean_; }
  ExpertPhase phase() const { return phase_; }
  // The hand pose at which the expert will next change the gripper (the oracle's nominal pose).
  Pose next_gripper_pose(const Scene& scene) const;

 private:
  Action toward(const Scene& scene, const Pose& goal, double g);
  bool reached(const Scene& scene, const Pose& goal, double tol) const;
  TaskInstance task_;
  ExpertConfig config_;
  ExpertPhase phase_ = ExpertPhase::kApproach;
  int phase_steps_ = 0;
  Pose lift_from_{};
  Action clean_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
};

}  // namespace fpc::sim
