// Writes an RLDS dataset directory as tfds lays it out (the same layout fpc reads, see rlds.h):
// <name>-<split>.tfrecord-XXXXX-of-YYYYY shards of serialized tf.train.Example episodes, then
// features.json and dataset_info.json. Shards are written atomically; dataset_info.json comes
// last, so its presence means the dataset is complete.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/tfrecord.h"

namespace fpc {

class RldsWriter {
 public:
  // total_episodes decides the shard count (file names carry it).
  RldsWriter(std::string dir, std::string name, std::string split, std::int64_t total_episodes,
             std::int64_t episodes_per_shard = 100);
  void write(const std::string& serialized_example);
  // features: the tfds feature tree (the content of features.json).
  void finish(const nlohmann::json& features, const std::string& description);
  std::int64_t written() const { return written_; }

 private:
  std::string dir_, name_, split_;
  std::int64_t total_, per_shard_, written_ = 0, bytes_ = 0;
  std::vector<std::int64_t> shard_lengths_;
  std::unique_ptr<TFRecordWriter> shard_;
  std::string shard_name(std::size_t i) const;
};

// Helpers for tfds's features.json tree.
nlohmann::json tfds_tensor(const std::vector<int>& shape, const std::string& dtype, const std::string& description);
nlohmann::json tfds_scalar(const std::string& dtype, const std::string& description);
nlohmann::json tfds_image(int height, int width, const std::string& description, const std::string& encoding = "jpeg");
nlohmann::json tfds_text(const std::string& description);
nlohmann::json tfds_dict(const nlohmann::json& features);
nlohmann::json tfds_episode(const nlohmann::json& step_features, const nlohmann::json& episode_metadata);

}  // namespace fpc
