// One simulated episode driven by the scripted expert, observed and recorded step by step:
// the observation (camera images, state) before each action, the action, and the metrics.
#pragma once

#include <cstdint>
#include <memory>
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
  // With expert noise: record the clean action (DART: the noisy one executes, the label is what
  // the expert would have done) or the executed noisy one.
  bool label_clean = true;
};

struct StepRecord {
  std::string image_0, image_1;  // JPEG
  std::array<double, 7> state{};
  // Privileged simulator state, never an observation: where the named target is grasped and
  // where it is placed (task_geometry's grasp and place positions, base frame; the drawer: its
  // handle and the handle pulled out). Recorded for the policy's target head.
  std::array<double, 6> task_geometry{};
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

// The episodes of a suite run, family-major: seeds seed .. seed+episodes-1 for each family.
struct EpisodeJob {
  TaskFamily family;
  std::uint64_t seed;
};
std::vector<EpisodeJob> episode_jobs(const std::vector<TaskFamily>& families, int episodes, std::uint64_t seed);

// What each worker thread of a suite run owns: a scene and a renderer (one OSMesa context).
struct SimWorker {
  Scene scene;
  Renderer renderer;
};
std::unique_ptr<SimWorker> make_sim_worker(int image_size);

// Runs one expert episode. With a renderer, steps carry JPEG images; without, only state.
EpisodeResult run_expert_episode(const EpisodeConfig& config, Scene& scene, Renderer* renderer);

}  // namespace fpc::sim
