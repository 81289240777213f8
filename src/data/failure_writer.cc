#include "data/failure_writer.h"

#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "data/episode.h"
#include "supervisor/language_json.h"

namespace fpc {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

OutputFormat parse_output_format(const std::string& name) {
  if (name == "sharegpt") return OutputFormat::kShareGpt;
  if (name == "qwen") return OutputFormat::kQwen;
  throw std::invalid_argument("unknown output format '" + name + "' (expected sharegpt or qwen)");
}

std::string to_string(OutputFormat format) { return format == OutputFormat::kShareGpt ? "sharegpt" : "qwen"; }

FailureWriter::FailureWriter(std::string out, OutputFormat format, PromptConfig prompt, LanguageConfig language,
                             bool corrections)
    : out_(std::move(out)),
      format_(format),
      prompt_(prompt),
      language_(std::move(language)),
      corrections_(corrections),
      jsonl_((fs::path(out_) / kFailureJsonl).string()) {}

// The prompt (~1 kB) is the same for every frame of an episode and event, so it is built and
// JSON-escaped once.
const std::string& FailureWriter::escaped_prompt(const FailureRecord& r) {
  std::string key = std::to_string(r.episode) + '\n' + std::string(to_string(r.event)) + '\n';
  key += r.instruction;
  if (key != prompt_key_) {
    const std::string prompt = build_prompt(r.instruction, r.event, language_, prompt_);
    prompt_json_ = ojson((format_ == OutputFormat::kShareGpt ? "<image>" : "<image>\n") + prompt).dump();
    prompt_key_ = std::move(key);
  }
  return prompt_json_;
}

void FailureWriter::add(const FailureRecord& record) {
  FailureRecord stripped;
  if (!corrections_) {  // the label stays; its clauses go
    stripped = record;
    stripped.answer.axes = {};
  }
  const FailureRecord& r = corrections_ ? record : stripped;
  // The image, under its episode and step.
  char name[64];
  std::snprintf(name, sizeof name, "ep%06lld_t%04d_", static_cast<long long>(r.episode), r.step);
  std::string image = "images/";
  image.append(r.dataset).append("/").append(r.split).append("/").append(name).append(r.camera);
  image.append(".").append(image_extension(sniff_image(r.image)));
  write_file_atomic((fs::path(out_) / image).string(), r.image);

  // The record, assembled from pieces; exactly what dumping it as one ordered JSON object gives.
  const std::string answer = render_answer(r.answer, language_);
  const ojson meta = {{"dataset", r.dataset},        {"split", r.split}, {"file", r.file},
                      {"episode", r.episode},        {"step", r.step},   {"keyframe", r.keyframe},
                      {"event", to_string(r.event)}, {"delta", r.delta}};
  const std::string& prompt = escaped_prompt(r);
  line_.clear();
  if (format_ == OutputFormat::kShareGpt) {
    line_ += R"({"messages":[{"role":"user","content":)";
    line_ += prompt;
    line_ += R"(},{"role":"assistant","content":)";
    line_ += ojson(answer).dump();
    line_ += R"(}],"images":[)";
    line_ += ojson(image).dump();
    line_ += "]";
  } else {
    line_ += R"({"image":)";
    line_ += ojson(image).dump();
    line_ += R"(,"conversations":[{"from":"human","value":)";
    line_ += prompt;
    line_ += R"(},{"from":"gpt","value":)";
    line_ += ojson(answer).dump();
    line_ += "}]";
  }
  line_ += R"(,"meta":)";
  line_ += meta.dump();
  line_ += "}\n";
  jsonl_.write(line_);

  // The answer distribution.
  ++frames_;
  const bool yes = r.answer.approve;
  (yes ? yes_ : no_)++;
  no_without_clause_ += !yes && !r.answer.has_correction();
  by_event_[std::string(to_string(r.event))][yes ? "yes" : "no"]++;
  if (r.step < r.keyframe) {
    ++pre_keyframe_;
    pre_keyframe_yes_ += yes;
  }
  for (int i = 0; i < kAxes; ++i) {
    const AxisClause& c = r.answer.axes[i];
    if (!c.present() || yes) continue;
    const Axis axis = static_cast<Axis>(i);
    by_axis_[std::string(axis_name(axis))][language_.directions.word({axis, c.sign})]
            [c.magnitude == Magnitude::kLarge ? "large" : "small"]++;
  }
  answers_[answer]++;
}

ojson FailureWriter::answer_stats() const {
  ojson j;
  j["retained_frames"] = frames_;
  j["answers_yes"] = yes_;
  j["answers_no"] = no_;
  j["answers_no_without_clause"] = no_without_clause_;
  j["pre_keyframe_frames"] = pre_keyframe_;
  j["pre_keyframe_yes"] = pre_keyframe_yes_;
  j["by_event"] = by_event_;
  j["by_axis"] = by_axis_;
  j["answers"] = answers_;
  return j;
}

void FailureWriter::finish(const ojson& stats) {
  ojson info;
  if (format_ == OutputFormat::kShareGpt)
    info["fpc_failure"] = {
        {"file_name", kFailureJsonl},
        {"formatting", "sharegpt"},
        {"columns", {{"messages", "messages"}, {"images", "images"}}},
        {"tags",
         {{"role_tag", "role"}, {"content_tag", "content"}, {"user_tag", "user"}, {"assistant_tag", "assistant"}}}};
  else
    info["fpc_failure"] = {
        {"file_name", kFailureJsonl},
        {"formatting", "sharegpt"},
        {"columns", {{"messages", "conversations"}, {"images", "image"}}},
        {"tags", {{"role_tag", "from"}, {"content_tag", "value"}, {"user_tag", "human"}, {"assistant_tag", "gpt"}}}};
  write_file_atomic((fs::path(out_) / "dataset_info.json").string(), info.dump(2) + "\n");
  ojson with_language = stats;
  with_language["language"] = ojson::parse(to_json(language_).dump());  // what the answers are written in
  with_language["corrections"] = corrections_;
  write_file_atomic((fs::path(out_) / "stats.json").string(), with_language.dump(2) + "\n");
  jsonl_.commit();
}

}  // namespace fpc
