// A PolicySpec is to a policy server what a DatasetSpec is to a dataset (openpi calls these a
// policy's input and output transforms): which observation keys the model reads, at which image
// size, how its state vector is laid out, and what its actions mean (layout, scale, delta or
// absolute, rotation form, gripper convention), mapped onto fpc's conventions (docs/design.md). Both
// directions: fpc as a client encodes observations and decodes actions with it; `fpc serve`
// decodes a harness's observations and encodes fpc's actions in that harness's convention.
// Specs are JSON; presets: fpc, openpi-libero, openpi-droid, openvla-bridge, cogact-bridge,
// cogact-fractal (policy_presets.cc).
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/action.h"
#include "data/dataset_spec.h"

namespace fpc::policy {

enum class Protocol { kOpenpi, kOpenvla, kCogact };
enum class ImageResize {
  kNone,      // sent as rendered (any size)
  kResize,    // bilinear to width x height
  kPad,       // openpi's resize_with_pad: keep the aspect ratio, pad with black to width x height
  kPadWidth,  // CogACT's server crops the centre square of a wider image: pad columns until width > height
};

struct ImageSpec {
  std::string key;     // the observation key ("observation/image")
  std::string camera;  // fpc's camera: image_0 (third person) or image_1 (wrist)
  int width = 0, height = 0;
  ImageResize resize = ImageResize::kNone;
};

// Each entry of a state vector is one of: x, y, z, roll, pitch, yaw, axis_angle_x,
// axis_angle_y, axis_angle_z (the orientation as a rotation vector, as LIBERO's state), gripper
// (closure in [0, 1], 1 = closed), gripper_open (1 - closure), finger (one finger's opening:
// finger_open x (1 - closure)), -finger, zero.
struct StateSpec {
  std::string key;  // empty: no state
  std::vector<std::string> layout;
  double finger_open = 0.04;  // metres, a fully open finger
  std::string dtype = "<f4";
};

// The most rows a chunk may have in any spec: the fusion's chunk history holds H chunks of H rows.
inline constexpr int kMaxChunkRows = 4096;

struct ActionSpec {
  std::string key = "actions";  // openpi: the response key of the [H, D] array
  int dim = 7;                  // D
  // JSON "max_rows": an answer with more rows is a protocol error, refused before its values are
  // read (pi0 answers 50 rows, pi0-FAST 10, CogACT 16, ACT 100).
  int max_rows = 256;
  std::array<int, 3> translation{0, 1, 2};
  std::array<int, 3> rotation{3, 4, 5};  // JSON "rotation_indices"; -1: the model has no rotation (zero)
  int gripper = 6;
  double translation_scale = 1.0;  // fpc metres = value x scale (LIBERO's OSC: 0.05 m per unit)
  double rotation_scale = 1.0;     // fpc radians = value x scale (LIBERO's OSC: 0.5 rad per unit)
  bool axis_angle = false;         // JSON "rotation": "axis_angle" (a rotation vector) or "euler" (roll, pitch, yaw)
  bool absolute = false;           // targets in the base frame, not deltas (fpc subtracts the state)
  GripperConvention gripper_convention = GripperConvention::kClosedIsOne;
  std::string dtype = "<f4";  // what fpc serve answers with
};

struct PolicySpec {
  std::string name, description;
  Protocol protocol = Protocol::kOpenpi;
  std::vector<ImageSpec> images;
  StateSpec state;
  std::vector<StateSpec> extra_states;  // further state keys (DROID: observation/gripper_position)
  std::string prompt_key = "prompt";
  // fpc's own keys ride along with each observation, so that fpc on both ends reproduces the
  // in-process loop exactly: fpc/noise_seed (this call's diffusion seed) and fpc/gripper_command
  // (the last executed gripper) from fpc's client; a harness driving `fpc serve` may send
  // fpc/seed (the episode's seed), fpc/reset, fpc/commanded_position and fpc/workspace.
  bool fpc_keys = false;
  nlohmann::json extra = nlohmann::json::object();  // constant keys sent with every request
  ActionSpec action;
  nlohmann::json source;  // the JSON it was read from

  std::vector<std::string> cameras() const;  // fpc cameras in images order
  nlohmann::json to_json() const;
};

// A preset name or a path to a JSON file; throws naming the file and the field.
PolicySpec load_policy_spec(const std::string& name_or_path);
PolicySpec parse_policy_spec(const nlohmann::json& j, const std::string& where);
std::vector<std::string> policy_preset_names();

// An RGB image (height x width x 3, top row first).
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
};
Image resize_image(const Image& in, const ImageSpec& spec);
// True when resize_image leaves a width x height image as it is.
bool keeps_size(const ImageSpec& spec, int width, int height);

// The state vector the spec's layout makes of fpc's state [x, y, z, roll, pitch, yaw, closure].
std::vector<double> encode_state(const StateSpec& spec, const std::array<double, 7>& state);
// fpc's state from a state vector (the inverse; pose fields the layout lacks are 0).
std::array<double, 7> decode_state(const StateSpec& spec, const std::vector<double>& values, const std::string& what);

// One row of the model's actions -> fpc's 7-D action. `state` is the current state (for
// absolute actions). Throws naming `what` when the row is short.
Action decode_action(const ActionSpec& spec, const std::vector<double>& row, const std::array<double, 7>& state,
                     const std::string& what);
// fpc's action -> one row in the model's convention (what `fpc serve` answers).
std::vector<double> encode_action(const ActionSpec& spec, const Action& action, const std::array<double, 7>& state);

// Rotation vector <-> roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
std::array<double, 3> rpy_from_rotvec(const std::array<double, 3>& r);
std::array<double, 3> rotvec_from_rpy(const std::array<double, 3>& rpy);

}  // namespace fpc::policy
