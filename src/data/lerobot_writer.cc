#include "data/lerobot_writer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/module.h"
#include "core/paths.h"
#include "data/jpeg.h"
#include "data/lerobot_module.h"
#include "data/lerobot_query.h"

namespace fpc {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

constexpr const char* kPartialMarker = ".fpc-partial";

void run(const std::string& sql, const std::string& what) {
  QueryTable ignored;
  try {
    lerobot_api().query(sql, ignored);
  } catch (const std::exception& e) {
    std::string why = e.what();
    if (const std::size_t cut = why.find('\n'); cut != std::string::npos) why.resize(cut);
    throw std::runtime_error("LeRobot writer: " + what + ": " + why);
  }
}

// A feature of shape [n] with its names, as lerobot writes it into info.json.
ojson vector_feature(const std::vector<std::string>& names) {
  return {{"dtype", "float32"}, {"shape", {names.size()}}, {"names", names}};
}

ojson scalar_feature(const char* dtype) { return {{"dtype", dtype}, {"shape", {1}}, {"names", nullptr}}; }

// min, max, mean, std, count and the quantiles lerobot 0.4 writes, per dimension.
ojson stats_of(const std::vector<std::vector<float>>& rows, std::size_t dims) {
  ojson s;
  std::vector<double> mn(dims, 1e300), mx(dims, -1e300), mean(dims, 0), sd(dims, 0);
  std::vector<std::vector<double>> cols(dims);
  for (const auto& r : rows)
    for (std::size_t d = 0; d < dims; ++d) cols[d].push_back(r[d]);
  const double n = static_cast<double>(rows.size());
  ojson q01 = ojson::array(), q10 = ojson::array(), q50 = ojson::array(), q90 = ojson::array(), q99 = ojson::array();
  for (std::size_t d = 0; d < dims; ++d) {
    std::vector<double>& c = cols[d];
    for (double v : c) mn[d] = std::min(mn[d], v), mx[d] = std::max(mx[d], v), mean[d] += v / n;
    for (double v : c) sd[d] += (v - mean[d]) * (v - mean[d]) / n;
    sd[d] = std::sqrt(sd[d]);
    std::sort(c.begin(), c.end());
    auto q = [&](double p) {  // linear interpolation, as numpy's quantile
      const double at = p * (c.size() - 1);
      const auto lo = static_cast<std::size_t>(std::floor(at));
      const std::size_t hi = std::min(lo + 1, c.size() - 1);
      return c[lo] + (c[hi] - c[lo]) * (at - lo);
    };
    q01.push_back(q(0.01)), q10.push_back(q(0.10)), q50.push_back(q(0.50)), q90.push_back(q(0.90)),
        q99.push_back(q(0.99));
  }
  s["min"] = mn;
  s["max"] = mx;
  s["mean"] = mean;
  s["std"] = sd;
  s["count"] = {static_cast<std::int64_t>(rows.size())};
  s["q01"] = q01, s["q10"] = q10, s["q50"] = q50, s["q90"] = q90, s["q99"] = q99;
  return s;
}

// A camera's statistics as lerobot keeps them: per channel, of pixel values in [0, 1], each value
// shaped (3, 1, 1); quantiles from the channel's histogram.
ojson image_stats(const std::vector<std::array<std::uint64_t, 256>>& histogram, std::size_t frames) {
  ojson s;
  for (const char* k : {"min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"}) s[k] = ojson::array();
  for (const auto& h : histogram) {
    std::uint64_t n = 0;
    double sum = 0, sq = 0;
    int lo = 255, hi = 0;
    for (int v = 0; v < 256; ++v) {
      if (!h[v]) continue;
      n += h[v];
      sum += static_cast<double>(h[v]) * v / 255.0;
      sq += static_cast<double>(h[v]) * (v / 255.0) * (v / 255.0);
      lo = std::min(lo, v), hi = std::max(hi, v);
    }
    const double mean = n ? sum / n : 0, var = n ? std::max(0.0, sq / n - mean * mean) : 0;
    auto quantile = [&](double p) {
      std::uint64_t seen = 0;
      const double want = p * static_cast<double>(n);
      for (int v = 0; v < 256; ++v)
        if ((seen += h[v]) >= want && h[v]) return v / 255.0;
      return hi / 255.0;
    };
    auto put = [&](const char* k, double v) { s[k].push_back({{v}}); };
    put("min", lo / 255.0), put("max", hi / 255.0), put("mean", mean), put("std", std::sqrt(var));
    put("q01", quantile(0.01)), put("q10", quantile(0.10)), put("q50", quantile(0.50)), put("q90", quantile(0.90));
    put("q99", quantile(0.99));
  }
  s["count"] = {static_cast<std::int64_t>(frames)};
  return s;
}

}  // namespace

LeRobotWriter::LeRobotWriter(LeRobotWriteOptions options) : o_(std::move(options)) {
  if (o_.dir.empty()) throw std::invalid_argument("LeRobot writer: no output directory");
  if (o_.fps < 1) throw std::invalid_argument("LeRobot writer: fps must be at least 1");
  if (path_taken(o_.dir))
    throw std::invalid_argument("'" + o_.dir + "' exists" + (fs::is_symlink(o_.dir) ? " (a symlink)" : "") +
                                "; a LeRobot dataset is written into a new directory");
  partial_ = fs::path(o_.dir).lexically_normal().string();
  if (!partial_.empty() && partial_.back() == '/') partial_.pop_back();
  partial_ += ".partial";
  const fs::path marker = fs::path(partial_) / kPartialMarker;
  if (path_taken(partial_)) {
    std::error_code ec;
    if (fs::is_symlink(partial_) || !fs::is_directory(partial_, ec) || !fs::is_regular_file(marker, ec))
      throw std::invalid_argument("'" + partial_ + "' exists and is not an interrupted fpc recording (it has no " +
                                  kPartialMarker + "); move it away, fpc writes the dataset there first");
    fs::remove_all(partial_);  // an interrupted run of fpc's own
  }
  fs::create_directories(partial_);
  write_file_atomic(marker.string(), "an unfinished LeRobot dataset fpc is writing; renamed to its name when done\n");
  images_.resize(o_.cameras.size());
}

LeRobotWriter::~LeRobotWriter() {
  if (!finished_) {
    std::error_code ec;
    fs::remove_all(partial_, ec);
  }
}

void LeRobotWriter::add_episode(const std::string& task, const std::vector<std::vector<float>>& states,
                                const std::vector<std::vector<float>>& actions,
                                const std::vector<std::vector<std::string>>& images) {
  const std::size_t steps = actions.size();
  if (steps == 0) throw std::invalid_argument("LeRobot writer: an episode with no steps");
  if (states.size() != steps || images.size() != o_.cameras.size())
    throw std::invalid_argument("LeRobot writer: states, actions and cameras disagree in length");
  for (const auto& c : images)
    if (c.size() != steps) throw std::invalid_argument("LeRobot writer: a camera has a frame count unlike the steps'");
  auto [it, added] = task_index_.try_emplace(task, static_cast<std::int64_t>(tasks_.size()));
  if (added) tasks_.push_back(task);
  const std::int64_t episode = episodes();
  std::int64_t index = 0;
  for (auto n : lengths_) index += n;
  for (std::size_t t = 0; t < steps; ++t) {
    if (states[t].size() != o_.state_names.size() || actions[t].size() != o_.action_names.size())
      throw std::invalid_argument("LeRobot writer: a state or action row has the wrong size");
    ojson row;
    row["observation.state"] = states[t];
    row["action"] = actions[t];
    row["timestamp"] = static_cast<double>(static_cast<float>(static_cast<double>(t) / o_.fps));
    row["frame_index"] = static_cast<std::int64_t>(t);
    row["episode_index"] = episode;
    row["index"] = index + static_cast<std::int64_t>(t);
    row["task_index"] = it->second;
    rows_ += row.dump() + "\n";
    states_.push_back(states[t]);
    actions_.push_back(actions[t]);
  }
  for (std::size_t c = 0; c < images.size(); ++c)
    images_[c].insert(images_[c].end(), images[c].begin(), images[c].end());
  lengths_.push_back(static_cast<std::int64_t>(steps));
  task_of_.push_back(it->second);
}

void LeRobotWriter::finish() {
  if (finished_) return;
  if (lengths_.empty()) throw std::invalid_argument("LeRobot writer: no episodes");
  const fs::path root(partial_);
  const std::size_t ns = o_.state_names.size(), na = o_.action_names.size();
  // data: the rows through DuckDB, from JSON lines into parquet with lerobot's types.
  const std::string rows_file = (root / "rows.jsonl").string();
  write_file_atomic(rows_file, rows_);
  fs::create_directories(root / "data/chunk-000");
  const std::string data_file = (root / "data/chunk-000/file-000.parquet").string();
  run("COPY (SELECT CAST(\"observation.state\" AS FLOAT[" + std::to_string(ns) +
          "]) AS \"observation.state\", CAST(action AS FLOAT[" + std::to_string(na) +
          "]) AS action, CAST(timestamp AS FLOAT) AS timestamp, frame_index, episode_index, index, task_index "
          "FROM read_json(" +
          sql_literal(rows_file) +
          ", format = 'newline_delimited', columns = {'observation.state': 'DOUBLE[]', 'action': 'DOUBLE[]', "
          "'timestamp': 'DOUBLE', 'frame_index': 'BIGINT', 'episode_index': 'BIGINT', 'index': 'BIGINT', "
          "'task_index': 'BIGINT'}) ORDER BY index) TO " +
          sql_literal(data_file) + " (FORMAT parquet)",
      "data parquet");
  fs::remove(rows_file);

  // videos: every camera's frames, the episodes one after another; per channel, a histogram of
  // the pixels for the camera's statistics.
  ojson stats;
  for (std::size_t c = 0; c < o_.cameras.size(); ++c) {
    const LeRobotWriteCamera& cam = o_.cameras[c];
    const fs::path dir = root / "videos" / cam.feature / "chunk-000";
    fs::create_directories(dir);
    RgbImage decoded;
    const auto& frames = images_[c];
    std::vector<std::array<std::uint64_t, 256>> histogram(3);
    for (auto& h : histogram) h.fill(0);
    lerobot_api().encode_video((dir / "file-000.mp4").string(), cam.width, cam.height, o_.fps, frames.size(),
                               [&](std::size_t i) -> const std::uint8_t* {
                                 decoded = decode_image(frames[i], cam.feature + " frame " + std::to_string(i));
                                 if (decoded.width != cam.width || decoded.height != cam.height)
                                   throw std::runtime_error(cam.feature + " frame " + std::to_string(i) + " is " +
                                                            std::to_string(decoded.width) + "x" +
                                                            std::to_string(decoded.height));
                                 for (std::size_t p = 0; p < decoded.pixels.size(); ++p)
                                   ++histogram[p % 3][decoded.pixels[p]];
                                 return decoded.pixels.data();
                               });
    stats[cam.feature] = image_stats(histogram, frames.size());
  }

  // meta/tasks.parquet: the task text as pandas' index column, as pandas.DataFrame.to_parquet writes it.
  fs::create_directories(root / "meta/episodes/chunk-000");
  std::string values;
  for (std::size_t i = 0; i < tasks_.size(); ++i)
    values += (i ? ", (" : "(") + std::to_string(i) + ", " + sql_literal(tasks_[i]) + ")";
  const ojson pandas = {{"index_columns", {"__index_level_0__"}},
                        {"column_indexes",
                         {{{"name", nullptr},
                           {"field_name", nullptr},
                           {"pandas_type", "unicode"},
                           {"numpy_type", "object"},
                           {"metadata", {{"encoding", "UTF-8"}}}}}},
                        {"columns",
                         {{{"name", "task_index"},
                           {"field_name", "task_index"},
                           {"pandas_type", "int64"},
                           {"numpy_type", "int64"},
                           {"metadata", nullptr}},
                          {{"name", nullptr},
                           {"field_name", "__index_level_0__"},
                           {"pandas_type", "unicode"},
                           {"numpy_type", "object"},
                           {"metadata", nullptr}}}},
                        {"creator", {{"library", "fpc"}, {"version", "1"}}},
                        {"pandas_version", "2.2.3"}};
  run("COPY (SELECT CAST(task_index AS BIGINT) AS task_index, CAST(task AS VARCHAR) AS __index_level_0__ FROM "
      "(VALUES " +
          values + ") t(task_index, task) ORDER BY task_index) TO " +
          sql_literal((root / "meta/tasks.parquet").string()) +
          " (FORMAT parquet, KV_METADATA {pandas: " + sql_literal(pandas.dump()) + "})",
      "meta/tasks.parquet");

  // meta/episodes: where each episode's rows and frames are.
  std::string episode_rows;
  std::int64_t from = 0;
  for (std::size_t e = 0; e < lengths_.size(); ++e) {
    const std::int64_t to = from + lengths_[e];
    std::string row = "(" + std::to_string(e) + ", [" + sql_literal(tasks_[task_of_[e]]) + "], " +
                      std::to_string(lengths_[e]) + ", 0, 0, " + std::to_string(from) + ", " + std::to_string(to);
    char ts[96];
    std::snprintf(ts, sizeof ts, ", 0, 0, %.17g, %.17g", static_cast<double>(from) / o_.fps,
                  static_cast<double>(to) / o_.fps);
    for (std::size_t c = 0; c < o_.cameras.size(); ++c) row += ts;
    episode_rows += (e ? ", " : "") + row + ", 0, 0)";
    from = to;
  }
  std::string names =
      "episode_index, tasks, length, \"data/chunk_index\", \"data/file_index\", dataset_from_index, "
      "dataset_to_index";
  std::string select =
      "CAST(episode_index AS BIGINT) AS episode_index, CAST(tasks AS VARCHAR[]) AS tasks, "
      "CAST(length AS BIGINT) AS length, CAST(\"data/chunk_index\" AS BIGINT) AS \"data/chunk_index\", "
      "CAST(\"data/file_index\" AS BIGINT) AS \"data/file_index\", CAST(dataset_from_index AS BIGINT) "
      "AS dataset_from_index, CAST(dataset_to_index AS BIGINT) AS dataset_to_index";
  for (const auto& cam : o_.cameras) {
    const std::string p = "videos/" + cam.feature + "/";
    for (const char* c : {"chunk_index", "file_index", "from_timestamp", "to_timestamp"}) {
      const std::string col = "\"" + p + c + "\"";
      names += ", " + col;
      const bool index = std::string(c).find("_index") != std::string::npos;
      select += ", CAST(" + col + (index ? " AS BIGINT) AS " : " AS DOUBLE) AS ") + col;
    }
  }
  names += ", \"meta/episodes/chunk_index\", \"meta/episodes/file_index\"";
  select +=
      ", CAST(\"meta/episodes/chunk_index\" AS BIGINT) AS \"meta/episodes/chunk_index\", "
      "CAST(\"meta/episodes/file_index\" AS BIGINT) AS \"meta/episodes/file_index\"";
  run("COPY (SELECT " + select + " FROM (VALUES " + episode_rows + ") t(" + names + ") ORDER BY episode_index) TO " +
          sql_literal((root / "meta/episodes/chunk-000/file-000.parquet").string()) + " (FORMAT parquet)",
      "meta/episodes parquet");

  // meta/stats.json: the cameras (above), the state and action, and the bookkeeping columns.
  std::int64_t total = 0;
  for (auto n : lengths_) total += n;
  stats["observation.state"] = stats_of(states_, ns);
  stats["action"] = stats_of(actions_, na);
  std::vector<std::vector<float>> timestamps, frame_index, episode_index, index, task_index;
  for (std::size_t e = 0, i = 0; e < lengths_.size(); ++e)
    for (std::int64_t t = 0; t < lengths_[e]; ++t, ++i) {
      timestamps.push_back({static_cast<float>(static_cast<double>(t) / o_.fps)});
      frame_index.push_back({static_cast<float>(t)});
      episode_index.push_back({static_cast<float>(e)});
      index.push_back({static_cast<float>(i)});
      task_index.push_back({static_cast<float>(task_of_[e])});
    }
  stats["timestamp"] = stats_of(timestamps, 1);
  stats["frame_index"] = stats_of(frame_index, 1);
  stats["episode_index"] = stats_of(episode_index, 1);
  stats["index"] = stats_of(index, 1);
  stats["task_index"] = stats_of(task_index, 1);
  write_file_atomic((root / "meta/stats.json").string(), stats.dump(4) + "\n");

  ojson features;
  for (const auto& cam : o_.cameras)
    features[cam.feature] = {{"dtype", "video"},
                             {"shape", {cam.height, cam.width, 3}},
                             {"names", {"height", "width", "channels"}},
                             {"info",
                              {{"video.height", cam.height},
                               {"video.width", cam.width},
                               {"video.codec", "av1"},
                               {"video.pix_fmt", "yuv420p"},
                               {"video.is_depth_map", false},
                               {"video.fps", o_.fps},
                               {"video.channels", 3},
                               {"has_audio", false}}}};
  features["observation.state"] = vector_feature(o_.state_names);
  features["action"] = vector_feature(o_.action_names);
  for (const char* k : {"timestamp"}) features[k] = scalar_feature("float32");
  for (const char* k : {"frame_index", "episode_index", "index", "task_index"}) features[k] = scalar_feature("int64");
  const ojson info = {{"codebase_version", "v3.0"},
                      {"robot_type", o_.robot_type},
                      {"total_episodes", episodes()},
                      {"total_frames", total},
                      {"total_tasks", tasks_.size()},
                      {"chunks_size", 1000},
                      {"data_files_size_in_mb", 100},
                      {"video_files_size_in_mb", 200},
                      {"fps", o_.fps},
                      {"splits", {{"train", "0:" + std::to_string(episodes())}}},
                      {"data_path", "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"},
                      {"video_path", o_.cameras.empty() ? ojson(nullptr)
                                                        : ojson("videos/{video_key}/chunk-{chunk_index:03d}/"
                                                                "file-{file_index:03d}.mp4")},
                      {"features", features}};
  write_file_atomic((root / "meta/info.json").string(), info.dump(4) + "\n");
  fs::remove(root / kPartialMarker);
  if (path_taken(o_.dir)) {  // made while this ran: rename would replace an empty directory, or fail
    finished_ = true;        // the dataset stays where it is, named in the error
    throw std::runtime_error("LeRobot writer: '" + o_.dir + "' appeared while the dataset was written; it is in '" +
                             partial_ + "'");
  }
  fs::rename(partial_, o_.dir);
  finished_ = true;
}

}  // namespace fpc
