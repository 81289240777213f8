// One simulated episode driven by the scripted expert, observed and recorded step by step:
// the observation (camera images, state) before each action, the action, and the metrics.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "sim/expert.h"
#include "sim/perturbation.h"
#include "sim/renderer.h"
#include "sim/tasks.h"

namespace fpc::sim {

struct EpisodeConfig {
  TaskFamily family = TaskFamily::kPickPlace;
  std::uint64_t seed = 0;
  bool variant = false;
  ExpertConfig expert;
  PerturbConfig perturb{0, 0};  // disturbances at the step before each gripper change
  bool wrist_camera = true;
  bool keep_frames = false;  // keep the raw image_0 frames (video, contact sheets)
  int jpeg_quality = 90;
  int hold_steps = 1;  // steps recorded after the expert is done
};

struct StepRecord {
  std::string image_0, image_1;  // JPEG
  std::array<double, 7> state{};
  Action action;
  float reward = 0;
  bool is_first = false, is_last = false, is_terminal = false;
};

struct EpisodeResult {
  TaskInstance task;
  TaskMetrics metrics;
  std::vector<StepRecord> steps;
  std::vector<Image> frames;  // image_0, when keep_frames
  int perturbations = 0;
};

// Runs one expert episode. With a renderer, steps carry JPEG images; without, only state.
EpisodeResult run_expert_episode(const EpisodeConfig& config, Scene& scene, Renderer* renderer);

}  // namespace fpc::sim
