// LeRobot datasets (codebase_version v2.0, v2.1, v3.0), as the lerobot library writes them:
//   meta/info.json                    features, fps, path templates, chunks_size
//   meta/episodes.jsonl (v2.x)        {"episode_index", "tasks", "length"} per line
//   meta/episodes/chunk-*/file-*.parquet (v3.0)  the same, plus where each episode's rows and
//                                     video frames are: data/chunk_index, data/file_index,
//                                     dataset_from_index, dataset_to_index,
//                                     videos/KEY/{chunk_index, file_index, from_timestamp}
//   meta/tasks.jsonl (v2.x) / meta/tasks.parquet (v3.0, the task text as pandas' index column)
//   data/...parquet                   one row a frame: features, timestamp, frame_index,
//                                     episode_index, index, task_index
//   videos/...mp4                     `video` features (AV1 by default; h264, hevc)
// Parquet and video go through the LeRobot module (data/lerobot_module.h), loaded on first use.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "data/dataset_spec.h"
#include "data/episode.h"
#include "data/lerobot_module.h"

namespace fpc {

struct LeRobotFeature {
  std::string name;
  std::string dtype;  // float32, int64, video, image, string, ...
  std::vector<std::int64_t> shape;
  nlohmann::json names;       // as info.json has it (null, a list, or {"motors": [...]})
  std::string codec;          // video: info's "video.codec"
  int width = 0, height = 0;  // video: info's "video.width" / "video.height", or the shape's (0: unknown)
};

struct LeRobotVideoPlace {
  std::int64_t chunk = 0, file = 0;
  double from_timestamp = 0;  // where the episode starts in the file (v3.0; 0 in v2.x)
};

struct LeRobotEpisodeMeta {
  std::int64_t index = 0;
  std::int64_t length = 0;
  std::vector<std::string> tasks;
  std::int64_t chunk = 0, file = 0;                 // of its data parquet (v3.0); v2.x: chunk only
  std::int64_t from_index = -1, to_index = -1;      // its rows' global "index" range (v3.0)
  std::map<std::string, LeRobotVideoPlace> videos;  // by video feature name
};

struct LeRobotInfo {
  std::string dir;
  std::string version;  // codebase_version: v2.0, v2.1, v3.0
  std::string robot_type;
  double fps = 0;
  std::int64_t total_episodes = 0, total_frames = 0, total_tasks = 0, chunks_size = 1000;
  std::string data_path, video_path;  // templates from info.json
  std::vector<LeRobotFeature> features;
  std::vector<LeRobotEpisodeMeta> episodes;   // in episode_index order
  std::map<std::int64_t, std::string> tasks;  // task_index -> text

  bool v3() const { return version.rfind("v3", 0) == 0; }
  const LeRobotFeature* feature(const std::string& name) const;
  std::string data_file(const LeRobotEpisodeMeta& ep) const;                           // absolute path
  std::string video_file(const LeRobotEpisodeMeta& ep, const std::string& key) const;  // absolute path
  // The files an episode needs that are absent, relative to dir: its parquet, and the mp4 of
  // `camera` (every video feature's when camera is empty; none when it names no video feature).
  std::vector<std::string> absent_files(const LeRobotEpisodeMeta& ep, const std::string& camera = "") const;
};

// A directory with meta/info.json.
bool is_lerobot_dir(const std::string& path);
// Reads meta/: info, episodes and tasks. Throws DataError naming the file, line and field. What
// info.json declares (total_episodes, total_tasks, total_frames) bounds the rest: more episodes or
// tasks, longer lengths or larger files are refused before they are read.
LeRobotInfo read_lerobot_info(const std::string& dir);
// The same from the texts of a v2.x dataset's meta/info.json, tasks.jsonl and episodes.jsonl (for
// v3.0, whose tasks and episodes are parquet, info.json's part only): the fuzz target's way in.
LeRobotInfo parse_lerobot_meta(const std::string& dir, std::string_view info_json, std::string_view tasks_jsonl,
                               std::string_view episodes_jsonl);

// The feature a camera name means: the name itself, or observation.images.NAME. Throws DataError
// listing the dataset's video and image features when neither is one.
std::string lerobot_camera_feature(const LeRobotInfo& info, const std::string& camera);
// The camera's name in fpc's outputs: the feature without LeRobot's "observation.images." prefix.
std::string lerobot_camera_name(const std::string& feature);
// Why gen-data cannot perturb this dataset's actions (not 7 values a frame: joint positions,
// say), or "" when it can.
std::string lerobot_action_problem(const LeRobotInfo& info, const DatasetSpec& spec);

// Calls use(episode) for every episode of the meta whose files are present and for which
// want(episode_index) is true, in episode_index order; episode.record is its episode_index.
// A camera that is a video feature is decoded frame by frame at each row's timestamp (LeRobot's
// tolerance, 1e-4 s); an image feature's PNG/JPEG bytes are taken as they are. An episode with
// bad data calls bad(episode_index, reason) instead (which may throw); reasons name the file and
// episode. absent(episode_index, files) is called for an episode whose files are missing.
void for_each_lerobot_episode(const LeRobotInfo& info, const DatasetSpec& spec, const std::string& camera,
                              bool need_state, const std::function<bool(std::int64_t)>& want,
                              const std::function<void(Episode&)>& use,
                              const std::function<void(std::int64_t, const std::string&)>& bad,
                              const std::function<void(std::int64_t, const std::vector<std::string>&)>& absent);

// The first video stream of a file (codec, size, frames); throws DataError naming the file.
VideoInfo lerobot_probe_video(const std::string& file);
// How a video file differs from its feature in meta/info.json (codec family, width x height), or
// "" when it does not (or `feature` is null).
std::string lerobot_video_mismatch(const LeRobotFeature* feature, const VideoInfo& video);
// av1 for av1 / libsvtav1 / libaom-av1, h264 for libx264, hevc for h265 / libx265.
std::string lerobot_codec_family(std::string codec);

// An episode's rows' timestamps (seconds from the episode's start), checked against its length.
std::vector<double> lerobot_timestamps(const LeRobotInfo& info, const LeRobotEpisodeMeta& meta);
// Decodes an episode's video feature at each timestamp (seconds from the episode's start; v3.0
// adds the episode's from_timestamp in the shared file): frame(i, rgb, width, height) with the
// frame nearest to timestamps[i], within LeRobot's tolerance (1e-4 s). Checks the file's codec
// against meta/info.json. Throws DataError naming the file and episode.
void decode_lerobot_video(const LeRobotInfo& info, const LeRobotEpisodeMeta& meta, const std::string& feature,
                          const std::vector<double>& timestamps,
                          const std::function<void(std::size_t, const std::uint8_t*, int, int)>& frame);

// Parses "0-9,12,20-22" into episode indices (sorted, unique). Throws std::invalid_argument.
std::vector<std::int64_t> parse_episode_list(const std::string& text);

}  // namespace fpc
