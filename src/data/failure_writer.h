// Writes failure prediction and correction records (the VQA dataset of paper Sec. 3.4) in the
// output layout of `fpc gen-data`: images/<dataset>/<split>/ep<episode>_t<step>_<camera>.<ext>,
// fpc_failure.jsonl (ShareGPT or Qwen form), dataset_info.json (LLaMA-Factory) and stats.json,
// counting the answer distribution as it goes. Both the generator over robot datasets and the
// simulator's annotated failures write through it.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "core/atomic_file.h"
#include "supervisor/answer.h"
#include "supervisor/prompt.h"

namespace fpc {

enum class OutputFormat { kShareGpt, kQwen };
OutputFormat parse_output_format(const std::string& name);  // sharegpt | qwen
std::string to_string(OutputFormat format);

inline constexpr const char* kFailureJsonl = "fpc_failure.jsonl";

struct FailureRecord {
  std::string_view dataset, split, file, camera, instruction;
  std::int64_t episode = 0;
  int step = 0, keyframe = 0;
  GripperEvent event = GripperEvent::kClose;
  AxisDelta delta{};       // what meta.delta reports
  Answer answer;           // what the assistant says
  std::string_view image;  // encoded JPEG/PNG bytes, written as they are
  // Another record of the same keyframe (sim failures' "wrong_block"): named in the image's file
  // name and in meta.variant, so the two do not collide. Empty for the usual one record per keyframe.
  std::string_view variant;
  // The trigger that asked, for records of policy rollouts with fpc's triggers (sim failures
  // --policy --triggers): in meta.trigger. Empty (not written) for the paper's keyframes.
  std::string_view trigger;
};

// A record ready to append: its image already written, its JSONL line and what the answer
// statistics need.
struct PreparedRecord {
  std::string line;  // with its newline
  std::string answer;
  bool approve = false, has_correction = false, pre_keyframe = false;
  GripperEvent event = GripperEvent::kClose;
  std::array<AxisClause, kAxes> axes{};
};

class FailureWriter {
 public:
  // `corrections` false: the paper's "w/o correction" data, answers Yes./No. only.
  FailureWriter(std::string out, OutputFormat format, PromptConfig prompt, LanguageConfig language,
                bool corrections = true);
  void add(const FailureRecord& record) { append(prepare(record, cache_)); }

  // The two halves of add, for writing from several threads: prepare (any thread, each with its
  // own cache) writes the image and builds the line; append (one thread, in record order) writes
  // the line and counts the answer, so the output is the same for any number of threads.
  struct PromptCache {
    std::string key, json;  // the prompt (~1 kB) is the same for every frame of an episode and event
  };
  PreparedRecord prepare(const FailureRecord& record, PromptCache& cache) const;
  void append(PreparedRecord&& record);
  // The answer distribution so far: retained_frames, answers_yes/no, pre_keyframe_frames/yes,
  // by_event, by_axis, answers (by text).
  nlohmann::ordered_json answer_stats() const;
  // Writes dataset_info.json and stats.json, then renames fpc_failure.jsonl into place (last, so
  // its presence marks a complete output).
  void finish(const nlohmann::ordered_json& stats);
  const LanguageConfig& language() const { return language_; }

 private:
  const std::string& escaped_prompt(const FailureRecord& r, PromptCache& cache) const;
  std::string out_;
  OutputFormat format_;
  PromptConfig prompt_;
  LanguageConfig language_;
  bool corrections_ = true;
  AtomicFile jsonl_;
  PromptCache cache_;
  std::int64_t frames_ = 0, yes_ = 0, no_ = 0, pre_keyframe_ = 0, pre_keyframe_yes_ = 0;
  std::int64_t no_without_clause_ = 0;  // "No." bare: the pose is off only along directions not offered
  std::map<std::string, std::map<std::string, std::int64_t>> by_event_;
  std::map<std::string, std::map<std::string, std::map<std::string, std::int64_t>>> by_axis_;
  std::map<std::string, std::int64_t> answers_;
};

}  // namespace fpc
