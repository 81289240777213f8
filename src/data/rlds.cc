#include "data/rlds.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/geometry.h"
#include "core/json_limits.h"
#include "core/paths.h"
#include "core/strings.h"

namespace fpc {

namespace fs = std::filesystem;

ImageFormat sniff_image(std::string_view b) {
  if (b.size() >= 3 && static_cast<unsigned char>(b[0]) == 0xFF && static_cast<unsigned char>(b[1]) == 0xD8 &&
      static_cast<unsigned char>(b[2]) == 0xFF)
    return ImageFormat::kJpeg;
  if (b.size() >= 8 && b.substr(0, 8) == std::string_view("\x89PNG\r\n\x1a\n", 8)) return ImageFormat::kPng;
  return ImageFormat::kUnknown;
}

std::string_view image_extension(ImageFormat f) { return f == ImageFormat::kPng ? "png" : "jpg"; }

std::int64_t RldsSplit::episodes() const {
  std::int64_t n = 0;
  for (auto l : shard_lengths) n += l;
  return n;
}

const RldsSplit& RldsInfo::split(const std::string& want) const {
  std::string known;
  for (const auto& s : splits) {
    if (s.name == want) return s;
    known += (known.empty() ? "" : ", ") + s.name;
  }
  throw DataError("RLDS dataset '" + dir + "': no split '" + want + "' (splits: " + known + ")");
}

const RldsFeature* RldsInfo::feature(const std::string& name) const {
  for (const auto& f : features)
    if (f.name == name) return &f;
  return nullptr;
}

namespace {

// tfds nests three JSON levels per feature level (featuresDict, features, the name), and
// walk_features allows 32 of those: 256 leaves it room and keeps nlohmann's recursion shallow.
constexpr int kMaxRldsJsonDepth = 256;

nlohmann::json parse_json(const std::string& text, const std::string& path) {
  if (json_depth(text, kMaxRldsJsonDepth) > kMaxRldsJsonDepth)
    throw DataError("'" + path + "': JSON nested deeper than " + std::to_string(kMaxRldsJsonDepth) + " levels");
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw DataError("'" + path + "': not valid JSON (" + e.what() + ")");
  }
}

// A name the dataset gives that becomes part of a path (the dataset's, a split's, a shard file's).
const std::string& path_component(const std::string& name, const std::string& what) {
  if (!is_path_component(name))
    throw DataError(what + " '" + truncate(name, 200) + "' is not a single file name (" + kPathComponentRule + ")");
  return name;
}

// A count of tfds's JSON (a number, or a string holding one, as tfds writes int64s): an integer
// in [lo, hi], or an error naming `what`.
std::int64_t count_of(const nlohmann::json& x, const std::string& what, std::int64_t lo = 0,
                      std::int64_t hi = std::int64_t{1} << 48) {
  std::int64_t v = 0;
  bool ok = false;
  if (x.is_number_integer()) {
    ok = !(x.is_number_unsigned() && x.get<std::uint64_t>() > static_cast<std::uint64_t>(hi));
    v = ok ? x.get<std::int64_t>() : 0;
  } else if (x.is_string()) {
    const std::string t = x.get<std::string>();
    const char* end = t.data() + t.size();
    const auto r = std::from_chars(t.data(), end, v);
    ok = !t.empty() && r.ec == std::errc() && r.ptr == end;
  }
  if (!ok || v < lo || v > hi)
    throw DataError(what + ": " + x.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
                    " is not an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

std::vector<std::int64_t> dims(const nlohmann::json& shape, const std::string& feature) {
  std::vector<std::int64_t> d;
  if (shape.is_object() && shape.contains("dimensions"))
    for (const auto& x : shape.at("dimensions"))
      d.push_back(count_of(x, "feature '" + feature + "': shape dimension", -1, std::int64_t{1} << 32));
  return d;
}

// Walks tfds's serialized FeaturesDict tree, flattening names with '/'. Every access is checked
// (.at, object tests): a malformed features.json is a json exception, which the caller turns
// into an error naming the file; nesting deeper than any tfds feature is refused.
void walk_features(const nlohmann::json& node, const std::string& prefix, std::vector<RldsFeature>& out,
                   int depth = 0) {
  if (depth > 32) throw DataError("features nested more than 32 levels deep at '" + prefix + "'");
  if (!node.is_object()) throw DataError("feature '" + prefix + "' is not an object");
  const std::string cls = node.value("pythonClassName", "");
  if (node.contains("featuresDict")) {
    const auto& features = node.at("featuresDict").at("features");
    if (!features.is_object()) throw DataError("feature '" + prefix + "': featuresDict.features is not an object");
    for (const auto& [name, child] : features.items())
      walk_features(child, prefix.empty() ? name : prefix + "/" + name, out, depth + 1);
    return;
  }
  if (node.contains("sequence")) {  // a Dataset feature (steps): its inner feature, same prefix
    walk_features(node.at("sequence").at("feature"), prefix, out, depth + 1);
    return;
  }
  RldsFeature f;
  f.name = prefix;
  if (node.contains("image")) {
    f.kind = "image";
    const auto& image = node.at("image");
    f.shape = dims(image.value("shape", nlohmann::json::object()), prefix);
    f.dtype = image.value("dtype", "uint8");
    f.encoding = image.value("encodingFormat", "png");
  } else if (node.contains("tensor")) {
    f.kind = cls.find("Scalar") != std::string::npos ? "scalar" : "tensor";
    const auto& tensor = node.at("tensor");
    f.shape = dims(tensor.value("shape", nlohmann::json::object()), prefix);
    f.dtype = tensor.value("dtype", "?");
    f.encoding = tensor.value("encoding", "none");
  } else if (node.contains("text") || cls.find("Text") != std::string::npos) {
    f.kind = "text";
    f.dtype = "string";
  } else {
    f.kind = cls.empty() ? "unknown" : cls.substr(cls.rfind('.') + 1);
  }
  out.push_back(std::move(f));
}

// tfds's template, e.g. "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}".
std::string shard_name(std::string tmpl, const std::string& dataset, const std::string& split,
                       const std::string& format, std::size_t shard, std::size_t shards) {
  auto replace = [&](const std::string& key, const std::string& value) {
    for (auto p = tmpl.find(key); p != std::string::npos; p = tmpl.find(key)) tmpl.replace(p, key.size(), value);
  };
  char xy[32];
  std::snprintf(xy, sizeof xy, "%05zu-of-%05zu", shard, shards);
  replace("{DATASET}", dataset);
  replace("{SPLIT}", split);
  replace("{FILEFORMAT}", format);
  replace("{SHARD_X_OF_Y}", xy);
  return tmpl;
}

}  // namespace

RldsInfo read_rlds_info(const std::string& dir) {
  const std::string info_path = (fs::path(dir) / "dataset_info.json").string();
  if (!fs::exists(info_path))
    throw DataError("'" + dir + "' is not an RLDS dataset version directory (no dataset_info.json)");
  const std::string features_path = (fs::path(dir) / "features.json").string();
  const std::string info = read_file(info_path);
  if (!fs::exists(features_path)) return parse_rlds_info(dir, info, nullptr);
  const std::string features = read_file(features_path);
  return parse_rlds_info(dir, info, &features);
}

RldsInfo parse_rlds_info(const std::string& dir, const std::string& info_text, const std::string* features_text) {
  RldsInfo info;
  info.dir = dir;
  const std::string info_path = (fs::path(dir) / "dataset_info.json").string();
  const nlohmann::json j = parse_json(info_text, info_path);
  try {
    info.name = path_component(j.at("name").get<std::string>(), "name");
    info.version = j.value("version", fs::path(dir).filename().string());
    info.file_format = j.value("fileFormat", "tfrecord");
    for (const auto& s : j.at("splits")) {
      RldsSplit split;
      split.name = path_component(s.at("name").get<std::string>(), "split name");
      const auto& lengths = s.at("shardLengths");
      if (!lengths.is_array()) throw DataError("split '" + split.name + "': shardLengths is not an array");
      for (std::size_t i = 0; i < lengths.size(); ++i)
        split.shard_lengths.push_back(
            count_of(lengths[i], "split '" + split.name + "' shardLengths[" + std::to_string(i) + "]"));
      if (s.contains("numBytes")) split.num_bytes = count_of(s["numBytes"], "split '" + split.name + "' numBytes");
      const std::string tmpl = s.value("filepathTemplate", "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}");
      for (std::size_t i = 0; i < split.shard_lengths.size(); ++i)
        split.files.push_back(
            (fs::path(dir) /
             path_component(shard_name(tmpl, info.name, split.name, info.file_format, i, split.shard_lengths.size()),
                            "split '" + split.name + "': the shard file its filepathTemplate gives,"))
                .string());
      info.splits.push_back(std::move(split));
    }
  } catch (const nlohmann::json::exception& e) {
    throw DataError("'" + info_path + "': " + e.what());
  } catch (const DataError& e) {
    throw DataError("'" + info_path + "': " + e.what());
  }
  if (features_text) {
    const std::string features_path = (fs::path(dir) / "features.json").string();
    const nlohmann::json features = parse_json(*features_text, features_path);
    try {
      walk_features(features, "", info.features);
    } catch (const nlohmann::json::exception& e) {
      throw DataError("'" + features_path + "': " + e.what());
    } catch (const DataError& e) {
      throw DataError("'" + features_path + "': " + e.what());
    }
  }
  return info;
}

void decode_rlds_episode(ExampleRecord& ex, const DatasetSpec& spec, const std::string& camera, bool need_state,
                         Episode& ep) {
  const std::string& where = ex.where();
  // Actions: the spec's parts, concatenated per step.
  int steps = -1;
  std::vector<std::span<const float>> parts;
  for (const ActionPart& part : spec.action) {
    const auto values = ex.floats(part.key);
    if (values.size() % part.size != 0)
      throw DataError(where + ": feature '" + part.key + "' has " + std::to_string(values.size()) +
                      " values, not a multiple of " + std::to_string(part.size));
    const int n = static_cast<int>(values.size() / part.size);
    if (steps >= 0 && n != steps)
      throw DataError(where + ": feature '" + part.key + "' has " + std::to_string(n) + " steps, expected " +
                      std::to_string(steps));
    steps = n;
    parts.push_back(values);
  }
  if (steps <= 0) throw DataError(where + ": episode has no steps");
  ep.actions.assign(steps, Action{});
  std::vector<double> raw_gripper(steps);
  for (int t = 0; t < steps; ++t) {
    int col = 0;
    for (std::size_t p = 0; p < parts.size(); ++p)
      for (int i = 0; i < spec.action[p].size; ++i, ++col) {
        const float v = parts[p][static_cast<std::size_t>(t) * spec.action[p].size + i];
        if (!std::isfinite(v))
          throw DataError(where + ": feature '" + spec.action[p].key + "' step " + std::to_string(t) +
                          " is not finite");
        ep.actions[t][col] = v;
      }
    raw_gripper[t] = ep.actions[t][kGripper];
  }
  const std::vector<double> g = spec.convert_gripper(raw_gripper);
  for (int t = 0; t < steps; ++t) ep.actions[t][kGripper] = g[t];
  spec.scale_actions(ep.actions);

  // End-effector pose.
  ep.states.clear();
  if (!spec.state_key.empty() && ex.has(spec.state_key)) {
    const auto s = ex.floats(spec.state_key);
    if (s.size() != static_cast<std::size_t>(steps) * spec.state_size)
      throw DataError(where + ": feature '" + spec.state_key + "' has " + std::to_string(s.size()) +
                      " values, expected " + std::to_string(steps) + " steps x " + std::to_string(spec.state_size));
    ep.states.resize(steps);
    for (int t = 0; t < steps; ++t) {
      const float* v = s.data() + static_cast<std::size_t>(t) * spec.state_size + spec.state_offset;
      EePose& pose = ep.states[t];
      pose.x = v[0];
      pose.y = v[1];
      pose.z = v[2];
      switch (spec.state_pose) {
        case PoseFormat::kEuler:
          pose.yaw = v[5];
          break;
        case PoseFormat::kQuaternion:
          pose.yaw = yaw_from_quaternion(v[3], v[4], v[5], v[6]);
          break;
        case PoseFormat::kAxisAngle:
          pose.yaw = yaw_from_axis_angle(v[3], v[4], v[5]);
          break;
      }
    }
  } else if (need_state) {
    throw DataError(where + ": missing feature '" + spec.state_key +
                    "' (the end-effector pose that --delta state needs)");
  }

  // Camera images, moved out of the record.
  const std::string image_key = spec.image_prefix + camera;
  auto& images = ex.bytes(image_key);
  if (images.size() != steps)
    throw DataError(where + ": feature '" + image_key + "' has " + std::to_string(images.size()) + " images for " +
                    std::to_string(steps) + " steps");
  ep.camera = camera;
  ep.images.resize(steps);
  for (int t = 0; t < steps; ++t) {
    if (sniff_image(images[t]) == ImageFormat::kUnknown)
      throw DataError(where + ": feature '" + image_key + "' step " + std::to_string(t) +
                      " is not a JPEG or PNG image");
    ep.images[t].swap(*images.Mutable(t));
  }

  // Instruction (per step in RLDS; the first step's).
  auto& text = ex.bytes(spec.instruction_key);
  ep.instruction = text.empty() ? std::string() : text[0];
}

}  // namespace fpc
