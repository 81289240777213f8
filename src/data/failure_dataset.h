// The failure prediction and correction dataset generator (paper Sec. 3.4): robot episodes in,
// a VQA dataset out, one record per retained frame, in the form LLaMA-Factory / ms-swift
// (ShareGPT "messages") or Qwen2.5-VL's own fine-tuning code ("conversations") read.
//
// Output directory:
//   images/<dataset>/<split>/ep<episode:06d>_t<step:04d>_<camera>.jpg   source bytes, not re-encoded
//   fpc_failure.jsonl   one record per retained frame
//   dataset_info.json   a LLaMA-Factory registration entry for it
//   stats.json          what was read, skipped and written, and the answer distribution
// Every file is written atomically; fpc_failure.jsonl appears last, so its presence means done.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/shard.h"  // parse_shard: --shard I/N or slurm
#include "data/dataset_spec.h"
#include "data/failure_labels.h"
#include "data/failure_writer.h"
#include "supervisor/prompt.h"

namespace fpc {

struct GenDataOptions {
  std::string rlds_dir;                 // an RLDS version directory, or
  std::vector<std::string> hdf5_files;  // robomimic / LIBERO HDF5 files, or
  std::string lerobot_dir;              // a LeRobot dataset (v2.0, v2.1, v3.0)
  std::string episodes;                 // LeRobot: only these episode indices ("0-9,12"); empty: all
  std::string spec;  // built-in name or spec file; empty: guessed from the dataset name (HDF5: libero;
                     // LeRobot: from the directory's name, else lerobot)
  std::string split = "train";
  std::string out;
  std::string camera;  // empty: the spec's default
  LabelConfig labels;
  PromptConfig prompt;
  OutputFormat format = OutputFormat::kShareGpt;
  std::int64_t max_episodes = -1;        // only episodes with index < max_episodes
  int shard_index = 0, shard_count = 1;  // this process takes episodes with index % count == index
  bool skip_corrupt = false;
  bool corrections = true;    // false: the paper's "w/o correction" data (Yes./No. only)
  bool check_images = false;  // decode every retained frame's image (refuses corrupt data whose CRC is valid)
  std::string instruction;    // HDF5 files without one
  int threads = 0;            // RLDS: threads decoding and writing episodes (0: the cores available); any
                              // count writes the same output
};

// Runs the generator; returns stats.json's content. Throws DataError on bad input unless
// skip_corrupt (then the bad episode is counted in stats and skipped).
nlohmann::json generate_failure_dataset(const GenDataOptions& options);

// stats.json's content when OUT already holds a complete output of exactly these options and
// shard (`--skip-done`: a resubmitted array job reruns only unfinished shards), else null.
nlohmann::json complete_failure_dataset(const GenDataOptions& options);

// Joins the outputs of `fpc gen-data --shard I/N` runs into one directory, identical to what a
// single run would have written.
nlohmann::json merge_failure_datasets(const std::vector<std::string>& inputs, const std::string& out);

// The camera a failure dataset's images come from (gen-data or sim failures output), as the
// runtime names cameras: its stats.json "camera", else the suffix of its first record's image
// (..._wrist.jpg); fpc's sim calls its wrist camera image_1. Empty when neither says.
std::string failure_data_camera(const std::string& dir);
// The task families of fpc's sim a failure dataset was made from (stats.json "families", else
// its records' meta.file, "fpc sim|rollout FAMILY seed N"), sorted; empty when the records are
// not all from the sim (a robot dataset). Throws DataError naming the file.
std::vector<std::string> failure_data_families(const std::string& dir);
// The language a failure dataset's answers are written in (stats.json "language"; the default
// language for datasets older than the field). Throws DataError naming the file.
LanguageConfig failure_data_language(const std::string& dir);
// fpc's name of a camera: "wrist" is image_1, anything else is itself.
std::string canonical_camera(const std::string& camera);

}  // namespace fpc
