#include "data/inspect.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/paths.h"
#include "core/progress.h"
#include "data/dataset_spec.h"
#include "data/example.h"
#include "data/hdf5_episodes.h"
#include "data/lerobot.h"
#include "data/lerobot_module.h"
#include "data/png.h"
#include "data/rlds.h"
#include "data/tfrecord.h"

namespace fpc {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

// A dataset directory with version subdirectories: the newest version that has dataset_info.json.
std::string resolve_rlds_dir(const std::string& path) {
  if (fs::exists(fs::path(path) / "dataset_info.json")) return path;
  std::vector<std::string> versions;
  if (fs::is_directory(path))
    for (const auto& e : fs::directory_iterator(path))
      if (e.is_directory() && fs::exists(e.path() / "dataset_info.json")) versions.push_back(e.path().string());
  if (versions.empty())
    throw DataError("'" + path +
                    "' is neither an RLDS dataset directory (no dataset_info.json), a LeRobot dataset (no "
                    "meta/info.json) nor an HDF5 file");
  std::sort(versions.begin(), versions.end());
  return versions.back();
}

struct Summary {
  std::int64_t episodes = 0, steps = 0, min_steps = -1, max_steps = 0;
  std::map<std::string, std::int64_t> instructions;
  double raw_min = 1e300, raw_max = -1e300, g_min = 1e300, g_max = -1e300;
  std::int64_t keyframes = 0;
  void add(const Episode& ep, const std::vector<double>& raw) {
    ++episodes;
    steps += ep.steps();
    min_steps = min_steps < 0 ? ep.steps() : std::min<std::int64_t>(min_steps, ep.steps());
    max_steps = std::max<std::int64_t>(max_steps, ep.steps());
    instructions[ep.instruction]++;
    for (double r : raw) raw_min = std::min(raw_min, r), raw_max = std::max(raw_max, r);
    for (const Action& a : ep.actions) g_min = std::min(g_min, a.gripper()), g_max = std::max(g_max, a.gripper());
    for (int t = 1; t < ep.steps(); ++t)
      if (std::abs(ep.actions[t].gripper() - ep.actions[t - 1].gripper()) > 0.5) ++keyframes;
  }
  ojson to_json(const DatasetSpec* spec) const {
    ojson j;
    j["episodes"] = episodes;
    j["steps"] = steps;
    j["steps_per_episode"] = {{"min", std::max<std::int64_t>(min_steps, 0)},
                              {"mean", episodes ? double(steps) / episodes : 0.0},
                              {"max", max_steps}};
    ojson ins = ojson::array();
    std::vector<std::pair<std::int64_t, std::string>> sorted;
    for (const auto& [k, v] : instructions) sorted.push_back({-v, k});
    std::sort(sorted.begin(), sorted.end());
    for (const auto& [n, k] : sorted) ins.push_back({{"text", k}, {"episodes", -n}});
    j["instructions"] = ins;
    if (spec) {
      j["gripper"] = {{"spec", spec->name}, {"convention", to_string(spec->gripper)}};
      if (raw_min <= raw_max) {  // HDF5 episodes arrive converted: no raw values to show
        j["gripper"]["raw_min"] = raw_min;
        j["gripper"]["raw_max"] = raw_max;
      }
      if (g_min <= g_max) {  // none when no step was read
        j["gripper"]["g_min"] = g_min;
        j["gripper"]["g_max"] = g_max;
      }
      j["gripper"]["keyframes"] = keyframes;
    }
    return j;
  }
};

ojson inspect_rlds(const std::string& path, const std::string& split_name, const std::string& spec_name) {
  const std::string dir = resolve_rlds_dir(path);
  const RldsInfo info = read_rlds_info(dir);
  ojson j;
  j["kind"] = "rlds";
  j["path"] = dir;
  j["name"] = info.name;
  j["version"] = info.version;
  ojson splits = ojson::array();
  for (const auto& s : info.splits) {
    ojson missing = ojson::array();
    for (const auto& f : s.files)
      if (!fs::exists(f)) missing.push_back(fs::path(f).filename().string());
    splits.push_back({{"name", s.name},
                      {"shards", s.files.size()},
                      {"episodes", s.episodes()},
                      {"bytes", s.num_bytes},
                      {"missing_files", missing}});
  }
  j["splits"] = splits;
  ojson features = ojson::array();
  for (const auto& f : info.features)
    features.push_back(
        {{"name", f.name}, {"kind", f.kind}, {"dtype", f.dtype}, {"shape", f.shape}, {"encoding", f.encoding}});
  j["features"] = features;

  const std::string chosen = spec_name.empty() ? guess_spec(info.name) : spec_name;
  if (info.splits.empty()) return j;
  const RldsSplit& split = split_name.empty() ? info.splits.front() : info.split(split_name);
  std::optional<DatasetSpec> spec;
  if (!chosen.empty()) spec = load_dataset_spec(chosen);
  Summary summary;
  ExampleRecord example;
  for (const auto& file : split.files) {
    if (!fs::exists(file)) continue;
    TFRecordReader reader(file);
    std::string_view bytes;
    while (reader.next(bytes)) {
      example.parse(bytes, "'" + file + "' record " + std::to_string(reader.record_index()));
      if (!spec) {
        ++summary.episodes;
        continue;
      }
      Episode ep;
      const auto& gripper_part = spec->action.back();
      const auto raw_values = example.floats(gripper_part.key);
      std::vector<double> raw;
      for (std::size_t i = gripper_part.size - 1; i < raw_values.size(); i += gripper_part.size)
        raw.push_back(raw_values[i]);
      decode_rlds_episode(example, *spec, spec->camera, false, ep);
      ep.instruction = ep.instruction.empty() ? "(none)" : ep.instruction;
      summary.add(ep, raw);
    }
  }
  j["read"] = summary.to_json(spec ? &*spec : nullptr);
  j["read"]["split"] = split.name;
  return j;
}

ojson inspect_hdf5(const std::string& path, const std::string& spec_name) {
  const DatasetSpec spec = load_dataset_spec(spec_name.empty() ? "libero" : spec_name);
  ojson j;
  j["kind"] = "hdf5";
  j["path"] = path;
  j["name"] = fs::path(path).stem().string();
  j["demos"] = count_hdf5_demos(path);
  Summary summary;
  for_each_hdf5_episode(
      path, spec, spec.hdf5_camera, false, "", [](std::int64_t) { return true; },
      [&](Episode& ep) {
        std::vector<double> raw;  // the converted value is what matters for HDF5
        summary.add(ep, raw);
      },
      [](std::int64_t, const std::string& why) { throw DataError(why); });
  j["read"] = summary.to_json(&spec);
  return j;
}

// A LeRobot dataset: its meta, which episodes are present, each video's codec and frame count
// against meta/, and (when its actions are 7-D) what the spec reads from every present episode.
ojson inspect_lerobot(const std::string& path, const std::string& spec_name, const InspectOptions& options) {
  const LeRobotInfo info = read_lerobot_info(path);
  std::vector<std::int64_t> chosen;
  if (!options.episodes.empty()) chosen = parse_episode_list(options.episodes);
  auto wanted = [&](std::int64_t e) { return chosen.empty() || std::binary_search(chosen.begin(), chosen.end(), e); };
  ojson j;
  j["kind"] = "lerobot";
  j["path"] = info.dir;
  j["name"] = fs::path(info.dir).filename().string();
  j["version"] = info.version;
  j["robot_type"] = info.robot_type;
  j["fps"] = info.fps;
  j["total_episodes"] = info.total_episodes;
  j["total_frames"] = info.total_frames;
  j["tasks"] = info.tasks.size();
  ojson features = ojson::array();
  for (const auto& f : info.features)
    features.push_back({{"name", f.name}, {"dtype", f.dtype}, {"shape", f.shape}, {"codec", f.codec}});
  j["features"] = features;
  ojson present = ojson::array(), absent = ojson::array();
  std::int64_t present_frames = 0;
  ojson video_problems = ojson::array();
  ojson videos = ojson::object();
  for (const auto& ep : info.episodes) {
    if (!wanted(ep.index)) continue;
    const auto missing = info.absent_files(ep);
    if (!missing.empty()) {
      absent.push_back({{"episode", ep.index}, {"files", missing}});
      continue;
    }
    present.push_back(ep.index);
    present_frames += ep.length;
    for (const auto& f : info.features) {
      if (f.dtype != "video") continue;
      const std::string file = info.video_file(ep, f.name);
      try {
        const VideoInfo v = lerobot_probe_video(file);
        ojson& summary = videos[f.name];
        summary["codec"] = v.codec;
        summary["width"] = v.width;
        summary["height"] = v.height;
        if (!summary.contains("paths")) summary["paths"] = ojson::array();
        if (std::find(summary["paths"].begin(), summary["paths"].end(), file) == summary["paths"].end())
          summary["paths"].push_back(file);
        summary["files"] = summary["paths"].size();
        const std::string name = fs::path(file).lexically_relative(info.dir).string();
        if (const std::string why = lerobot_video_mismatch(&f, v); !why.empty())
          video_problems.push_back(name + ": " + why);
        if (!info.v3() && v.frames > 0 && v.frames < ep.length)
          video_problems.push_back(name + ": " + std::to_string(v.frames) + " frames for episode " +
                                   std::to_string(ep.index) + "'s " + std::to_string(ep.length));
      } catch (const DataError& e) {
        video_problems.push_back(e.what());
      }
    }
  }
  j["episodes"] = {{"in_meta", info.episodes.size()},
                   {"present", present.size()},
                   {"present_frames", present_frames},
                   {"present_indices", present},
                   {"absent", absent.size()}};
  if (!absent.empty()) {
    ojson first = ojson::array();
    for (std::size_t i = 0; i < absent.size() && i < 5; ++i) first.push_back(absent[i]);
    j["episodes"]["absent_first"] = first;
  }
  if (!options.frames_out.empty()) {  // every PNG lands in DIR/<feature>/: none of them in the dataset
    for (const auto& f : info.features)
      if (f.dtype == "video" && is_within(fs::path(options.frames_out) / f.name, info.dir))
        throw std::invalid_argument("inspect: --frames-out '" + options.frames_out + "' would write " + f.name +
                                    "'s frames inside the dataset '" + info.dir + "'; write them somewhere else");
  }
  if (options.decode || !options.frames_out.empty()) {
    ojson decoded = ojson::object();
    Progress progress("inspect decode", "episodes", static_cast<std::int64_t>(present.size()));
    std::int64_t done = 0;
    for (const auto& ep : info.episodes) {
      if (!wanted(ep.index) || !info.absent_files(ep).empty()) continue;
      std::vector<double> times;
      try {
        times = lerobot_timestamps(info, ep);
      } catch (const DataError& e) {
        video_problems.push_back(e.what());
        continue;
      }
      for (const auto& f : info.features) {
        if (f.dtype != "video") continue;
        ojson& d = decoded[f.name];
        if (d.is_null()) d = {{"episodes", 0}, {"frames", 0}};
        try {
          char dir[64];
          std::snprintf(dir, sizeof dir, "episode_%06lld", static_cast<long long>(ep.index));
          decode_lerobot_video(info, ep, f.name, times, [&](std::size_t r, const std::uint8_t* rgb, int w, int h) {
            d["frames"] = d.value("frames", 0) + 1;
            if (options.frames_out.empty()) return;
            char name[64];
            std::snprintf(name, sizeof name, "frame_%06zu.png", r);
            write_file_atomic((fs::path(options.frames_out) / f.name / dir / name).string(), encode_png(rgb, w, h, 1));
          });
          d["episodes"] = d.value("episodes", 0) + 1;
        } catch (const DataError& e) {
          video_problems.push_back(e.what());
        }
      }
      progress.update(++done);
    }
    progress.finish();
    j["decoded"] = decoded;
  }
  for (auto& [name, v] : videos.items()) v.erase("paths");
  j["videos"] = videos;
  j["video_problems"] = video_problems;
  const DatasetSpec spec = load_dataset_spec(spec_name.empty() ? "lerobot" : spec_name);
  const std::string problem = lerobot_action_problem(info, spec);
  if (!problem.empty()) {
    j["gen_data"] = "refused: " + problem;
    return j;
  }
  Summary summary;
  for_each_lerobot_episode(
      info, spec, "", false, wanted, [&](Episode& ep) { summary.add(ep, {}); },
      [](std::int64_t, const std::string& why) { throw DataError(why); },
      [](std::int64_t, const std::vector<std::string>&) {});
  j["read"] = summary.to_json(&spec);
  return j;
}

}  // namespace

ojson inspect_dataset(const std::string& path, const std::string& split, const std::string& spec,
                      const InspectOptions& options) {
  if (!fs::exists(path)) throw DataError("'" + path + "' does not exist");
  if (fs::is_regular_file(path)) {
    if (is_hdf5_file(path)) return inspect_hdf5(path, spec);
    throw DataError("'" + path + "' is a file but not HDF5; give the RLDS dataset directory instead");
  }
  if (is_lerobot_dir(path)) return inspect_lerobot(path, spec, options);
  if (options.decode || !options.frames_out.empty() || !options.episodes.empty())
    throw std::invalid_argument("inspect: --decode, --frames-out and --episodes are for LeRobot datasets");
  return inspect_rlds(path, split, spec);
}

namespace {

std::string format_read(const ojson& d);

std::string format_lerobot(const ojson& r) {
  std::ostringstream o;
  o << "LeRobot dataset " << r["name"].get<std::string>() << " " << r["version"].get<std::string>();
  if (!r["robot_type"].get<std::string>().empty()) o << " (" << r["robot_type"].get<std::string>() << ")";
  o << "\n  path: " << r["path"].get<std::string>() << "\n";
  const auto& e = r["episodes"];
  o << "  " << r["total_episodes"] << " episodes, " << r["total_frames"] << " frames at " << r["fps"] << " fps, "
    << r["tasks"] << " task(s); present here: " << e["present"] << " episodes (" << e["present_frames"] << " frames)";
  if (e["absent"].get<std::int64_t>() > 0) {
    o << ", absent: " << e["absent"];
    std::string first;
    for (const auto& a : e["absent_first"])
      first += (first.empty() ? "" : ", ") + std::to_string(a["episode"].get<std::int64_t>());
    o << " (first: " << first << (e["absent"].get<std::int64_t>() > 5 ? ", ..." : "") << ")";
  }
  o << "\n  features:\n";
  for (const auto& f : r["features"]) {
    std::string shape;
    for (const auto& d : f["shape"]) shape += (shape.empty() ? "" : "x") + std::to_string(d.get<std::int64_t>());
    std::string extra;
    if (r["videos"].contains(f["name"].get<std::string>())) {
      const auto& v = r["videos"][f["name"].get<std::string>()];
      extra = " " + v["codec"].get<std::string>() + " " + std::to_string(v["width"].get<int>()) + "x" +
              std::to_string(v["height"].get<int>()) + ", " + std::to_string(v["files"].get<int>()) + " file(s) read";
    }
    char line[320];
    std::snprintf(line, sizeof line, "    %-42s %-8s %s%s\n", f["name"].get<std::string>().c_str(),
                  f["dtype"].get<std::string>().c_str(), shape.empty() ? "scalar" : ("[" + shape + "]").c_str(),
                  extra.c_str());
    o << line;
  }
  if (r.contains("decoded"))
    for (const auto& [name, d] : r["decoded"].items())
      o << "  decoded " << name << ": " << d.value("frames", 0) << " frames of " << d.value("episodes", 0)
        << " episode(s), each at its row's timestamp\n";
  for (const auto& p : r["video_problems"]) o << "  VIDEO PROBLEM: " << p.get<std::string>() << "\n";
  if (r.contains("gen_data")) o << "  gen-data: " << r["gen_data"].get<std::string>() << "\n";
  if (r.contains("read")) o << format_read(r["read"]);
  return o.str();
}

}  // namespace

std::string format_inspection(const ojson& r) {
  std::ostringstream o;
  if (r["kind"] == "lerobot") return format_lerobot(r);
  o << (r["kind"] == "rlds" ? "RLDS dataset " : "HDF5 file ") << r["name"].get<std::string>();
  if (r.contains("version")) o << " " << r["version"].get<std::string>();
  o << "\n  path: " << r["path"].get<std::string>() << "\n";
  if (r.contains("splits")) {
    for (const auto& s : r["splits"]) {
      o << "  split " << s["name"].get<std::string>() << ": " << s["episodes"] << " episodes in " << s["shards"]
        << " shard(s), " << s["bytes"] << " bytes";
      if (!s["missing_files"].empty()) o << "  MISSING: " << s["missing_files"].size() << " shard file(s)";
      o << "\n";
    }
    o << "  features:\n";
    for (const auto& f : r["features"]) {
      std::string shape;
      for (const auto& d : f["shape"]) shape += (shape.empty() ? "" : "x") + std::to_string(d.get<std::int64_t>());
      char line[256];
      std::snprintf(
          line, sizeof line, "    %-42s %-7s %-8s %s%s\n", f["name"].get<std::string>().c_str(),
          f["kind"].get<std::string>().c_str(), f["dtype"].get<std::string>().c_str(),
          shape.empty() ? "scalar" : ("[" + shape + "]").c_str(),
          f["encoding"] == "jpeg" || f["encoding"] == "png" ? (" " + f["encoding"].get<std::string>()).c_str() : "");
      o << line;
    }
  } else {
    o << "  demos: " << r["demos"] << "\n";
  }
  if (r.contains("read")) o << format_read(r["read"]);
  return o.str();
}

namespace {

std::string format_read(const ojson& d) {
  std::ostringstream o;
  o << "  read" << (d.contains("split") ? " (split " + d["split"].get<std::string>() + ")" : "") << ": "
    << d["episodes"] << " episodes";
  if (d.contains("steps") && d["episodes"].get<std::int64_t>() > 0) {
    char line[160];
    std::snprintf(line, sizeof line, ", %lld steps (per episode min %lld, mean %.1f, max %lld)",
                  static_cast<long long>(d["steps"].get<std::int64_t>()),
                  static_cast<long long>(d["steps_per_episode"]["min"].get<std::int64_t>()),
                  d["steps_per_episode"]["mean"].get<double>(),
                  static_cast<long long>(d["steps_per_episode"]["max"].get<std::int64_t>()));
    o << line;
  }
  o << "\n";
  if (d.contains("instructions")) {
    o << "  instructions (" << d["instructions"].size() << " distinct):\n";
    for (const auto& i : d["instructions"])
      o << "    " << i["episodes"] << "x  " << i["text"].get<std::string>() << "\n";
  }
  if (d.contains("gripper")) {
    const auto& g = d["gripper"];
    char raw[96] = "";
    if (g.contains("raw_min"))
      std::snprintf(raw, sizeof raw, "raw [%.3g, %.3g] -> ", g["raw_min"].get<double>(), g["raw_max"].get<double>());
    char range[96] = "no steps read";
    if (g.contains("g_min"))
      std::snprintf(range, sizeof range, "g [%.3g, %.3g] (1 = closed)", g["g_min"].get<double>(),
                    g["g_max"].get<double>());
    char line[384];
    std::snprintf(line, sizeof line, "  gripper (spec %s, %s): %s%s; %lld keyframes (|dg| > 0.5)\n",
                  g["spec"].get<std::string>().c_str(), g["convention"].get<std::string>().c_str(), raw, range,
                  static_cast<long long>(g["keyframes"].get<std::int64_t>()));
    o << line;
  }
  return o.str();
}

}  // namespace

}  // namespace fpc
