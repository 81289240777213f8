// Writes a LeRobot dataset, codebase_version v3.0, in the layout the lerobot library writes (and
// its LeRobotDataset loads): data/chunk-000/file-000.parquet (one row a frame), every camera as an
// AV1 video feature (LeRobot's encoding: libsvtav1, yuv420p, g=2, crf=30) in
// videos/<feature>/chunk-000/file-000.mp4 with the episodes one after another, meta/info.json,
// meta/tasks.parquet (the task text as pandas' index), meta/episodes/chunk-000/file-000.parquet
// (where each episode's rows and frames are) and meta/stats.json.
// Everything is written into DIR.partial and renamed to DIR at finish(), so an interrupted run
// never leaves a directory that looks like a dataset. DIR.partial holds a marker file
// (.fpc-partial) from its first moment: an existing DIR.partial with it is an interrupted run of
// fpc's and is replaced; any other existing DIR.partial is the user's and is refused, never deleted. All episodes go
// into one file of each kind (LeRobot starts a new file past 100 MB of data or 200 MB of video; fpc's recordings are
// smaller).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace fpc {

struct LeRobotWriteCamera {
  std::string feature;  // e.g. observation.images.image_0
  int width = 0, height = 0;
};

struct LeRobotWriteOptions {
  std::string dir;
  int fps = 10;
  std::string robot_type;
  std::vector<std::string> state_names, action_names;  // their sizes are the features' shapes
  std::vector<LeRobotWriteCamera> cameras;
};

class LeRobotWriter {
 public:
  // Throws if DIR exists as anything (a dangling symlink too: never overwritten) or DIR.partial is
  // not fpc's own.
  explicit LeRobotWriter(LeRobotWriteOptions options);
  ~LeRobotWriter();  // removes DIR.partial unless finished

  // Where the dataset is being written until finish() (DIR.partial): files a caller puts here
  // (fpc sim record's videos and summary) arrive in DIR with it.
  const std::string& partial_dir() const { return partial_; }

  // One episode: states and actions one row a step (each row the feature's size), images[c][t]
  // camera c's encoded JPEG or PNG at step t.
  void add_episode(const std::string& task, const std::vector<std::vector<float>>& states,
                   const std::vector<std::vector<float>>& actions, const std::vector<std::vector<std::string>>& images);
  void finish();
  std::int64_t episodes() const { return static_cast<std::int64_t>(lengths_.size()); }

 private:
  LeRobotWriteOptions o_;
  std::string partial_;
  bool finished_ = false;
  std::string rows_;  // the data parquet's rows, JSON lines
  std::vector<std::int64_t> lengths_, task_of_;
  std::map<std::string, std::int64_t> task_index_;
  std::vector<std::string> tasks_;                    // by index
  std::vector<std::vector<std::string>> images_;      // [camera] every frame in order, encoded
  std::vector<std::vector<float>> states_, actions_;  // every row, for meta/stats.json
};

}  // namespace fpc
