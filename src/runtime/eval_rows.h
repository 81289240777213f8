// The names an fpc eval output's rows carry into file paths (contact sheets are
// sheets/<config>_<task>_trial<N>.png), checked before they become paths: `fpc eval merge` reads
// them from shards it did not write, and a shard's "config": "../../../esc/" once wrote outside
// --out. A fuzz target runs these alone (fuzz/eval_rows.cc).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace fpc::runtime {

// Letters, digits and _ + - ., not starting with a dot, at most 128 characters.
bool file_safe_name(const std::string& name);

// "sheets/<config>_<task>_trial<N>.png"; std::invalid_argument when a name is not file-safe or
// the trial is negative.
std::string sheet_file(const nlohmann::json& row);

// A row of a shard's episodes.jsonl against its run's header (results.json: config_order,
// options.tasks, options.trials): config, task and trial must be the run's, job an index; failure,
// where present, a class of the failure taxonomy or null, and failure_facts an object.
// std::runtime_error naming `where` (file and line) and the field.
void check_episode_row(const nlohmann::json& row, const nlohmann::json& header, const std::string& where);

}  // namespace fpc::runtime
