#include "sim/expert.h"

#include <algorithm>
#include <cmath>

namespace fpc::sim {

std::string to_string(ExpertPhase p) {
  static const char* names[] = {"approach", "descend", "close", "lift", "carry", "lower", "open", "retreat", "done"};
  return names[static_cast<int>(p)];
}

Expert::Expert(const TaskInstance& task, const ExpertConfig& config, std::uint64_t seed)
    : task_(task), config_(config), rng_(seed * 2654435761ull + 99) {}

bool Expert::reached(const Scene& scene, const Pose& goal, double tol) const {
  const Pose h = scene.hand();
  return std::abs(h.x - goal.x) < tol && std::abs(h.y - goal.y) < tol && std::abs(h.z - goal.z) < tol &&
         std::abs(std::remainder(h.yaw - goal.yaw, 2 * M_PI)) < 0.06;
}

Action Expert::toward(const Scene& scene, const Pose& goal, double g) {
  // Steer the commanded target (not the measured pose) toward the goal, at most max_step a step.
  const Pose t = scene.hand_target();
  Action a;
  const double d[3] = {goal.x - t.x, goal.y - t.y, goal.z - t.z};
  const double norm = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  const double scale = norm > config_.max_step ? config_.max_step / norm : 1.0;
  a[kDx] = d[0] * scale;
  a[kDy] = d[1] * scale;
  a[kDz] = d[2] * scale;
  a[kDrz] = std::clamp(std::remainder(goal.yaw - t.yaw, 2 * M_PI), -config_.max_yaw_step, config_.max_yaw_step);
  a.gripper() = g;
  clean_ = a;
  const bool transit = phase_ == ExpertPhase::kApproach || phase_ == ExpertPhase::kLift ||
                       phase_ == ExpertPhase::kCarry || phase_ == ExpertPhase::kRetreat;
  if (config_.noise > 0 && (transit || config_.noise_in_contact)) {
    a[kDx] += config_.noise * noise_(rng_);
    a[kDy] += config_.noise * noise_(rng_);
    a[kDz] += config_.noise * noise_(rng_);
    a[kDrz] += 5 * config_.noise * noise_(rng_);
  }
  return a;
}

Pose Expert::next_gripper_pose(const Scene& scene) const {
  const TaskGeometry geo = task_geometry(scene, task_);
  switch (phase_) {
    case ExpertPhase::kApproach:
    case ExpertPhase::kDescend:
    case ExpertPhase::kClose:
      return geo.grasp;
    default:
      return geo.place;
  }
}

Action Expert::act(const Scene& scene) {
  const TaskGeometry geo = task_geometry(scene, task_);
  const bool drawer = task_.family == TaskFamily::kDrawer;
  ++phase_steps_;
  auto advance = [&](ExpertPhase next) {
    phase_ = next;
    phase_steps_ = 0;
  };
  Pose above = geo.grasp;
  above.z += config_.hover;
  switch (phase_) {
    case ExpertPhase::kApproach:
      if (reached(scene, above, 0.012)) {
        advance(ExpertPhase::kDescend);
        return act(scene);
      }
      return toward(scene, above, 0.0);
    case ExpertPhase::kDescend:
      if (reached(scene, geo.grasp, 0.006)) {
        advance(ExpertPhase::kClose);
        return act(scene);
      }
      return toward(scene, geo.grasp, 0.0);
    case ExpertPhase::kClose:
      if (phase_steps_ > 4) {
        lift_from_ = scene.hand();
        advance(drawer ? ExpertPhase::kCarry : ExpertPhase::kLift);
        return act(scene);
      }
      return toward(scene, scene.hand_target(), 1.0);
    case ExpertPhase::kLift: {
      Pose up = scene.hand_target();
      up.z = config_.carry_z;
      if (reached(scene, up, 0.015) || phase_steps_ > 20) {
        advance(ExpertPhase::kCarry);
        return act(scene);
      }
      return toward(scene, up, 1.0);
    }
    case ExpertPhase::kCarry: {
      Pose over = geo.place;
      if (!drawer) over.z = std::max(config_.carry_z, geo.place.z + 0.03);
      if (reached(scene, over, drawer ? 0.008 : 0.012) || phase_steps_ > 40) {
        advance(drawer ? ExpertPhase::kOpen : ExpertPhase::kLower);
        return act(scene);
      }
      return toward(scene, over, 1.0);
    }
    case ExpertPhase::kLower:
      if (reached(scene, geo.place, 0.006) || phase_steps_ > 20) {
        advance(ExpertPhase::kOpen);
        return act(scene);
      }
      return toward(scene, geo.place, 1.0);
    case ExpertPhase::kOpen:
      if (phase_steps_ > 4) {
        advance(ExpertPhase::kRetreat);
        return act(scene);
      }
      return toward(scene, scene.hand_target(), 0.0);
    case ExpertPhase::kRetreat: {
      Pose up = scene.hand_target();
      up.z = std::max(up.z, 0.2);
      if (reached(scene, up, 0.02) || phase_steps_ > 15) {
        advance(ExpertPhase::kDone);
        return act(scene);
      }
      return toward(scene, up, 0.0);
    }
    case ExpertPhase::kDone:
      break;
  }
  return toward(scene, scene.hand_target(), 0.0);
}

}  // namespace fpc::sim
