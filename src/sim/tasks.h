// The task families of the tabletop suite: what an episode asks for (randomised per seed), its
// templated instruction, and its metrics read from the simulated state (paper Tables 3 and 6:
// Grasp and Task success).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "sim/world.h"

namespace fpc::sim {

enum class TaskFamily { kPickPlace, kStack, kPutIn, kDrawer };
std::string to_string(TaskFamily family);          // pick_place, stack, put_in, drawer
TaskFamily parse_task_family(const std::string&);  // throws std::invalid_argument
const std::vector<TaskFamily>& all_task_families();

struct Color {
  const char* name;
  float rgba[4];
};

// What one episode is about, chosen by setup_task from the seed.
struct TaskInstance {
  TaskFamily family = TaskFamily::kPickPlace;
  std::uint64_t seed = 0;
  bool variant = false;
  std::string instruction;
  int target_block = -1;     // the block to move (pick_place, stack, put_in)
  int goal_block = -1;       // stack: the block to stack on
  int goal_plate = -1;       // pick_place: the plate
  double target_rest_z = 0;  // the target's resting height at the start
  int max_steps = 120;
  std::vector<int> distractor_blocks;
};

// Randomises the scene for (family, seed): object poses, colours, distractors, and with
// `variant` also lighting, table colour and camera pose (the analogue of SIMPLER's variant
// aggregation). Resets physics and lets the objects settle. Deterministic per seed.
TaskInstance setup_task(Scene& scene, TaskFamily family, std::uint64_t seed, bool variant = false);

struct TaskMetrics {
  bool grasped = false;  // target lifted >= 3 cm while between the fingers (drawer: handle held), at any time
  bool success = false;  // goal reached and released (latched)
  int success_step = -1;
  // Where the hand was when the gripper was first commanded closed, relative to the pose the
  // expert grasps at (task_geometry's grasp): x along the hand's closing-normal axis, y along
  // the fingers' travel, z up, and the yaw difference (radians, wrapped). A diagnostic of why
  // grasps fail; meaningful only when `closed`.
  bool closed = false;
  Pose close_offset;
  std::string close_block;       // the colour of the block nearest the hand (xy) then; "" for the drawer
  bool close_on_target = false;  // that block is the one the instruction names
  double last_command = 0;
};

// The block nearest the hand in the table plane (the one a close there grasps).
int nearest_block(const Scene& scene);
// The name of the palette colour a block was painted with this episode ("red"; "?": none).
std::string block_color_name(const Scene& scene, int block);

inline constexpr double kDrawerOpen = 0.08;  // m: the drawer task's success threshold (of 0.16 travel)

// Where the target must go (pick_place: the plate, stack: the block below, put_in: the basket):
// the goal's middle in the table plane, and its bottom and top heights (m). The failure taxonomy
// reads it; the drawer has none (its goal is kDrawerOpen).
struct GoalRegion {
  double x = 0, y = 0, bottom = 0, top = 0;
};
GoalRegion goal_region(const Scene& scene, const TaskInstance& task);

// Updates the metrics from the state after a step.
void update_metrics(const Scene& scene, const TaskInstance& task, int step, TaskMetrics& metrics);
bool task_done(const Scene& scene, const TaskInstance& task);  // the success condition right now

// Where the target (or the drawer handle) is and where it must go, for the expert and the oracle.
struct TaskGeometry {
  Pose grasp;                            // the hand pose that grasps the target / handle
  Pose place;                            // the hand pose that releases it at the goal
  std::array<double, 2> pull_dir{0, 0};  // drawer: unit pull direction in the xy plane
};
TaskGeometry task_geometry(const Scene& scene, const TaskInstance& task);

}  // namespace fpc::sim
