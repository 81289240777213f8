#include "data/dataset_spec.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/error.h"

namespace fpc {

namespace {

// The built-in presets, written as the same JSON a user would write for their own dataset.
const char* kBridge = R"({
  "name": "bridge",
  "action": [{"key": "steps/action", "size": 7}],
  "gripper": "open_is_one",
  "state": {"key": "steps/observation/state", "size": 7, "offset": 0, "pose": "euler"},
  "camera": "image_0",
  "instruction": "steps/language_instruction",
  "lerobot": {"action": "action", "state": "observation.state", "pose": "euler",
              "camera": "observation.images.image_0"}
})";

const char* kFractal = R"({
  "name": "fractal",
  "action": [{"key": "steps/action/world_vector", "size": 3},
             {"key": "steps/action/rotation_delta", "size": 3},
             {"key": "steps/action/gripper_closedness_action", "size": 1}],
  "gripper": "relative",
  "state": {"key": "steps/observation/base_pose_tool_reached", "size": 7, "offset": 0, "pose": "quaternion"},
  "camera": "image",
  "instruction": "steps/observation/natural_language_instruction"
})";

const char* kLibero = R"({
  "name": "libero",
  "action": [{"key": "steps/action", "size": 7}],
  "gripper": "minus_one_open",
  "translation_scale": 0.05,
  "rotation_scale": 0.5,
  "state": {"key": "steps/observation/state", "size": 8, "offset": 0, "pose": "axis_angle"},
  "camera": "image",
  "instruction": "steps/language_instruction",
  "hdf5": {"actions": "actions", "state": "obs/ee_states", "pose": "axis_angle", "camera": "agentview_rgb",
           "rotate180": true, "cameras": {"image_0": "agentview_rgb", "image_1": "eye_in_hand_rgb"}},
  "lerobot": {"action": "actions", "state": "state", "pose": "axis_angle", "camera": "image",
              "cameras": {"image_0": "image", "image_1": "wrist_image"}}
})";

// Datasets written by `fpc sim record`: the project's own conventions.
const char* kFpcSim = R"({
  "name": "fpc_sim",
  "action": [{"key": "steps/action", "size": 7}],
  "gripper": "closed_is_one",
  "state": {"key": "steps/observation/state", "size": 7, "offset": 0, "pose": "euler"},
  "camera": "image_0",
  "instruction": "steps/language_instruction",
  "lerobot": {"action": "action", "state": "observation.state", "pose": "euler",
              "camera": "observation.images.image_0"}
})";

GripperConvention parse_gripper(const std::string& s, const std::string& where) {
  if (s == "closed_is_one") return GripperConvention::kClosedIsOne;
  if (s == "open_is_one") return GripperConvention::kOpenIsOne;
  if (s == "minus_one_open") return GripperConvention::kMinusOneOpen;
  if (s == "relative") return GripperConvention::kRelative;
  throw DataError(where + ": field 'gripper': unknown convention '" + s +
                  "' (expected closed_is_one, open_is_one, minus_one_open or relative)");
}

PoseFormat parse_pose(const std::string& s, const std::string& where) {
  if (s == "euler") return PoseFormat::kEuler;
  if (s == "quaternion") return PoseFormat::kQuaternion;
  if (s == "axis_angle") return PoseFormat::kAxisAngle;
  throw DataError(where + ": field 'pose': unknown format '" + s + "' (expected euler, quaternion or axis_angle)");
}

// An integer field in [lo, hi]. nlohmann's get<int>() of a number like 3e83 is undefined
// behaviour (found by fuzz/dataset_meta.cc under UBSan), so the type and range come first.
int int_field(const nlohmann::json& v, const std::string& where, const std::string& field, int lo, int hi) {
  if (!v.is_number_integer() || v.get<std::int64_t>() < lo || v.get<std::int64_t>() > hi ||
      (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)))
    throw DataError(where + ": field '" + field + "': expected an integer in [" + std::to_string(lo) + ", " +
                    std::to_string(hi) + "], got " + v.dump());
  return static_cast<int>(v.get<std::int64_t>());
}

// A scale factor: absent 1, else a positive finite number.
double scale_field(const nlohmann::json& j, const std::string& key, const std::string& where) {
  if (!j.contains(key)) return 1.0;
  const auto& v = j[key];
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() <= 0)
    throw DataError(where + ": field '" + key + "': expected a positive number, got " + v.dump());
  return v.get<double>();
}

// {"image_0": "agentview_rgb", ...}: fpc camera names to the file's keys.
std::vector<std::pair<std::string, std::string>> camera_map(const nlohmann::json& j, const std::string& where,
                                                            const std::string& field) {
  if (!j.is_object()) throw DataError(where + ": field '" + field + "': expected an object of camera names");
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& [k, v] : j.items()) {
    if (!v.is_string() || v.get<std::string>().empty())
      throw DataError(where + ": field '" + field + "." + k + "': expected a key name");
    out.emplace_back(k, v.get<std::string>());
  }
  return out;
}

}  // namespace

DatasetSpec parse_dataset_spec(const std::string& text, const std::string& where) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw DataError(where + ": not valid JSON (" + e.what() + ")");
  }
  DatasetSpec spec;
  try {
    spec.name = j.at("name").get<std::string>();
    int total = 0;
    for (const auto& part : j.at("action")) {
      spec.action.push_back(
          {part.at("key").get<std::string>(), int_field(part.at("size"), where, "action", -1000000, 1000000)});
      if (spec.action.back().size < 1 || spec.action.back().size > 7)
        throw DataError(where + ": field 'action': part '" + spec.action.back().key + "' has size " +
                        std::to_string(spec.action.back().size) + " (expected 1 to 7)");
      total += spec.action.back().size;
    }
    if (total != 7) throw DataError(where + ": field 'action': parts add up to " + std::to_string(total) + ", not 7");
    spec.gripper = parse_gripper(j.value("gripper", "closed_is_one"), where);
    spec.translation_scale = scale_field(j, "translation_scale", where);
    spec.rotation_scale = scale_field(j, "rotation_scale", where);
    if (j.contains("state")) {
      const auto& s = j["state"];
      spec.state_key = s.at("key").get<std::string>();
      spec.state_size = int_field(s.at("size"), where, "state", 0, 1000000);
      spec.state_offset = s.contains("offset") ? int_field(s["offset"], where, "state", -1000000, 1000000) : 0;
      spec.state_pose = parse_pose(s.value("pose", "euler"), where);
      const int needed = spec.state_pose == PoseFormat::kQuaternion ? 7 : 6;
      if (spec.state_offset < 0 || spec.state_offset + needed > spec.state_size)
        throw DataError(where + ": field 'state': a " + s.value("pose", "euler") + " pose needs " +
                        std::to_string(needed) + " values from offset " + std::to_string(spec.state_offset) + " of " +
                        std::to_string(spec.state_size));
    }
    spec.camera = j.value("camera", spec.camera);
    spec.image_prefix = j.value("image_prefix", spec.image_prefix);
    spec.instruction_key = j.value("instruction", spec.instruction_key);
    if (j.contains("hdf5")) {
      const auto& h = j["hdf5"];
      spec.hdf5_actions = h.value("actions", spec.hdf5_actions);
      spec.hdf5_state = h.value("state", spec.hdf5_state);
      spec.hdf5_state_pose = parse_pose(h.value("pose", "axis_angle"), where);
      spec.hdf5_camera = h.value("camera", spec.hdf5_camera);
      spec.hdf5_rotate180 = h.value("rotate180", false);
      if (h.contains("cameras")) spec.hdf5_cameras = camera_map(h["cameras"], where, "hdf5.cameras");
    }
    if (j.contains("lerobot")) {
      // LeRobot datasets: feature names in meta/info.json.
      const auto& l = j["lerobot"];
      spec.lerobot_action = l.value("action", spec.lerobot_action);
      spec.lerobot_state = l.value("state", spec.lerobot_state);
      spec.lerobot_state_offset =
          l.contains("offset") ? int_field(l["offset"], where, "lerobot.offset", 0, 1000000) : 0;
      spec.lerobot_state_pose = parse_pose(l.value("pose", "euler"), where);
      spec.lerobot_camera = l.value("camera", spec.lerobot_camera);
      spec.lerobot_rotate180 = l.value("rotate180", false);
      if (l.contains("cameras")) spec.lerobot_cameras = camera_map(l["cameras"], where, "lerobot.cameras");
    }
    if (j.contains("directions")) {
      // {"+x": "forward", "-y": "right", ...}: overrides of the Table 1 words.
      std::array<std::string, kDirections> words;
      for (int s = 0; s < kDirections; ++s) words[s] = spec.language.directions.word(direction_of_slot(s));
      static const char* names[kDirections] = {"+x", "-x", "+y", "-y", "+z", "-z", "+rz", "-rz"};
      for (const auto& [k, v] : j["directions"].items()) {
        const auto* it = std::find(std::begin(names), std::end(names), k);
        if (it == std::end(names))
          throw DataError(where + ": field 'directions': unknown key '" + k + "' (expected +x, -x, ... +rz, -rz)");
        words[it - std::begin(names)] = v.get<std::string>();
      }
      try {
        spec.language.directions = DirectionMap(words);
      } catch (const std::invalid_argument& e) {
        throw DataError(where + ": field 'directions': " + e.what());
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw DataError(where + ": " + e.what());
  }
  return spec;
}

std::vector<std::string> builtin_spec_names() { return {"bridge", "fractal", "libero", "fpc_sim", "lerobot"}; }

DatasetSpec load_dataset_spec(const std::string& name_or_path) {
  if (name_or_path == "bridge") return parse_dataset_spec(kBridge, "built-in spec 'bridge'");
  if (name_or_path == "fractal") return parse_dataset_spec(kFractal, "built-in spec 'fractal'");
  if (name_or_path == "libero") return parse_dataset_spec(kLibero, "built-in spec 'libero'");
  if (name_or_path == "fpc_sim") return parse_dataset_spec(kFpcSim, "built-in spec 'fpc_sim'");
  if (name_or_path == "lerobot") {
    // LeRobot's own naming (observation.images.*, observation.state, action; fpc_sim's LeRobot
    // part) with the project's conventions: gripper 1 = closed, state x y z roll pitch yaw.
    DatasetSpec spec = parse_dataset_spec(kFpcSim, "built-in spec 'lerobot'");
    spec.name = "lerobot";
    return spec;
  }
  if (!std::filesystem::exists(name_or_path))
    throw DataError("dataset spec '" + name_or_path +
                    "': neither a built-in (bridge, fractal, libero, fpc_sim, lerobot) nor a file");
  return parse_dataset_spec(read_file(name_or_path), "spec file '" + name_or_path + "'");
}

std::string guess_spec(const std::string& name) {
  if (name.rfind("bridge", 0) == 0) return "bridge";
  if (name.rfind("fpc_sim", 0) == 0) return "fpc_sim";
  if (name.rfind("fractal", 0) == 0) return "fractal";
  if (name.find("libero") != std::string::npos || name.find("LIBERO") != std::string::npos) return "libero";
  return "";
}

std::string to_string(GripperConvention c) {
  switch (c) {
    case GripperConvention::kClosedIsOne:
      return "closed_is_one";
    case GripperConvention::kOpenIsOne:
      return "open_is_one";
    case GripperConvention::kMinusOneOpen:
      return "minus_one_open";
    case GripperConvention::kRelative:
      return "relative";
  }
  return "?";
}

namespace {
std::string camera_key(const std::vector<std::pair<std::string, std::string>>& map, const std::string& name) {
  for (const auto& [k, v] : map)
    if (k == name) return v;
  return name;
}
}  // namespace

std::string DatasetSpec::hdf5_camera_key(const std::string& name) const { return camera_key(hdf5_cameras, name); }
std::string DatasetSpec::lerobot_camera_key(const std::string& name) const { return camera_key(lerobot_cameras, name); }

void DatasetSpec::scale_actions(std::vector<Action>& actions) const {
  if (translation_scale == 1.0 && rotation_scale == 1.0) return;
  for (Action& a : actions) {
    for (int i = kDx; i <= kDz; ++i) a[i] *= translation_scale;
    for (int i = kDz + 1; i <= kDrz; ++i) a[i] *= rotation_scale;
  }
}

std::vector<double> DatasetSpec::convert_gripper(const std::vector<double>& raw) const {
  std::vector<double> g(raw.size());
  switch (gripper) {
    case GripperConvention::kClosedIsOne:
      for (std::size_t i = 0; i < raw.size(); ++i) g[i] = raw[i];
      break;
    case GripperConvention::kOpenIsOne:
      for (std::size_t i = 0; i < raw.size(); ++i) g[i] = 1.0 - raw[i];
      break;
    case GripperConvention::kMinusOneOpen:
      for (std::size_t i = 0; i < raw.size(); ++i) g[i] = (raw[i] + 1.0) / 2.0;
      break;
    case GripperConvention::kRelative: {
      // |a| > 0.1 is a command (as OpenVLA's rel2abs conversion); before the first command the
      // gripper is in the state opposite to it (a first "close" means it started open).
      constexpr double kCommand = 0.1;
      double state = 0.0;
      for (double a : raw)
        if (std::abs(a) > kCommand) {
          state = a > 0 ? 0.0 : 1.0;
          break;
        }
      for (std::size_t i = 0; i < raw.size(); ++i) {
        if (raw[i] > kCommand) state = 1.0;
        if (raw[i] < -kCommand) state = 0.0;
        g[i] = state;
      }
      break;
    }
  }
  return g;
}

}  // namespace fpc
