// Per-dimension action normalisation with q01/q99 statistics, written as dataset_statistics.json
// in the OpenVLA / CogACT form: {name: {"action": {"mean", "std", "min", "max", "q01", "q99",
// "mask"}, "num_transitions", "num_trajectories"}}. Masked dimensions map [q01, q99] to [-1, 1];
// the gripper (mask false) is passed through and binarised at 0.5 on output.
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/action.h"

namespace fpc::learn {

struct ActionStatistics {
  std::array<double, kActionDim> mean{}, std{}, min{}, max{}, q01{}, q99{};
  std::array<bool, kActionDim> mask{true, true, true, true, true, true, false};
  std::int64_t transitions = 0, trajectories = 0;

  static ActionStatistics compute(const std::vector<Action>& actions, std::int64_t trajectories);
  nlohmann::json to_json(const std::string& dataset) const;
  static ActionStatistics from_json(const nlohmann::json& j);  // the first (only) dataset entry

  Action normalize(const Action& a) const;    // clipped to [-1, 1] on masked dimensions
  Action unnormalize(const Action& n) const;  // gripper binarised at 0.5
};

}  // namespace fpc::learn
