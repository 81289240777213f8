// What a user needs to know about a robot dataset before generating from it: splits, episodes,
// steps, features with shapes, instructions, gripper range.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace fpc {

// path: an RLDS version directory (or a dataset directory holding versions), a LeRobot dataset
// directory (meta/info.json), or an HDF5 file.
// split: which RLDS split to read through (default: the first); spec: which DatasetSpec to read
// the gripper with (default: guessed from the dataset name; empty result when unknown).
struct InspectOptions {
  // LeRobot: decode every video feature of the chosen present episodes at each row's timestamp,
  // as gen-data does (a downloaded dataset's whole check), and with frames_out write each decoded
  // frame as PNG: FRAMES_OUT/<feature>/episode_NNNNNN/frame_NNNNNN.png.
  bool decode = false;
  std::string frames_out;
  std::string episodes;  // "1,2,4-9"; empty: all present
};

nlohmann::ordered_json inspect_dataset(const std::string& path, const std::string& split = "",
                                       const std::string& spec = "", const InspectOptions& options = {});
std::string format_inspection(const nlohmann::ordered_json& report);

}  // namespace fpc
