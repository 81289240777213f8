#include "data/rlds_writer.h"

#include <cstdio>
#include <filesystem>

#include "core/atomic_file.h"

namespace fpc {

namespace fs = std::filesystem;

RldsWriter::RldsWriter(std::string dir, std::string name, std::string split, std::int64_t total, std::int64_t per_shard)
    : dir_(std::move(dir)), name_(std::move(name)), split_(std::move(split)), total_(total), per_shard_(per_shard) {
  fs::create_directories(dir_);
  fs::remove(fs::path(dir_) / "dataset_info.json");  // the marker of a complete dataset
}

std::string RldsWriter::shard_name(std::size_t i) const {
  const std::int64_t shards = std::max<std::int64_t>(1, (total_ + per_shard_ - 1) / per_shard_);
  char suffix[32];
  std::snprintf(suffix, sizeof suffix, "%05zu-of-%05lld", i, static_cast<long long>(shards));
  return name_ + "-" + split_ + ".tfrecord-" + suffix;
}

void RldsWriter::write(const std::string& example) {
  if (!shard_) {
    shard_ = std::make_unique<TFRecordWriter>((fs::path(dir_) / shard_name(shard_lengths_.size())).string());
    shard_lengths_.push_back(0);
  }
  shard_->write(example);
  bytes_ += static_cast<std::int64_t>(example.size()) + 16;
  ++shard_lengths_.back();
  ++written_;
  if (shard_lengths_.back() == per_shard_) {
    shard_->commit();
    shard_.reset();
  }
}

void RldsWriter::finish(const nlohmann::json& features, const std::string& description) {
  if (shard_) {
    shard_->commit();
    shard_.reset();
  }
  if (written_ != total_)
    throw std::logic_error("RLDS writer: " + std::to_string(written_) + " episodes written, " + std::to_string(total_) +
                           " announced");
  write_file_atomic((fs::path(dir_) / "features.json").string(), features.dump(2) + "\n");
  nlohmann::json lengths = nlohmann::json::array();
  for (auto l : shard_lengths_) lengths.push_back(std::to_string(l));
  const nlohmann::json info = {{"name", name_},
                               {"version", "1.0.0"},
                               {"fileFormat", "tfrecord"},
                               {"moduleName", "fpc"},
                               {"description", description},
                               {"releaseNotes", {{"1.0.0", "Written by fpc."}}},
                               {"splits",
                                {{{"name", split_},
                                  {"filepathTemplate", "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"},
                                  {"numBytes", std::to_string(bytes_)},
                                  {"shardLengths", lengths}}}}};
  write_file_atomic((fs::path(dir_) / "dataset_info.json").string(), info.dump(2) + "\n");
}

nlohmann::json tfds_tensor(const std::vector<int>& shape, const std::string& dtype, const std::string& description) {
  nlohmann::json dims = nlohmann::json::array();
  for (int d : shape) dims.push_back(std::to_string(d));
  return {{"pythonClassName", "tensorflow_datasets.core.features.tensor_feature.Tensor"},
          {"tensor", {{"shape", {{"dimensions", dims}}}, {"dtype", dtype}, {"encoding", "none"}}},
          {"description", description}};
}

nlohmann::json tfds_scalar(const std::string& dtype, const std::string& description) {
  return {{"pythonClassName", "tensorflow_datasets.core.features.scalar.Scalar"},
          {"tensor", {{"shape", nlohmann::json::object()}, {"dtype", dtype}, {"encoding", "none"}}},
          {"description", description}};
}

nlohmann::json tfds_image(int height, int width, const std::string& description, const std::string& encoding) {
  return {{"pythonClassName", "tensorflow_datasets.core.features.image_feature.Image"},
          {"image",
           {{"shape", {{"dimensions", {std::to_string(height), std::to_string(width), "3"}}}},
            {"dtype", "uint8"},
            {"encodingFormat", encoding}}},
          {"description", description}};
}

nlohmann::json tfds_text(const std::string& description) {
  return {{"pythonClassName", "tensorflow_datasets.core.features.text_feature.Text"},
          {"text", nlohmann::json::object()},
          {"description", description}};
}

nlohmann::json tfds_dict(const nlohmann::json& features) {
  return {{"pythonClassName", "tensorflow_datasets.core.features.features_dict.FeaturesDict"},
          {"featuresDict", {{"features", features}}}};
}

nlohmann::json tfds_episode(const nlohmann::json& step_features, const nlohmann::json& episode_metadata) {
  return tfds_dict({{"steps",
                     {{"pythonClassName", "tensorflow_datasets.core.features.dataset_feature.Dataset"},
                      {"sequence", {{"feature", tfds_dict(step_features)}, {"length", "-1"}}}}},
                    {"episode_metadata", tfds_dict(episode_metadata)}});
}

}  // namespace fpc
