// A DatasetSpec says where a dataset family keeps what fpc needs and how its conventions map
// onto the project's (docs/design.md): which features make the 7-D action, what the gripper value
// means, where the end-effector pose is, which camera, which instruction, which directions.
// Specs are data (JSON); bridge, fractal and libero are built in.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "core/geometry.h"
#include "data/episode.h"
#include "supervisor/language.h"

namespace fpc {

enum class GripperConvention {
  kClosedIsOne,   // g = a (the project's own)
  kOpenIsOne,     // g = 1 - a (Bridge / OXE)
  kMinusOneOpen,  // a in [-1, 1], -1 open, +1 closed: g = (a + 1) / 2 (LIBERO)
  kRelative,      // +1 close, -1 open, 0 keep (Fractal): integrated into an absolute state
};

enum class PoseFormat {
  kEuler,       // x y z roll pitch yaw
  kQuaternion,  // x y z qx qy qz qw
  kAxisAngle,   // x y z rx ry rz
};

struct ActionPart {
  std::string key;  // per-step feature, e.g. "steps/action/world_vector"
  int size = 0;     // values per step taken from it
};

struct DatasetSpec {
  std::string name;
  std::vector<ActionPart> action;  // concatenated to 7 values per step
  GripperConvention gripper = GripperConvention::kClosedIsOne;
  // Metres and radians per action unit (LIBERO's OSC_POSE deltas: 0.05 m and 0.5 rad a unit),
  // applied as the readers take the actions, so that fpc's actions are metres and radians.
  double translation_scale = 1.0, rotation_scale = 1.0;

  std::string state_key;  // empty: the dataset has no end-effector pose
  int state_size = 0;     // values per step in state_key
  int state_offset = 0;   // index of x within a step's state
  PoseFormat state_pose = PoseFormat::kEuler;

  std::string camera = "image_0";                   // default camera name
  std::string image_prefix = "steps/observation/";  // RLDS key of camera C: image_prefix + C
  std::string instruction_key = "steps/language_instruction";
  LanguageConfig language;  // direction words for this embodiment

  // HDF5 (robomimic / LIBERO layout) keys, relative to data/demo_N.
  std::string hdf5_actions = "actions";
  std::string hdf5_state = "obs/ee_states";
  PoseFormat hdf5_state_pose = PoseFormat::kAxisAngle;
  std::string hdf5_camera = "agentview_rgb";
  bool hdf5_rotate180 = false;  // LIBERO's HDF5 renders are upside down
  // fpc camera names (image_0, image_1) -> obs keys, for a policy trained on the file's cameras.
  std::vector<std::pair<std::string, std::string>> hdf5_cameras;

  // LeRobot feature names (meta/info.json "features"); the defaults are LeRobot's own naming.
  std::string lerobot_action = "action";            // 7 values a frame
  std::string lerobot_state = "observation.state";  // the end-effector pose, if the dataset has one
  int lerobot_state_offset = 0;                     // index of x within a frame's state
  PoseFormat lerobot_state_pose = PoseFormat::kEuler;
  std::string lerobot_camera = "observation.images.image_0";  // a video or image feature
  bool lerobot_rotate180 = false;
  std::vector<std::pair<std::string, std::string>> lerobot_cameras;  // fpc camera names -> features

  // The HDF5 obs key / LeRobot feature of camera `name`: its entry in the cameras map, else the
  // name itself.
  std::string hdf5_camera_key(const std::string& name) const;
  std::string lerobot_camera_key(const std::string& name) const;

  // Gripper g in [0, 1], 1 = closed, for each step of one episode's raw gripper values.
  std::vector<double> convert_gripper(const std::vector<double>& raw) const;
  // The translation and rotation parts of each action times their scales.
  void scale_actions(std::vector<Action>& actions) const;
};

// The end-effector pose (x, y, z, yaw) of one step's pose values in format f (6 values, or 7 for a
// quaternion), as the HDF5 and LeRobot readers take it.
inline EePose ee_pose_from(const double* v, PoseFormat f) {
  return {v[0], v[1], v[2],
          f == PoseFormat::kEuler        ? v[5]
          : f == PoseFormat::kQuaternion ? yaw_from_quaternion(v[3], v[4], v[5], v[6])
                                         : yaw_from_axis_angle(v[3], v[4], v[5])};
}

// "bridge", "fractal", "libero", or a path to a JSON spec file. Throws naming the file/field.
DatasetSpec load_dataset_spec(const std::string& name_or_path);
// A spec from its JSON text; `where` names it in errors (DataError, for any bad input).
DatasetSpec parse_dataset_spec(const std::string& text, const std::string& where);
std::vector<std::string> builtin_spec_names();
// The built-in spec that fits a dataset name (bridge_dataset -> bridge, ...), or "".
std::string guess_spec(const std::string& dataset_name);
std::string to_string(GripperConvention c);

}  // namespace fpc
