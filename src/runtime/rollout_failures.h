// `fpc sim failures --policy DIR`: failure data from the policy's own closed-loop rollouts (the
// paper's simulation-annotated failures, DAgger-like). The policy runs through the controller
// (fusion, keyframe trigger, safety) on its own seeds; at every keyframe it reaches, the scene is
// copied and the gripper change carried out in the copy: it worked -> "Yes."; it failed -> "No."
// with the oracle's correction. The image is the one the supervisor is shown (its camera), the
// prompt the runtime's. The rollout goes on with that label as the supervisor's answer, so later
// keyframes are the states an FPC loop with a good supervisor reaches. Records are written in
// the `fpc gen-data` format, so `fpc train supervisor` takes them beside `fpc sim failures` data.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "runtime/controller.h"
#include "sim/failures.h"
#include "sim/tasks.h"

namespace fpc::runtime {

struct RolloutFailureOptions {
  std::vector<sim::TaskFamily> families;
  int episodes = 25;            // per family
  std::uint64_t seed = 300000;  // away from training (0...), tuning (100000...) and test (200000...) seeds
  std::string policy;           // model directory or TorchScript file
  ControllerConfig controller;  // fusion, language, supervisor camera, corrections
  std::string out;
  int jobs = 1;
  int image_size = 128;
  bool variant = false;
  bool corrections = true;  // false: Yes./No. only
  // The records' labels. kPhysics: the physics outcome, the oracle's correction on a No.
  // kPose: the pose rule in x, y and z (No with the oracle's translation whenever it is over
  // delta_small on some axis); the rotation is not labelled (from the wrist camera a supervisor
  // learned its direction at chance), and keyframes with a Large correction (a wrong block, a
  // far miss) are left out. Either way the rollout is steered by the physics label.
  sim::FailureLabel label = sim::FailureLabel::kPhysics;
  // Pose labels: which keyframes with a Large correction are kept. kWrongBlock: only closes over
  // a block other than the one the instruction names (nearest in the table plane, as the eval's
  // first-close metric counts it), whose correction points to the named block.
  enum class Large { kDrop, kWrongBlock, kKeep };
  Large large = Large::kDrop;
  // Empty: the rollout is steered by the label (the loop of a perfect supervisor, DAgger's first
  // iteration). A supervisor model directory: the rollout is steered by that supervisor's
  // answers, so the keyframes are those its own FPC loop reaches, mistakes included, and the
  // label stays the physics outcome or the pose rule (DAgger's next iteration).
  std::string steer_supervisor;
};

RolloutFailureOptions::Large parse_large_corrections(const std::string& name);  // drop | wrong-block | keep
std::string to_string(RolloutFailureOptions::Large large);

// Returns stats.json's content.
nlohmann::json generate_rollout_failures(const RolloutFailureOptions& options);

}  // namespace fpc::runtime
