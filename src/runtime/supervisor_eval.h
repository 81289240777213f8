// `fpc eval-supervisor`: any supervisor backend (embedded, or a VLM behind an OpenAI-compatible
// server) scored on failure records (gen-data or `sim failures` output) against their labels:
// Yes/No accuracy, exact answers, direction and magnitude of the corrections, unparsable
// answers, beside the always-Yes and majority-answer baselines (the paper's "which VLM" table).
// Requests run in parallel; every record's answer goes to a JSONL file, so two models can be
// compared record by record.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "runtime/supervisor_client.h"
#include "supervisor/language.h"

namespace fpc::runtime {

struct SupervisorEvalOptions {
  std::vector<std::string> data;            // gen-data / sim failures output directories
  std::string backend = "embedded";         // embedded | openai
  std::string model = "models/supervisor";  // embedded: the model directory
  OpenAiOptions openai;                     // openai: the server
  int concurrency = 1;                      // requests in flight (openai) / model copies (embedded)
  int threads = 1;                          // torch threads per embedded copy
  // The camera the supervisor was trained on: embedded from its config.json; openai from here
  // (empty: not checked). The records' camera must match unless `force`.
  std::string camera;
  bool force = false;
  std::string out;  // the summary JSON; empty: beside the first data directory
  LanguageConfig language;
};

// Scores the records, writes the summary JSON and, beside it, a .jsonl of every answer, and
// returns the summary (with "written_to" and "answers_file").
nlohmann::json run_supervisor_eval(const SupervisorEvalOptions& options);

// The camera an embedded supervisor model was trained on (config.json "camera"; empty if unknown).
std::string supervisor_model_camera(const std::string& model_dir);

// The camera the loop shows the supervisor (--supervisor-camera): "auto" is the embedded model's
// own camera, and image_0 for a served VLM (gen-data's camera, what a VLM fine-tuned on its
// output saw). An explicit camera that is not the embedded model's is refused unless `force`
// (then a loud warning).
std::string resolve_supervisor_camera(const std::string& requested, const std::string& backend,
                                      const std::string& model_dir, bool force);

// The language an embedded supervisor answers in (config.json "language"; the default for
// models older than the field).
LanguageConfig supervisor_model_language(const std::string& model_dir);
// The loop's language: an embedded supervisor's own when the options left the default, and a
// refusal when they ask for another (its answers would not parse). Other backends: `requested`.
LanguageConfig resolve_supervisor_language(const LanguageConfig& requested, const std::string& backend,
                                           const std::string& model_dir);

}  // namespace fpc::runtime
