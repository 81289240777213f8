// `fpc sim record`: expert episodes of the task suite written as an RLDS dataset in the layout of
// the bundled Bridge shard (and read back by fpc gen-data and any RLDS reader), with success
// flags in the episode metadata; or (format lerobot) as a LeRobot v3.0 dataset that lerobot's
// LeRobotDataset and openpi train on; optionally an MP4 per episode and a contact sheet.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim/episode.h"

namespace fpc::sim {

struct RecordOptions {
  std::vector<TaskFamily> families;
  int episodes = 10;  // per family
  std::uint64_t seed = 0;
  bool variant = false;
  double noise = 0.0;
  bool label_clean = true;        // with noise: label each step with the clean expert action (DART)
  bool noise_in_contact = false;  // noise in the contact phases too (default: transit only)
  PerturbConfig perturb{0, 0};
  std::string out;
  bool video = false;
  int jobs = 1;
  int image_size = 128;
  bool wrist_camera = true;
  std::int64_t episodes_per_shard = 100;
  std::string format = "rlds";  // or lerobot: a LeRobot v3.0 dataset (data/lerobot_writer.h)
};

// Records the episodes (family-major, seeds seed .. seed+episodes-1 per family) and returns a
// summary: per family the episodes, expert task and grasp success, steps.
nlohmann::json record_dataset(const RecordOptions& options);

// The tf.train.Example of one episode (steps/... and episode_metadata/... features).
std::string serialize_episode(const EpisodeResult& episode, int index);
// `encoding`: jpeg, or png (lossless, for recordings replayed bit for bit).
nlohmann::json sim_features(int image_size, bool wrist_camera, const std::string& encoding = "jpeg");

}  // namespace fpc::sim
