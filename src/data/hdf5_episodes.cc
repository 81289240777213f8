#include <H5Cpp.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/error.h"
#include "core/geometry.h"
#include "core/json_limits.h"
#include "data/hdf5_module.h"
#include "data/jpeg.h"

namespace fpc {

namespace {

// Limits on what a file's metadata may declare, checked before anything is allocated.
constexpr hsize_t kMaxSteps = 1000000;
constexpr hsize_t kMaxSide = 8192;
constexpr hsize_t kMaxEpisodeBytes = hsize_t{4} << 30;

struct Demo {
  long number;
  std::string name;
};

std::vector<Demo> list_demos(H5::H5File& file, const std::string& path) {
  if (!file.nameExists("data")) throw DataError("'" + path + "': no group 'data' (not a robomimic/LIBERO file)");
  H5::Group data = file.openGroup("data");
  std::vector<Demo> demos;
  for (hsize_t i = 0; i < data.getNumObjs(); ++i) {
    const std::string name = data.getObjnameByIdx(i);
    if (name.rfind("demo_", 0) != 0) continue;
    char* end = nullptr;
    const long n = std::strtol(name.c_str() + 5, &end, 10);
    if (end && *end == '\0') demos.push_back({n, name});
  }
  std::sort(demos.begin(), demos.end(), [](const Demo& a, const Demo& b) { return a.number < b.number; });
  return demos;
}

std::string string_attribute(const H5::H5Object& obj, const std::string& name) {
  if (!obj.attrExists(name)) return {};
  H5::Attribute a = obj.openAttribute(name);
  std::string value;
  a.read(a.getStrType(), value);
  return value;
}

std::string instruction_of(H5::H5File& file, const std::string& path, const std::string& override_text) {
  if (!override_text.empty()) return override_text;
  H5::Group data = file.openGroup("data");
  const std::string info = string_attribute(data, "problem_info");
  if (!info.empty()) {
    try {
      if (json_depth(info) > kMaxJsonDepth)
        throw DataError("'" + path + "': attribute data.problem_info is JSON nested deeper than " +
                        std::to_string(kMaxJsonDepth) + " levels");
      return nlohmann::json::parse(info).at("language_instruction").get<std::string>();
    } catch (const nlohmann::json::exception& e) {
      throw DataError("'" + path + "': attribute data.problem_info has no 'language_instruction' (" + e.what() + ")");
    }
  }
  const std::string direct = string_attribute(data, "language_instruction");
  if (!direct.empty()) return direct;
  throw DataError("'" + path +
                  "': no instruction (attribute data.problem_info or data.language_instruction); pass --instruction");
}

// Reads a 2-D float dataset as doubles, checking the column count.
std::vector<double> read_matrix(H5::Group& demo, const std::string& key, int columns, hsize_t& rows,
                                const std::string& where) {
  if (!demo.nameExists(key.substr(0, key.find('/'))) || !demo.nameExists(key))
    throw DataError(where + ": missing dataset '" + key + "'");
  H5::DataSet ds = demo.openDataSet(key);
  H5::DataSpace space = ds.getSpace();
  hsize_t d[2] = {0, 0};
  if (space.getSimpleExtentNdims() != 2) throw DataError(where + ": dataset '" + key + "' is not 2-D");
  space.getSimpleExtentDims(d);
  if (static_cast<int>(d[1]) < columns)
    throw DataError(where + ": dataset '" + key + "' has " + std::to_string(d[1]) + " columns, need " +
                    std::to_string(columns));
  // Sizes come from the file: a sparse dataset may declare far more than it holds.
  if (d[0] > kMaxSteps || d[1] > 4096)
    throw DataError(where + ": dataset '" + key + "' is " + std::to_string(d[0]) + " x " + std::to_string(d[1]) +
                    " (more than " + std::to_string(kMaxSteps) + " steps or 4096 columns)");
  rows = d[0];
  std::vector<double> v(d[0] * d[1]);
  ds.read(v.data(), H5::PredType::NATIVE_DOUBLE);
  if (static_cast<int>(d[1]) != columns) {  // keep the first `columns`
    std::vector<double> w(d[0] * columns);
    for (hsize_t r = 0; r < d[0]; ++r)
      for (int c = 0; c < columns; ++c) w[r * columns + c] = v[r * d[1] + c];
    v.swap(w);
  }
  for (std::size_t i = 0; i < v.size(); ++i)
    if (!std::isfinite(v[i]))
      throw DataError(where + ": dataset '" + key + "' row " + std::to_string(i / columns) + " column " +
                      std::to_string(i % columns) + " is " + std::to_string(v[i]));
  return v;
}

void read_demo(H5::Group& demo, const DatasetSpec& spec, const std::string& camera, bool need_state,
               const std::string& where, Episode& ep) {
  hsize_t steps = 0;
  const std::vector<double> actions = read_matrix(demo, spec.hdf5_actions, 7, steps, where);
  if (steps == 0) throw DataError(where + ": dataset '" + spec.hdf5_actions + "' is empty");
  ep.actions.assign(steps, Action{});
  std::vector<double> raw(steps);
  for (hsize_t t = 0; t < steps; ++t) {
    for (int i = 0; i < 7; ++i) ep.actions[t][i] = actions[t * 7 + i];
    raw[t] = ep.actions[t][kGripper];
  }
  const std::vector<double> g = spec.convert_gripper(raw);
  for (hsize_t t = 0; t < steps; ++t) ep.actions[t][kGripper] = g[t];
  spec.scale_actions(ep.actions);

  ep.states.clear();
  const std::string& state_key = spec.hdf5_state;
  if (!state_key.empty() && demo.nameExists(state_key.substr(0, state_key.find('/'))) && demo.nameExists(state_key)) {
    hsize_t rows = 0;
    const int cols = spec.hdf5_state_pose == PoseFormat::kQuaternion ? 7 : 6;
    const std::vector<double> s = read_matrix(demo, state_key, cols, rows, where);
    if (rows != steps)
      throw DataError(where + ": dataset '" + state_key + "' has " + std::to_string(rows) + " rows for " +
                      std::to_string(steps) + " steps");
    ep.states.resize(steps);
    for (hsize_t t = 0; t < steps; ++t) {
      const double* v = s.data() + t * cols;
      ep.states[t] = ee_pose_from(v, spec.hdf5_state_pose);
    }
  } else if (need_state) {
    throw DataError(where + ": missing dataset '" + state_key + "' (the end-effector pose that --delta state needs)");
  }

  const std::string image_key = "obs/" + camera;
  if (!demo.nameExists("obs") || !demo.nameExists(image_key))
    throw DataError(where + ": missing dataset '" + image_key + "'");
  H5::DataSet images = demo.openDataSet(image_key);
  H5::DataSpace space = images.getSpace();
  hsize_t d[4] = {0, 0, 0, 0};
  if (space.getSimpleExtentNdims() != 4) throw DataError(where + ": dataset '" + image_key + "' is not (T, H, W, 3)");
  space.getSimpleExtentDims(d);
  if (d[0] != steps || d[3] != 3)
    throw DataError(where + ": dataset '" + image_key + "' has shape (" + std::to_string(d[0]) + ", " +
                    std::to_string(d[1]) + ", " + std::to_string(d[2]) + ", " + std::to_string(d[3]) + "), expected (" +
                    std::to_string(steps) + ", H, W, 3)");
  if (images.getDataType().getClass() != H5T_INTEGER || images.getDataType().getSize() != 1)
    throw DataError(where + ": dataset '" + image_key + "' is not uint8");
  if (d[1] < 1 || d[2] < 1 || d[1] > kMaxSide || d[2] > kMaxSide)
    throw DataError(where + ": dataset '" + image_key + "' has " + std::to_string(d[2]) + " x " + std::to_string(d[1]) +
                    " images (1 to " + std::to_string(kMaxSide) + " pixels a side)");
  if (d[0] * d[1] * d[2] * 3 > kMaxEpisodeBytes)
    throw DataError(where + ": dataset '" + image_key + "' holds " + std::to_string(d[0] * d[1] * d[2] * 3 >> 20) +
                    " MB of pixels (at most " + std::to_string(kMaxEpisodeBytes >> 20) + " MB an episode)");
  std::vector<std::uint8_t> pixels(d[0] * d[1] * d[2] * 3);
  images.read(pixels.data(), H5::PredType::NATIVE_UINT8);
  ep.camera = camera;
  ep.images.resize(steps);
  const std::size_t frame = d[1] * d[2] * 3;
  for (hsize_t t = 0; t < steps; ++t)
    ep.images[t] =
        encode_jpeg(pixels.data() + t * frame, static_cast<int>(d[2]), static_cast<int>(d[1]), 95, spec.hdf5_rotate180);
}

std::int64_t count_demos(const std::string& path) {
  H5::Exception::dontPrint();
  try {
    H5::H5File file(path, H5F_ACC_RDONLY);
    return static_cast<std::int64_t>(list_demos(file, path).size());
  } catch (const H5::Exception& e) {
    throw DataError("'" + path + "': cannot read HDF5 (" + e.getDetailMsg() + ")");
  }
}

void for_each_episode(const std::string& path, const DatasetSpec& spec, const std::string& camera, bool need_state,
                      const std::string& instruction_override, const std::function<bool(std::int64_t)>& want,
                      const std::function<void(Episode&)>& use,
                      const std::function<void(std::int64_t, const std::string&)>& bad) {
  H5::Exception::dontPrint();
  std::vector<Demo> demos;
  std::string instruction;
  std::unique_ptr<H5::H5File> file;
  try {
    file = std::make_unique<H5::H5File>(path, H5F_ACC_RDONLY);
    demos = list_demos(*file, path);
    instruction = instruction_of(*file, path, instruction_override);
  } catch (const H5::Exception& e) {
    throw DataError("'" + path + "': cannot read HDF5 (" + e.getDetailMsg() + ")");
  }
  const std::string stem = std::filesystem::path(path).stem().string();
  for (std::size_t i = 0; i < demos.size(); ++i) {
    if (!want(static_cast<std::int64_t>(i))) continue;
    const std::string where = "'" + path + "' group data/" + demos[i].name;
    Episode ep;
    try {
      H5::Group demo = file->openGroup("data/" + demos[i].name);
      read_demo(demo, spec, camera, need_state, where, ep);
    } catch (const DataError& e) {
      bad(static_cast<std::int64_t>(i), e.what());
      continue;
    } catch (const H5::Exception& e) {
      bad(static_cast<std::int64_t>(i), where + ": " + e.getDetailMsg());
      continue;
    } catch (const std::exception& e) {  // e.g. an image the JPEG encoder refuses, out of memory
      bad(static_cast<std::int64_t>(i), where + ": " + e.what());
      continue;
    }
    ep.dataset = stem;
    ep.file = std::filesystem::path(path).filename().string();
    ep.record = static_cast<std::int64_t>(i);
    ep.instruction = instruction;
    use(ep);
  }
}

}  // namespace

}  // namespace fpc

extern "C" const fpc::Hdf5Api* fpc_hdf5_api() {
  static const fpc::Hdf5Api api{&fpc::count_demos, &fpc::for_each_episode};
  return &api;
}
