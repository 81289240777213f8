// The MuJoCo tabletop world (tabletop.xml). World is the compiled model and the indices fpc
// needs, immutable once built (MuJoCo's mjModel); Scene is one episode: its own copy of the model
// (appearance randomised per episode), the mjData, and the gripper's command targets. A Scene
// steps at the control rate (10 Hz) under 7-D delta actions in the project's conventions.
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/action.h"

namespace fpc::sim {

inline constexpr int kBlocks = 5;
inline constexpr int kPlates = 2;

struct Workspace {
  double x_min = 0.22, x_max = 0.78, y_min = -0.36, y_max = 0.36, z_min = 0.004, z_max = 0.35;
  double yaw_limit = 3.1;
};

struct Pose {
  double x = 0, y = 0, z = 0, yaw = 0;
};

class World {
 public:
  World();  // compiles the built-in tabletop.xml; throws on failure
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  const mjModel* model() const { return model_; }
  double control_dt() const { return 0.1; }
  int substeps() const;
  const Workspace& workspace() const { return workspace_; }

  // Indices into the model.
  int ee_qpos[4];  // x, y, z, yaw
  int ee_dof_z;
  int finger_qpos[2], finger_act[2], ee_act[4];
  int block_body[kBlocks], block_geom[kBlocks], block_qpos[kBlocks];
  double block_half[kBlocks];
  int plate_body[kPlates], plate_mocap[kPlates], plate_geom[kPlates];
  int basket_body, basket_mocap;
  int cabinet_body, cabinet_mocap, drawer_qpos, drawer_body, handle_geom;
  int finger_geom[2];
  int table_geom, table_mat, key_light;
  int camera_image0, camera_wrist, camera_side;
  double hand_mass;  // everything the z slide carries, for gravity compensation
  static constexpr double kFingerOpen = 0.05, kFingerClosed = -0.012;
  std::string xml;

 private:
  mjModel* model_ = nullptr;
  Workspace workspace_;
};

// The world compiled once per process.
const World& world();

class Scene {
 public:
  explicit Scene(const World& world);
  ~Scene();
  Scene(const Scene& other);
  Scene& operator=(const Scene&) = delete;

  const World& world() const { return *world_; }
  mjModel* model() { return model_; }
  const mjModel* model() const { return model_; }
  mjData* data() { return data_; }
  const mjData* data() const { return data_; }

  // Resets physics to the model's initial state with the hand at `hand`, gripper open.
  void reset(const Pose& hand);
  // One control step: the targets move by the action's deltas (clamped to the workspace;
  // roll/pitch are held fixed), the gripper is commanded to g (1 = closed), physics runs one
  // control period. Non-finite actions are rejected by the caller (runtime safety).
  void step(const Action& action);
  // Runs physics for `seconds` holding the current targets (settling at reset).
  void settle(double seconds);

  Pose hand() const;  // measured end-effector pose
  Pose hand_target() const { return target_; }
  double gripper_command() const { return gripper_; }
  double gripper_closure() const;  // measured, 0 open .. 1 closed
  // The 7-D observation state [x, y, z, roll, pitch, yaw, gripper closure].
  std::array<double, 7> state() const;
  double time() const { return data_->time; }

  // Moves the hand target by an offset (the motion disturbance): the servos follow.
  void offset_target(double dx, double dy, double dz);

  // Object helpers.
  std::array<double, 3> body_pos(int body) const;
  double body_yaw(int body) const;
  void place_block(int i, double x, double y, double yaw);  // resting on the table
  void park_block(int i);                                   // off the table, out of view
  void place_mocap(int mocap, double x, double y, double z, double yaw);
  bool touching(int geom_a, int geom_b) const;
  bool fingers_hold(int geom) const;  // both fingers touch the geom
  double drawer_opening() const;

 private:
  const World* world_;
  mjModel* model_ = nullptr;
  mjData* data_ = nullptr;
  Pose target_;
  double gripper_ = 0.0;
  void apply_controls();
};

}  // namespace fpc::sim
