// The embedded models' commands and backends, without libtorch types: libtorch costs 0.4 s to
// load, so everything that needs it lives in the module libfpc_learn.so, reached through
// learn_api() (loaded on first use, core/module.h). Tests link fpc_learn directly.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/action.h"

namespace fpc::learn {

struct TrainPolicyOptions {
  std::vector<std::string> data;     // RLDS dataset directories
  std::vector<std::string> hdf5;     // HDF5 files (robomimic / LIBERO layout), spec default "libero"
  std::vector<std::string> lerobot;  // LeRobot dataset directories, spec default from the name, else "lerobot"
  std::string out;
  std::string spec;  // empty: from the dataset name
  // Cameras (RLDS observation keys) the policy sees; fpc_sim records image_0 (third person) and
  // image_1 (wrist). The wrist camera alone measured better than both, at 0.7x the step cost
  // (docs/paper-notes.md); Bridge-style datasets without a wrist view need --cameras image_0.
  std::vector<std::string> cameras = {"image_1"};
  bool state = true;      // a proprioceptive token (x, y, z, yaw, last gripper command)
  bool keypoints = true;  // spatial-softmax keypoints and the state added to Z (beyond the paper)
  bool film = true;       // the instruction modulates the conv encoder (FiLM, beyond the paper)
  // What FiLM reads: "attention" (two learned queries over the words and their positions, so
  // "stack the red block on the green block" differs from its reverse), "mean" (the mean word
  // embedding, a bag of words; the policy before) or "words" (a linear map of the positioned
  // words; measured worse than the mean). Attention measured best on the tuning seeds
  // (docs/paper-notes.md).
  std::string film_input = "attention";
  int image_size = 96;  // the network's input side (camera images are resized to it)
  int patch = 24;       // patch size of the vision tokens at 96 px: 24 -> 4 x 4 per camera
  int repeats = 2;      // diffusion samples per cognition token per step (CogACT's repeated diffusion)
  // The shipped policy: these defaults (models/README.md); threads 0: all available cores.
  int steps = 10000, batch = 32, threads = 0;
  // Threads that split each step's batch (data parallel, one intra-op thread each); 0: one per
  // torch thread with >= 8 samples each; 1: the whole batch on one thread, its kernels on
  // `threads` intra-op threads.
  int step_parts = 0;
  std::uint64_t seed = 0;
  double lr = 1e-3;  // peak; 3e-4 measured too slow for 4000 steps
  bool resume = false;
  int checkpoint_every = 500;
  double holdout = 0.1;     // fraction of episodes held out for the open-loop error
  double aux_weight = 0.0;  // auxiliary chunk regression from Z (0: diffusion loss only; 1 measured no better)
  // Weight of the target head: Z regresses where the named target is grasped and where it goes,
  // relative to the hand (the datasets' privileged steps/task_geometry, which fpc sim record
  // writes); 0: no head. Only training reads it; inference is unchanged.
  double target_weight = 0.0;
  std::string prediction = "sample";  // what the DiT predicts: sample (x0, measured better) or epsilon (the paper)
  bool progress = true;
};

struct TrainSupervisorOptions {
  std::vector<std::string> data;  // gen-data / sim failures output directories
  std::string out;
  int steps = 3000, batch = 64, threads = 0;
  std::uint64_t seed = 0;
  double lr = 1e-3;
  // How the instruction's words reach the trunk: "mean" (a bag of words) or "positions" (each
  // word slot's embedding, so "put the red block on the green plate" names which colour is the
  // block's).
  std::string word_input = "mean";
  // How a batch draws its records: "uniform" (any record alike) or "balanced" (half from the Yes
  // records, half from the No ones, so a rare No is not outweighed into a supervisor that says Yes).
  std::string sample = "uniform";
  bool resume = false;
  int checkpoint_every = 500;
  bool progress = true;
};

// What a policy sees at one step.
struct PolicyObservation {
  // One height x width x 3 RGB image per camera of PolicyBackend::cameras(), in that order
  // (any size; resized).
  std::vector<const std::uint8_t*> images;
  int width = 0, height = 0;
  std::array<double, 4> pose{};  // end-effector x, y, z, yaw in the base frame
  // The robot's state [x, y, z, roll, pitch, yaw, gripper closure] (remote policies' state
  // layouts are built from it, policy/policy_spec.h).
  std::array<double, 7> state{};
  double gripper = 0;  // the last executed gripper command (1 = closed)
  std::string instruction;
};

// The policy could not answer this step (a remote server down, too slow past its deadline and
// retries, the connection dropped): the controller applies its policy-failure rule. Protocol
// and configuration errors (wrong shapes, a server error frame) are other exceptions.
class PolicyUnavailable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A VLA, ready to predict chunks: embedded, TorchScript or remote (policy/).
class PolicyBackend {
 public:
  virtual ~PolicyBackend() = default;
  // Returns H actions in the project's conventions (gripper binarised), the first for the
  // current step; `seed` draws the diffusion noise. Throws PolicyUnavailable when it cannot
  // answer in time.
  virtual std::vector<Action> predict(const PolicyObservation& observation, std::uint64_t seed) = 0;
  virtual int horizon() const = 0;
  virtual std::vector<std::string> cameras() const = 0;  // image_0 (third person), image_1 (wrist)
};

// An answer with the supervisor's confidence in it: p_no, the probability its Yes/No head gives
// "No" (what eval-supervisor ranks records by for ROC-AUC); NaN where the backend has none.
struct ScoredAnswer {
  std::string text;
  double p_no = std::numeric_limits<double>::quiet_NaN();
};

// A trained embedded supervisor: the answer text for (image, prompt).
class SupervisorBackend {
 public:
  virtual ~SupervisorBackend() = default;
  virtual ScoredAnswer scored_answer(const std::uint8_t* rgb, int width, int height, const std::string& prompt) = 0;
  std::string answer(const std::uint8_t* rgb, int width, int height, const std::string& prompt) {
    return scored_answer(rgb, width, height, prompt).text;
  }
};

struct LearnApi {
  nlohmann::json (*train_policy)(const TrainPolicyOptions&);
  nlohmann::json (*train_supervisor)(const TrainSupervisorOptions&);
  std::unique_ptr<PolicyBackend> (*load_policy)(const std::string& dir, int threads);
  std::unique_ptr<PolicyBackend> (*load_torchscript_policy)(const std::string& path, int threads);
  std::unique_ptr<SupervisorBackend> (*load_supervisor)(const std::string& dir, int threads);
};

// The API in the module (loads libfpc_learn.so on first call).
const LearnApi& learn_api();

// For `fpc train policy`, before any thread starts: one malloc arena for all threads (the
// batch's threads otherwise map and unmap heaps every step; learn_loader.cc). A user's malloc
// settings win.
void configure_training_allocator();

}  // namespace fpc::learn

extern "C" __attribute__((visibility("default"))) const fpc::learn::LearnApi* fpc_learn_api();
