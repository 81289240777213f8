// LeRobot's meta/: info.json (features, sizes, path templates), the tasks and the episodes, read
// within what info.json declares, and the files an episode names (see data/lerobot.h).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <sstream>
#include <tuple>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json_limits.h"
#include "core/paths.h"
#include "core/strings.h"
#include "data/lerobot.h"
#include "data/lerobot_query.h"

namespace fpc {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr std::int64_t kMaxEpisodeFrames = 1000000;
constexpr std::int64_t kMaxEpisodes = kMaxLeRobotEpisodes;
// A path template's number width ({episode_index:06d}); LeRobot's are 03d and 06d.
constexpr int kMaxTemplateWidth = 32;
// A line of meta/episodes.jsonl or tasks.jsonl, as much as fpc allows for each one declared.
constexpr std::uintmax_t kMetaLineBytes = 16384;
constexpr std::uintmax_t kMaxInfoBytes = std::uintmax_t{16} << 20;

// Python's str.format for the templates LeRobot writes: {name} and {name:03d}.
std::string format_template(const std::string& tpl, const std::map<std::string, std::string>& text,
                            const std::map<std::string, std::int64_t>& numbers, const std::string& where) {
  std::string out;
  for (std::size_t i = 0; i < tpl.size(); ++i) {
    if (tpl[i] != '{') {
      out += tpl[i];
      continue;
    }
    const std::size_t close = tpl.find('}', i);
    if (close == std::string::npos)
      throw DataError(where + ": unclosed '{' in path template '" + truncate(tpl, 200) + "'");
    std::string field = tpl.substr(i + 1, close - i - 1), fmt;
    if (const std::size_t colon = field.find(':'); colon != std::string::npos) {
      fmt = field.substr(colon + 1);
      field = field.substr(0, colon);
    }
    if (auto it = text.find(field); it != text.end()) {
      out += it->second;
    } else if (auto nt = numbers.find(field); nt != numbers.end()) {
      int width = 0;
      if (!fmt.empty()) {
        const std::string digits = fmt.size() >= 2 ? fmt.substr(1, fmt.size() - 2) : "";
        const bool ok = fmt.back() == 'd' && fmt[0] == '0' && fmt.size() <= 5 &&
                        digits.find_first_not_of("0123456789") == std::string::npos;
        if (ok && !digits.empty()) width = std::stoi(digits);
        if (!ok || width > kMaxTemplateWidth)
          throw DataError(where + ": path template '" + truncate(tpl, 200) + "': format '" + truncate(fmt, 40) +
                          "' (expected like 03d, at most " + std::to_string(kMaxTemplateWidth) + " digits)");
      }
      std::string digits = std::to_string(nt->second);
      if (static_cast<int>(digits.size()) < width) digits.insert(0, width - digits.size(), '0');
      out += digits;
    } else {
      throw DataError(where + ": path template '" + truncate(tpl, 200) + "' names '{" + truncate(field, 40) +
                      "}', which fpc does not know");
    }
    i = close;
  }
  // A dataset names only its own files: never an absolute path, never one that climbs out.
  if (!stays_inside(fs::path(out)))
    throw DataError(where + ": path template '" + truncate(tpl, 200) + "' gives '" + truncate(out, 200) +
                    "', which is not a path inside the dataset (absolute, empty, or with '..')");
  return out;
}

template <class J>
std::int64_t int_of(const J& j, const char* field, const std::string& where) {
  if (!j.contains(field) || !j[field].is_number_integer() ||
      (j[field].is_number_unsigned() && j[field].template get<std::uint64_t>() > std::uint64_t{INT64_MAX}))
    throw DataError(where + ": field '" + field + "' is missing or not an integer");
  return j[field].template get<std::int64_t>();
}

// A file of meta/, read whole once it is known to be at most `most` bytes (`why` says whence).
std::string read_meta_file(const std::string& file, std::uintmax_t most, const std::string& why) {
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (!ec && size > most)
    throw DataError("'" + file + "': " + std::to_string(size) + " bytes, more than " + why + " (" +
                    std::to_string(most) + " bytes)");
  return read_file(file);
}

// A JSON-lines file of meta/ with `declared` lines: at most kMetaLineBytes a line (1 MB in all at least).
std::string read_meta_lines(const std::string& file, std::int64_t declared, const std::string& info_field) {
  const std::uintmax_t most =
      std::max<std::uintmax_t>(std::uintmax_t{1} << 20, (static_cast<std::uintmax_t>(declared) + 1) * kMetaLineBytes);
  return read_meta_file(file, most, "meta/info.json's " + info_field + " allows");
}

// Calls use(line's JSON, "'FILE' line N") for each non-blank line of a JSON-lines text.
void for_each_json_line(std::string_view text, const std::string& file,
                        const std::function<void(const json&, const std::string&)>& use) {
  std::istringstream in{std::string(text)};
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = "'" + file + "' line " + std::to_string(n);
    json j;
    try {
      j = parse_json_bounded(line, where);
    } catch (const std::runtime_error& e) {
      throw DataError(e.what());
    }
    use(j, where);
  }
}

// More rows than info.json declares: refused before they are read, so that a lying metadata
// file costs no more than the dataset it claims to be.
void check_declared(std::int64_t rows, std::int64_t declared, const std::string& what, const std::string& where,
                    const std::string& info_field) {
  if (rows > declared)
    throw DataError(where + ": more " + what + " than meta/info.json's " + info_field + " declares (" +
                    std::to_string(declared) + ")");
}

// What info.json declares the rest of meta/ holds (kMaxEpisodes where it declares nothing).
struct Declared {
  std::int64_t episodes = kMaxEpisodes, tasks = kMaxEpisodes;
  bool frames = false;  // total_frames given
};

void parse_tasks_jsonl(LeRobotInfo& info, std::string_view text, const std::string& file, std::int64_t declared) {
  std::int64_t rows = 0;
  for_each_json_line(text, file, [&](const json& j, const std::string& where) {
    check_declared(++rows, declared, "tasks", where, "total_tasks");
    if (!j.contains("task") || !j["task"].is_string()) throw DataError(where + ": field 'task' is missing or not text");
    const std::int64_t index = int_of(j, "task_index", where);
    if (index < 0) throw DataError(where + ": task_index " + std::to_string(index) + " is negative");
    info.tasks[index] = j["task"].get<std::string>();
  });
}

void read_tasks(LeRobotInfo& info, std::int64_t declared) {
  const fs::path dir(info.dir);
  if (fs::exists(dir / "meta/tasks.jsonl")) {
    const std::string file = (dir / "meta/tasks.jsonl").string();
    parse_tasks_jsonl(info, read_meta_lines(file, declared, "total_tasks"), file, declared);
  } else if (fs::exists(dir / "meta/tasks.parquet")) {
    const std::string file = (dir / "meta/tasks.parquet").string();
    const std::string where = "'" + file + "'";
    const auto columns = parquet_columns(file, where);
    std::string text;  // pandas writes the task text as the index column
    for (const char* c : {"task", "__index_level_0__"})
      if (columns.count(c)) {
        text = c;
        break;
      }
    if (text.empty() || !columns.count("task_index"))
      throw DataError(where + ": expected columns task_index and task (or pandas' __index_level_0__)");
    check_declared(parquet_rows(file, "", where), declared, "tasks", where, "total_tasks");
    QueryTable t;
    lerobot_query("SELECT CAST(task_index AS DOUBLE) AS i, CAST(" + sql_ident(text) +
                      " AS VARCHAR) AS t FROM read_parquet(" + sql_literal(file) + ")",
                  t, where);
    for (std::int64_t r = 0; r < t.rows; ++r) {
      if (!t.columns[0].valid[r] || !t.columns[1].valid[r])
        throw DataError(where + " row " + std::to_string(r) + ": task_index or task is NULL");
      info.tasks[index_of(t.columns[0].numbers[r], where + " row " + std::to_string(r), "task_index")] =
          t.columns[1].texts[r];
    }
  } else {
    throw DataError("'" + info.dir + "': neither meta/tasks.jsonl nor meta/tasks.parquet");
  }
}

void parse_episodes_jsonl(LeRobotInfo& info, std::string_view text, const std::string& file, std::int64_t declared) {
  std::int64_t rows = 0;
  for_each_json_line(text, file, [&](const json& j, const std::string& where) {
    check_declared(++rows, declared, "episodes", where, "total_episodes");
    LeRobotEpisodeMeta ep;
    ep.index = int_of(j, "episode_index", where);
    ep.length = int_of(j, "length", where);
    if (ep.index < 0 || ep.length < 0 || ep.length > kMaxEpisodeFrames)
      throw DataError(where + ": episode_index " + std::to_string(ep.index) + " / length " + std::to_string(ep.length) +
                      " out of range");
    if (j.contains("tasks") && j["tasks"].is_array())
      for (const auto& t : j["tasks"])
        if (t.is_string()) ep.tasks.push_back(t.get<std::string>());
    ep.chunk = ep.index / std::max<std::int64_t>(1, info.chunks_size);
    for (const auto& f : info.features)
      if (f.dtype == "video") ep.videos[f.name] = {ep.chunk, ep.index, 0.0};
    info.episodes.push_back(std::move(ep));
  });
}

void read_episodes_v2(LeRobotInfo& info, std::int64_t declared) {
  const std::string file = (fs::path(info.dir) / "meta/episodes.jsonl").string();
  parse_episodes_jsonl(info, read_meta_lines(file, declared, "total_episodes"), file, declared);
}

void read_episodes_v3(LeRobotInfo& info, std::int64_t declared) {
  const fs::path dir = fs::path(info.dir) / "meta/episodes";
  std::vector<std::string> files;
  if (fs::is_directory(dir))
    for (const auto& e : fs::recursive_directory_iterator(dir))
      if (e.is_regular_file() && e.path().extension() == ".parquet") files.push_back(e.path().string());
  if (files.empty())
    throw DataError("'" + dir.string() + "': no episode parquet files (meta/episodes/chunk-*/file-*.parquet)");
  std::sort(files.begin(), files.end());
  std::int64_t rows = 0;
  for (const std::string& file : files) {
    const std::string where = "'" + file + "'";
    rows += parquet_rows(file, "", where);
    check_declared(rows, declared, "episodes (" + std::to_string(rows) + " up to this file)", where, "total_episodes");
    const auto columns = parquet_columns(file, where);
    for (const char* c :
         {"episode_index", "length", "data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index"})
      if (!columns.count(c)) throw DataError(where + ": no column '" + std::string(c) + "'");
    std::string sql = "SELECT CAST(episode_index AS DOUBLE), CAST(length AS DOUBLE), " +
                      std::string(columns.count("tasks") ? "CAST(to_json(tasks) AS VARCHAR)" : "''") +
                      ", CAST(\"data/chunk_index\" AS DOUBLE), CAST(\"data/file_index\" AS DOUBLE), "
                      "CAST(dataset_from_index AS DOUBLE), CAST(dataset_to_index AS DOUBLE)";
    std::vector<std::string> videos;
    std::vector<std::string> fields = {"episode_index",    "length",          "tasks",
                                       "data/chunk_index", "data/file_index", "dataset_from_index",
                                       "dataset_to_index"};  // the selected columns' names, for errors
    for (const auto& f : info.features)
      if (f.dtype == "video") {
        const std::string p = "videos/" + f.name + "/";
        for (const char* c : {"chunk_index", "file_index", "from_timestamp"}) fields.push_back(p + c);
        for (const char* c : {"chunk_index", "file_index", "from_timestamp"})
          if (!columns.count(p + c)) throw DataError(where + ": no column '" + p + c + "' for video feature " + f.name);
        sql += ", CAST(" + sql_ident(p + "chunk_index") + " AS DOUBLE), CAST(" + sql_ident(p + "file_index") +
               " AS DOUBLE), CAST(" + sql_ident(p + "from_timestamp") + " AS DOUBLE)";
        videos.push_back(f.name);
      }
    QueryTable t;
    lerobot_query(sql + " FROM read_parquet(" + sql_literal(file) + ")", t, where);
    for (std::int64_t r = 0; r < t.rows; ++r) {
      const std::string row = where + " row " + std::to_string(r);
      for (std::size_t c = 0; c < t.columns.size(); ++c)
        if (!t.columns[c].valid[r]) throw DataError(row + ": " + fields[c] + " is NULL");
      LeRobotEpisodeMeta ep;
      auto num = [&](std::size_t c) { return index_of(t.columns[c].numbers[r], row, fields[c]); };
      ep.index = num(0);
      ep.length = num(1);
      if (ep.length > kMaxEpisodeFrames)
        throw DataError(row + ": length " + std::to_string(ep.length) + " is more than " +
                        std::to_string(kMaxEpisodeFrames) + " frames");
      if (!t.columns[2].texts[r].empty()) {
        json tasks;
        try {
          tasks = parse_json_bounded(t.columns[2].texts[r], row + " tasks");
        } catch (const std::runtime_error& e) {
          throw DataError(e.what());
        }
        if (tasks.is_array())
          for (const auto& s : tasks)
            if (s.is_string()) ep.tasks.push_back(s.get<std::string>());
      }
      ep.chunk = num(3);
      ep.file = num(4);
      ep.from_index = num(5);
      ep.to_index = num(6);
      if (ep.to_index - ep.from_index != ep.length)
        throw DataError(row + ": dataset_from_index " + std::to_string(ep.from_index) + " to dataset_to_index " +
                        std::to_string(ep.to_index) + " is not the episode's length " + std::to_string(ep.length));
      for (std::size_t v = 0; v < videos.size(); ++v) {
        const double from = t.columns[9 + 3 * v].numbers[r];
        if (!(from >= 0) || !std::isfinite(from))
          throw DataError(row + ": videos/" + videos[v] + "/from_timestamp is " + std::to_string(from) +
                          ", not a time from 0 s");
        ep.videos[videos[v]] = {num(7 + 3 * v), num(8 + 3 * v), from};
      }
      info.episodes.push_back(std::move(ep));
    }
  }
}

}  // namespace

const LeRobotFeature* LeRobotInfo::feature(const std::string& name) const {
  for (const auto& f : features)
    if (f.name == name) return &f;
  return nullptr;
}

std::string LeRobotInfo::data_file(const LeRobotEpisodeMeta& ep) const {
  const std::string where = "'" + dir + "/meta/info.json' data_path";
  const std::map<std::string, std::int64_t> n = {{"episode_chunk", ep.chunk},
                                                 {"episode_index", ep.index},
                                                 {"chunk_index", ep.chunk},
                                                 {"file_index", ep.file},
                                                 {"total_episodes", total_episodes}};
  return (fs::path(dir) / format_template(data_path, {}, n, where)).string();
}

std::string LeRobotInfo::video_file(const LeRobotEpisodeMeta& ep, const std::string& key) const {
  const std::string where = "'" + dir + "/meta/info.json' video_path";
  if (video_path.empty()) throw DataError(where + ": the dataset has video features but no video_path");
  const auto it = ep.videos.find(key);
  const LeRobotVideoPlace place = it == ep.videos.end() ? LeRobotVideoPlace{ep.chunk, ep.index, 0.0} : it->second;
  const std::map<std::string, std::int64_t> n = {{"episode_chunk", v3() ? place.chunk : ep.chunk},
                                                 {"episode_index", ep.index},
                                                 {"chunk_index", place.chunk},
                                                 {"file_index", place.file},
                                                 {"total_episodes", total_episodes}};
  return (fs::path(dir) / format_template(video_path, {{"video_key", key}}, n, where)).string();
}

std::vector<std::string> LeRobotInfo::absent_files(const LeRobotEpisodeMeta& ep, const std::string& camera) const {
  std::vector<std::string> absent;
  auto check = [&](const std::string& f) {
    std::error_code ec;
    if (fs::is_regular_file(f, ec)) return;
    std::string name = fs::path(f).lexically_relative(dir).string();
    if (ec && ec != std::errc::no_such_file_or_directory) name += " (" + ec.message() + ")";  // a symlink loop
    absent.push_back(name);
  };
  check(data_file(ep));
  for (const auto& f : features)
    if (f.dtype == "video" && (camera.empty() || camera == f.name)) check(video_file(ep, f.name));
  return absent;
}

bool is_lerobot_dir(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(fs::path(path) / "meta" / "info.json", ec);
}

namespace {

// meta/info.json's text into `info` (all but the tasks and episodes), and what it declares.
Declared parse_info_json(LeRobotInfo& info, std::string_view text) {
  const std::string file = info.dir + "/meta/info.json";
  const std::string where = "'" + file + "'";
  Declared declared;
  nlohmann::ordered_json j;
  try {
    j = parse_ordered_json_bounded(text, where);
  } catch (const std::runtime_error& e) {
    throw DataError(e.what());
  }
  if (!j.is_object()) throw DataError(where + ": not a JSON object");
  if (!j.contains("codebase_version") || !j["codebase_version"].is_string())
    throw DataError(where + ": field 'codebase_version' is missing or not text");
  info.version = j["codebase_version"].get<std::string>();
  if (info.version != "v2.0" && info.version != "v2.1" && info.version != "v3.0")
    throw DataError(where + ": codebase_version '" + info.version + "' (fpc reads v2.0, v2.1 and v3.0)");
  if (!j.contains("fps") || !j["fps"].is_number() || !(j["fps"].get<double>() > 0))
    throw DataError(where + ": field 'fps' is missing or not a positive number");
  info.fps = j["fps"].get<double>();
  info.robot_type = j.contains("robot_type") && j["robot_type"].is_string() ? j["robot_type"].get<std::string>() : "";
  // The declared sizes bound what the rest of meta/ may hold.
  declared.frames = j.contains("total_frames");
  for (const auto& [field, out, limit] : {std::tuple<const char*, std::int64_t*, std::int64_t*>{
                                              "total_episodes", &info.total_episodes, &declared.episodes},
                                          {"total_frames", &info.total_frames, nullptr},
                                          {"total_tasks", &info.total_tasks, &declared.tasks},
                                          {"chunks_size", &info.chunks_size, nullptr}})
    if (j.contains(field)) {
      *out = int_of(j, field, where);
      if (*out < 0) throw DataError(where + ": field '" + field + "' is " + std::to_string(*out) + ", negative");
      if (limit) {
        if (*out > kMaxEpisodes)
          throw DataError(where + ": field '" + field + "' is " + std::to_string(*out) + ", more than fpc reads (" +
                          std::to_string(kMaxEpisodes) + ")");
        *limit = *out;
      }
    }
  if (info.chunks_size < 1) throw DataError(where + ": field 'chunks_size' must be at least 1");
  if (!j.contains("data_path") || !j["data_path"].is_string())
    throw DataError(where + ": field 'data_path' is missing or not text");
  info.data_path = j["data_path"].get<std::string>();
  if (j.contains("video_path") && j["video_path"].is_string()) info.video_path = j["video_path"].get<std::string>();
  if (!j.contains("features") || !j["features"].is_object())
    throw DataError(where + ": field 'features' is missing or not an object");
  for (const auto& [name, f] : j["features"].items()) {
    const std::string fw = where + " features." + truncate(name, 200);
    if (!f.is_object() || !f.contains("dtype") || !f["dtype"].is_string()) throw DataError(fw + ": no 'dtype'");
    LeRobotFeature feat;
    feat.name = name;
    feat.dtype = f["dtype"].get<std::string>();
    // A camera's name is a folder in video_path (videos/{video_key}/...) and in fpc's outputs.
    if ((feat.dtype == "video" || feat.dtype == "image") && !is_path_component(name))
      throw DataError(fw + ": a " + feat.dtype + " feature's name must be a single file name (" + kPathComponentRule +
                      "): it names a folder of the dataset's videos and of fpc's outputs");
    if (f.contains("shape") && f["shape"].is_array())
      for (const auto& d : f["shape"]) {
        if (!d.is_number_integer()) throw DataError(fw + ": 'shape' holds " + d.dump() + ", not an integer");
        feat.shape.push_back(d.get<std::int64_t>());
      }
    if (f.contains("names")) feat.names = json::parse(f["names"].dump());
    for (const char* k : {"info", "video_info"}) {
      if (!f.contains(k) || !f[k].is_object()) continue;
      const auto& vi = f[k];
      if (vi.contains("video.codec") && vi["video.codec"].is_string())
        feat.codec = vi["video.codec"].get<std::string>();
      auto side = [&](const char* key) {
        return vi.contains(key) && vi[key].is_number_integer() && vi[key].template get<std::int64_t>() > 0 &&
                       vi[key].template get<std::int64_t>() <= 32768
                   ? static_cast<int>(vi[key].template get<std::int64_t>())
                   : 0;
      };
      if (side("video.width") && side("video.height"))
        feat.width = side("video.width"), feat.height = side("video.height");
    }
    if (feat.dtype == "video" && !feat.width && feat.shape.size() == 3) {  // [h, w, c] as LeRobot writes, or [c, h, w]
      int h = 0, w = 0;
      if (feat.names.is_array() && feat.names.size() == 3)
        for (std::size_t d = 0; d < 3; ++d) {
          const std::string n = feat.names[d].is_string() ? feat.names[d].get<std::string>() : "";
          if (n == "height") h = static_cast<int>(std::clamp<std::int64_t>(feat.shape[d], 0, 32768));
          if (n == "width") w = static_cast<int>(std::clamp<std::int64_t>(feat.shape[d], 0, 32768));
        }
      if (h > 0 && w > 0) feat.width = w, feat.height = h;
    }
    info.features.push_back(std::move(feat));
  }
  // The path templates, checked once with the first episode's numbers: a dataset names its own files only.
  {
    LeRobotEpisodeMeta first;
    (void)info.data_file(first);
    for (const auto& f : info.features)
      if (f.dtype == "video" && !info.video_path.empty()) {
        (void)info.video_file(first, f.name);
        break;
      }
  }
  return declared;
}

// The episodes in index order, each once, their lengths within the declared total_frames.
void check_episodes(LeRobotInfo& info, const Declared& declared) {
  std::sort(info.episodes.begin(), info.episodes.end(),
            [](const LeRobotEpisodeMeta& a, const LeRobotEpisodeMeta& b) { return a.index < b.index; });
  if (declared.frames) {
    std::int64_t frames = 0;
    for (const auto& ep : info.episodes) frames += ep.length;  // each at most kMaxEpisodeFrames: no overflow
    if (frames > info.total_frames)
      throw DataError("'" + info.dir + "/meta': the episodes' lengths add up to " + std::to_string(frames) +
                      " frames, but meta/info.json's total_frames is " + std::to_string(info.total_frames));
  }
  for (std::size_t i = 1; i < info.episodes.size(); ++i)
    if (info.episodes[i].index == info.episodes[i - 1].index)
      throw DataError("'" + info.dir + "/meta': episode_index " + std::to_string(info.episodes[i].index) +
                      " appears twice");
}

std::string dataset_dir(const std::string& dir) {
  std::string d = fs::path(dir).lexically_normal().string();
  if (d.size() > 1 && d.back() == '/') d.pop_back();
  return d;
}

}  // namespace

LeRobotInfo read_lerobot_info(const std::string& dir) {
  LeRobotInfo info;
  info.dir = dataset_dir(dir);
  const std::string file = (fs::path(dir) / "meta/info.json").string();
  const Declared declared = parse_info_json(info, read_meta_file(file, kMaxInfoBytes, "fpc reads of an info.json"));
  read_tasks(info, declared.tasks);
  if (info.v3())
    read_episodes_v3(info, declared.episodes);
  else
    read_episodes_v2(info, declared.episodes);
  check_episodes(info, declared);
  return info;
}

LeRobotInfo parse_lerobot_meta(const std::string& dir, std::string_view info_json, std::string_view tasks_jsonl,
                               std::string_view episodes_jsonl) {
  LeRobotInfo info;
  info.dir = dataset_dir(dir);
  const Declared declared = parse_info_json(info, info_json);
  if (info.v3()) return info;
  parse_tasks_jsonl(info, tasks_jsonl, info.dir + "/meta/tasks.jsonl", declared.tasks);
  parse_episodes_jsonl(info, episodes_jsonl, info.dir + "/meta/episodes.jsonl", declared.episodes);
  check_episodes(info, declared);
  return info;
}

}  // namespace fpc
