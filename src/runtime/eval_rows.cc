#include "runtime/eval_rows.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include "core/json_limits.h"
#include "core/strings.h"
#include "sim/taxonomy_classes.h"

namespace fpc::runtime {

// A configuration's or task's name as it may stand in a file name: letters, digits and _ + - .,
// not starting with a dot (so never "..", never a separator).
bool file_safe_name(const std::string& s) {
  if (s.empty() || s.size() > 128 || s[0] == '.') return false;
  for (const char c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '+' && c != '-' && c != '.') return false;
  return true;
}

std::string sheet_file(const nlohmann::json& row) {
  const std::string config = row.at("config").get<std::string>(), task = row.at("task").get<std::string>();
  const int trial = row.at("trial").get<int>();
  if (!file_safe_name(config) || !file_safe_name(task) || trial < 0)  // checked by the readers; never a path outside
    throw std::invalid_argument("a contact sheet for configuration '" + truncate(config, 80) + "', task '" +
                                truncate(task, 80) + "', trial " + std::to_string(trial) + ": not a file name");
  return "sheets/" + config + "_" + task + "_trial" + std::to_string(trial) + ".png";
}

void check_episode_row(const nlohmann::json& row, const nlohmann::json& header, const std::string& where) {
  if (!row.is_object()) throw std::runtime_error(where + ": not an episode row (" + json_brief(row) + ")");
  auto field = [&](const char* key) -> const nlohmann::json& {
    if (!row.contains(key)) throw std::runtime_error(where + ": no field '" + key + "'");
    return row[key];
  };
  const nlohmann::json& config = field("config");
  const auto& order = header.at("config_order");
  if (!config.is_string() || std::find(order.begin(), order.end(), config) == order.end())
    throw std::runtime_error(where + ": field 'config' " + json_brief(config) +
                             " is not one of the run's configurations (" + order.dump() + ")");
  const nlohmann::json& task = field("task");
  const auto& tasks = header.at("options").at("tasks");
  if (!task.is_string() || std::find(tasks.begin(), tasks.end(), task) == tasks.end())
    throw std::runtime_error(where + ": field 'task' " + json_brief(task) + " is not one of the run's tasks (" +
                             tasks.dump() + ")");
  const nlohmann::json& trial = field("trial");
  const int trials = header.at("options").at("trials").get<int>();
  if (!trial.is_number_integer() || trial.get<std::int64_t>() < 0 || trial.get<std::int64_t>() >= trials)
    throw std::runtime_error(where + ": field 'trial' " + json_brief(trial) + " is not a trial of the run (0 to " +
                             std::to_string(trials - 1) + ")");
  // The failure taxonomy's fields become columns of the tables: a known class or null, and facts
  // as an object. A row of a log from before the taxonomy has neither ("not classified").
  if (row.contains("failure")) {
    const nlohmann::json& failure = row["failure"];
    const auto& names = sim::failure_class_names();
    if (!failure.is_null() &&
        (!failure.is_string() || std::find(names.begin(), names.end(), failure.get<std::string>()) == names.end()))
      throw std::runtime_error(where + ": field 'failure' " + json_brief(failure) +
                               " is not a class of the failure taxonomy (never closed, ..., other) nor null");
  }
  if (row.contains("failure_facts") && !row["failure_facts"].is_object())
    throw std::runtime_error(where + ": field 'failure_facts' " + json_brief(row["failure_facts"]) +
                             " is not an object");
  const nlohmann::json& job = field("job");
  if (!job.is_number_integer() || job.get<std::int64_t>() < 0 || job.get<std::int64_t>() > (1 << 30))
    throw std::runtime_error(where + ": field 'job' " + json_brief(job) + " is not an episode's index in the grid");
}

}  // namespace fpc::runtime
