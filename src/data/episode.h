// One robot episode as the failure generator sees it, in the project's conventions: 7-D actions
// with g in [0, 1] (1 = closed), the end-effector pose (x, y, z, yaw) when the dataset has one,
// one camera's encoded images, and the instruction.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/action.h"

namespace fpc {

struct EePose {
  double x = 0, y = 0, z = 0, yaw = 0;
};

struct Episode {
  std::string dataset;      // dataset name (RLDS name, or the HDF5 file's stem)
  std::string split;        // "train", ...
  std::string file;         // source file name (no directory)
  std::int64_t record = 0;  // record (RLDS) or demo ordinal (HDF5) within the file
  std::int64_t index = 0;   // episode index within the split, in shard order from 0
  std::string instruction;
  std::vector<Action> actions;  // one per step
  std::vector<EePose> states;   // one per step, or empty when the dataset has no pose
  std::string camera;
  std::vector<std::string> images;  // encoded JPEG/PNG bytes, one per step

  int steps() const { return static_cast<int>(actions.size()); }
};

enum class ImageFormat { kUnknown, kJpeg, kPng };
ImageFormat sniff_image(std::string_view bytes);
std::string_view image_extension(ImageFormat f);  // "jpg", "png"

}  // namespace fpc
