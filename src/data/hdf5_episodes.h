// Episodes from HDF5 files in the robomimic / LIBERO layout:
//   data/demo_N/actions            (T, 7)
//   data/demo_N/obs/<camera>       (T, H, W, 3) uint8 raw images (JPEG-encoded here)
//   data/demo_N/obs/ee_states      (T, 6) end-effector position + axis-angle (spec keys)
//   data.attrs["problem_info"]     JSON with "language_instruction" (LIBERO), or
//   data.attrs["language_instruction"]
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "data/dataset_spec.h"
#include "data/episode.h"

namespace fpc {

// These load the HDF5 module (data/hdf5_module.h) on first use.
std::int64_t count_hdf5_demos(const std::string& path);
bool is_hdf5_file(const std::string& path);  // by its signature; needs no module

// Calls use(episode) for every demo (in numeric order of N) for which want(ordinal) is true;
// episode.record is the demo's ordinal in the file. A demo with bad data calls bad(ordinal,
// reason) instead, which may throw. Errors name the file, demo and dataset.
void for_each_hdf5_episode(const std::string& path, const DatasetSpec& spec, const std::string& camera, bool need_state,
                           const std::string& instruction_override, const std::function<bool(std::int64_t)>& want,
                           const std::function<void(Episode&)>& use,
                           const std::function<void(std::int64_t, const std::string&)>& bad);

}  // namespace fpc
