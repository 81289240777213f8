// What a user needs to know about a robot dataset before generating from it: splits, episodes,
// steps, features with shapes, instructions, gripper range.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace fpc {

// path: an RLDS version directory (or a dataset directory holding versions), or an HDF5 file.
// split: which RLDS split to read through (default: the first); spec: which DatasetSpec to read
// the gripper with (default: guessed from the dataset name; empty result when unknown).
nlohmann::ordered_json inspect_dataset(const std::string& path, const std::string& split = "",
                                       const std::string& spec = "");
std::string format_inspection(const nlohmann::ordered_json& report);

}  // namespace fpc
