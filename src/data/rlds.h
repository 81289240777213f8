// RLDS dataset directories as tfds writes them: dataset_info.json (splits, shard lengths, file
// name template), features.json (the feature tree), and TFRecord shards of tf.train.Example, one
// episode per record, per-step features flattened as "steps/...".
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/dataset_spec.h"
#include "data/episode.h"
#include "data/example.h"

namespace fpc {

struct RldsFeature {
  std::string name;   // flattened, e.g. "steps/observation/image_0"
  std::string kind;   // image, tensor, scalar, text
  std::string dtype;  // uint8, float32, bool, string, ...
  std::vector<std::int64_t> shape;
  std::string encoding;  // jpeg / png for images, else none
  bool per_step() const { return name.rfind("steps/", 0) == 0; }
};

struct RldsSplit {
  std::string name;
  std::vector<std::int64_t> shard_lengths;
  std::int64_t num_bytes = 0;
  std::vector<std::string> files;  // full paths, in shard order
  std::int64_t episodes() const;
};

struct RldsInfo {
  std::string dir;
  std::string name;
  std::string version;
  std::string file_format = "tfrecord";
  std::vector<RldsSplit> splits;
  std::vector<RldsFeature> features;

  const RldsSplit& split(const std::string& name) const;  // throws naming the known splits
  const RldsFeature* feature(const std::string& name) const;
};

// Reads dataset_info.json and features.json of an RLDS version directory. Throws DataError.
RldsInfo read_rlds_info(const std::string& dir);
// The same from the files' text (features_text may be null: no features.json); errors name the
// files under `dir`.
RldsInfo parse_rlds_info(const std::string& dir, const std::string& info_text, const std::string* features_text);

// Decodes one episode record into `episode` with the spec's keys and conventions; the camera's
// image bytes are moved out of `example`. Throws DataError naming record and field.
void decode_rlds_episode(ExampleRecord& example, const DatasetSpec& spec, const std::string& camera, bool need_state,
                         Episode& episode);

}  // namespace fpc
