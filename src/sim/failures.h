// `fpc sim failures`: the paper's "annotated failure dataset generated in MuJoCo". At each
// expert keyframe (a gripper change) the scene is copied; in the copy the hand is displaced by a
// random offset (for an evenly spread fraction of keyframes, redrawn until the change fails, so
// the Yes/No mix follows the fraction), the camera image is taken, and the gripper action is
// carried out in physics. The outcome labels the image: the grasp or release worked ->
// "Yes."; it failed -> "No." with the correction back toward the nominal pose. The nominal
// episode then goes on undisturbed. Records are written in the `fpc gen-data` format.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim/episode.h"
#include "supervisor/prompt.h"

namespace fpc::sim {

// How a failure record is labelled. kPhysics: the gripper change is carried out in a copy of the
// scene, Yes when it works. kPose: the paper's dataset-generator rule, the one the oracle
// supervisor follows in the loop: No with the correction whenever the hand is off the expert's
// pose by more than delta_small on some axis, Yes otherwise, whatever physics would make of it.
enum class FailureLabel { kPhysics, kPose };
inline const char* to_string(FailureLabel l) { return l == FailureLabel::kPose ? "pose" : "physics"; }

struct FailureOptions {
  std::vector<TaskFamily> families;
  int episodes = 10;  // per family
  std::uint64_t seed = 0;
  bool variant = false;
  PerturbConfig perturb{0.01, 0.1};
  double perturb_fraction = 0.5;  // of keyframes displaced (the rest show the nominal pose)
  int max_tries = 8;              // offsets drawn per displaced keyframe until one makes it fail
  std::string out;
  PromptConfig prompt;
  int jobs = 1;
  int image_size = 128;
  std::string camera = "image_0";  // or "wrist": the view the supervisor is shown
  bool corrections = true;         // false: the paper's "w/o correction" data (Yes./No. only)
  // Physics: displaced keyframes are redrawn until one fails; pose: one draw per displaced keyframe.
  FailureLabel label = FailureLabel::kPhysics;
  // Of the block tasks' grasp keyframes, the fraction that get one more record: the hand lifted,
  // moved over another block in the scene (a distractor, or stack's base block) to the pose it
  // holds over the named one, and lowered again, as the policy does when it takes the wrong
  // block. Labelled like any other record (its correction points back to the named block, a
  // Large one when the blocks are more than delta_large apart). 0: none, and the output is the
  // same as without the option.
  double wrong_block_fraction = 0;
};

nlohmann::json generate_sim_failures(const FailureOptions& options);

// The outcome test used for labelling: carries out the gripper change in `probe` and reports
// whether the grasp (close) or the release (open) succeeded.
bool gripper_change_succeeds(Scene& probe, const TaskInstance& task, bool close);

}  // namespace fpc::sim
