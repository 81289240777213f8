// What the closed loop acts in (paper Fig. 2): an environment that shows camera images and the
// end-effector pose, takes 7-D delta actions, and says when its task is done. The MuJoCo suite
// implements it (runtime/sim_env.h); a robot driver would too.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/action.h"
#include "sim/taxonomy_classes.h"

namespace fpc::runtime {

struct Frame {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // height x width x 3, top row first
};

struct Observation {
  std::vector<Frame> images;      // one per requested camera, in request order
  std::array<double, 4> pose{};   // end-effector x, y, z, yaw (base frame)
  std::array<double, 7> state{};  // the recorded state [x, y, z, roll, pitch, yaw, gripper closure]
};

// Bounds on the commanded end-effector position (metres, base frame).
struct Workspace {
  std::array<double, 3> lo{-1e9, -1e9, -1e9}, hi{1e9, 1e9, 1e9};
};

struct Outcome {
  bool grasped = false;  // the paper's Grasp success
  bool success = false;  // Task success
  // Why a failed episode failed (the failure taxonomy, from privileged state: docs/manual/eval.md),
  // once the episode has ended; none where the environment has no taxonomy (a robot).
  std::optional<sim::FailureReading> reading;
};

class Env {
 public:
  virtual ~Env() = default;
  virtual const std::string& instruction() const = 0;
  virtual int max_steps() const = 0;
  // Renders the named cameras ("image_0" third person, "image_1" wrist) and reads the pose.
  virtual void observe(const std::vector<std::string>& cameras, Observation& out) = 0;
  virtual void step(const Action& action) = 0;
  virtual Outcome outcome() const = 0;
  // The episode has ended after its last step; `stopped`: the controller ended it (fail-safe)
  // before its step limit. An environment that classifies failures does it here.
  virtual void end_episode(bool stopped) { (void)stopped; }
  virtual bool done() const { return outcome().success; }
  virtual Workspace workspace() const { return {}; }
  // The commanded position the next delta is added to (for the workspace bound).
  virtual std::array<double, 3> commanded_position() const = 0;
  // Motion disturbance at a keyframe (sim only): displaces the hand; false when none applies.
  virtual bool disturb() { return false; }
};

}  // namespace fpc::runtime
