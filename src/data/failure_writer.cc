#include "data/failure_writer.h"

#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "core/error.h"
#include "core/paths.h"
#include "core/strings.h"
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

// The prompt is built and JSON-escaped once per episode and event.
const std::string& FailureWriter::escaped_prompt(const FailureRecord& r, PromptCache& cache) const {
  std::string key = std::to_string(r.episode) + '\n' + std::string(to_string(r.event)) + '\n';
  key += r.instruction;
  if (key != cache.key) {
    const std::string prompt = build_prompt(r.instruction, r.event, language_, prompt_);
    cache.json = ojson((format_ == OutputFormat::kShareGpt ? "<image>" : "<image>\n") + prompt).dump();
    cache.key = std::move(key);
  }
  return cache.json;
}

PreparedRecord FailureWriter::prepare(const FailureRecord& record, PromptCache& cache) const {
  FailureRecord stripped;
  if (!corrections_) {  // the label stays; its clauses go
    stripped = record;
    stripped.answer.axes = {};
  }
  const FailureRecord& r = corrections_ ? record : stripped;
  // The image, under its episode and step.
  char name[64];
  std::snprintf(name, sizeof name, "ep%06lld_t%04d_", static_cast<long long>(r.episode), r.step);
  // Each name from the data is one folder or file name: an image never lands outside the output.
  for (const auto& [what, part] :
       {std::pair<const char*, std::string_view>{"dataset", r.dataset}, {"split", r.split}, {"camera", r.camera}})
    if (!part.empty() && !is_path_component(part))
      throw DataError("'" + std::string(r.file) + "' episode " + std::to_string(r.episode) + ": the " + what +
                      " name '" + truncate(part, 200) +
                      "' is not a single file name; its images would leave the output");
  if (!r.variant.empty() && !is_path_component(r.variant))
    throw DataError("'" + std::string(r.file) + "' episode " + std::to_string(r.episode) + ": the variant '" +
                    truncate(r.variant, 200) + "' is not a single file name");
  std::string image = "images/";
  image.append(r.dataset).append("/").append(r.split).append("/").append(name);
  if (!r.variant.empty()) image.append(r.variant).append("_");
  image.append(r.camera);
  image.append(".").append(image_extension(sniff_image(r.image)));
  write_new_file((fs::path(out_) / image).string(), r.image);  // fpc_failure.jsonl, written last, marks completion

  // The record, assembled from pieces; exactly what dumping it as one ordered JSON object gives.
  PreparedRecord out;
  out.answer = render_answer(r.answer, language_);
  ojson meta = {{"dataset", r.dataset},        {"split", r.split}, {"file", r.file},
                {"episode", r.episode},        {"step", r.step},   {"keyframe", r.keyframe},
                {"event", to_string(r.event)}, {"delta", r.delta}};
  if (!r.variant.empty()) meta["variant"] = r.variant;
  if (!r.trigger.empty()) meta["trigger"] = r.trigger;
  const std::string& prompt = escaped_prompt(r, cache);
  std::string& line = out.line;
  if (format_ == OutputFormat::kShareGpt) {
    line += R"({"messages":[{"role":"user","content":)";
    line += prompt;
    line += R"(},{"role":"assistant","content":)";
    line += ojson(out.answer).dump();
    line += R"(}],"images":[)";
    line += ojson(image).dump();
    line += "]";
  } else {
    line += R"({"image":)";
    line += ojson(image).dump();
    line += R"(,"conversations":[{"from":"human","value":)";
    line += prompt;
    line += R"(},{"from":"gpt","value":)";
    line += ojson(out.answer).dump();
    line += "}]";
  }
  line += R"(,"meta":)";
  line += meta.dump();
  line += "}\n";
  out.approve = r.answer.approve;
  out.has_correction = r.answer.has_correction();
  out.pre_keyframe = r.step < r.keyframe;
  out.event = r.event;
  out.axes = r.answer.axes;
  return out;
}

void FailureWriter::append(PreparedRecord&& r) {
  jsonl_.write(r.line);
  // The answer distribution.
  ++frames_;
  const bool yes = r.approve;
  (yes ? yes_ : no_)++;
  no_without_clause_ += !yes && !r.has_correction;
  by_event_[std::string(to_string(r.event))][yes ? "yes" : "no"]++;
  if (r.pre_keyframe) {
    ++pre_keyframe_;
    pre_keyframe_yes_ += yes;
  }
  for (int i = 0; i < kAxes; ++i) {
    const AxisClause& c = r.axes[i];
    if (!c.present() || yes) continue;
    const Axis axis = static_cast<Axis>(i);
    by_axis_[std::string(axis_name(axis))][language_.directions.word({axis, c.sign})]
            [c.magnitude == Magnitude::kLarge ? "large" : "small"]++;
  }
  answers_[r.answer]++;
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
