#include "runtime/eval.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/json_limits.h"
#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "core/shard.h"
#include "core/strings.h"
#include "data/jpeg.h"
#include "data/png.h"
#include "data/rlds_writer.h"
#include "runtime/eval_rows.h"
#include "runtime/eval_stats.h"
#include "runtime/policy_loader.h"
#include "runtime/sim_env.h"
#include "runtime/supervisor_eval.h"
#include "sim/episode.h"
#include "sim/recorder.h"
#include "sim/video.h"

namespace fpc::runtime {

namespace fs = std::filesystem;

std::pair<double, double> wilson_interval(int k, int n) {
  if (n <= 0) return {0.0, 1.0};
  const double z = 1.959963984540054, p = static_cast<double>(k) / n, z2n = z * z / n;
  const double center = (p + z2n / 2) / (1 + z2n);
  const double half = z * std::sqrt(p * (1 - p) / n + z2n / (4.0 * n)) / (1 + z2n);
  return {std::max(0.0, center - half), std::min(1.0, center + half)};
}

std::uint64_t split_seed(const std::string& split) {
  if (split == "tune") return kTuneSeed;
  if (split == "test") return kTestSeed;
  throw std::invalid_argument("--split '" + split + "': expected tune or test");
}

EvalConfig resolve_config(const std::string& spec, const EvalOptions& o) {
  EvalConfig c;
  c.name = spec;
  c.controller = o.controller;
  c.supervisor = o.supervisor;
  c.supervisor_model = o.supervisor_model;
  std::vector<std::string> parts;
  std::stringstream ss(spec);
  for (std::string p; std::getline(ss, p, '+');) parts.push_back(p);
  if (parts.empty() || parts[0].empty()) throw std::invalid_argument("eval config '" + spec + "': empty name");
  const std::string& base = parts[0];
  if (base == "fpc") {
  } else if (base == "no-supervisor") {
    c.supervised = false;
  } else if (base == "no-correction") {
    c.controller.correction = false;
  } else if (base == "no-correction-data") {
    if (o.no_correction_model.empty())
      throw std::invalid_argument("eval config '" + spec +
                                  "': needs --no-correction-model DIR, a supervisor trained on --no-correction data");
    c.supervisor = "embedded";  // a supervisor trained on Yes/No-only data
    c.supervisor_model = o.no_correction_model;
  } else if (base == "no-examples") {
    c.controller.prompt.examples = false;
  } else if (base == "latest" || base == "mean" || base == "no-decay" || base == "act" || base == "adaptive") {
    c.controller.fusion.method = parse_fusion_method(base);
  } else {
    throw std::invalid_argument(
        "eval config '" + spec +
        "': unknown base (fpc, no-supervisor, no-correction, no-correction-data, no-examples, latest, mean, "
        "no-decay, act, adaptive)");
  }
  for (std::size_t i = 1; i < parts.size(); ++i) {
    const std::string& m = parts[i];
    if (m == "perturb") {
      if (!o.perturb.enabled())
        throw std::invalid_argument("eval config '" + spec + "': +perturb needs --perturb MIN:MAX");
      c.perturb = true;
    } else if (m == "oracle") {
      c.supervisor = "oracle";
    } else if (m == "cross") {
      if (o.cross_model.empty())
        throw std::invalid_argument("eval config '" + spec + "': +cross needs --cross-model DIR");
      c.supervisor = "embedded";
      c.supervisor_model = o.cross_model;
    } else if (m == "paper" || m == "hold" || m == "still") {
      c.controller.mode = parse_correction_mode(m);
    } else if (m == "lookahead") {
      if (c.controller.lookahead == 0) c.controller.lookahead = 5;
    } else if (m == "hesitation" || m == "after-grasp") {
      if (!c.controller.trigger.uses(m)) c.controller.trigger.names.push_back(m);
    } else if (m == "regrasp") {
      c.controller.regrasp = true;
    } else if (m == "commit") {
      c.controller.commit = true;
    } else {
      throw std::invalid_argument("eval config '" + spec + "': unknown modifier '+" + m +
                                  "' (perturb, oracle, paper, hold, still, lookahead, hesitation, after-grasp, "
                                  "regrasp, commit, cross)");
    }
  }
  // fpc's corrections that last: regrasp answers the after-grasp trigger's No (added when not
  // named); both hold, which paper mode does not.
  if (c.controller.regrasp && !c.controller.trigger.uses("after-grasp"))
    c.controller.trigger.names.push_back("after-grasp");
  for (const auto& [on, name] : {std::pair{c.controller.regrasp, "regrasp (+regrasp, --regrasp)"},
                                 std::pair{c.controller.commit, "commit (+commit, --commit)"}})
    if (on && c.controller.mode == CorrectionMode::kPaper)
      throw std::invalid_argument("eval config '" + spec + "': " + name +
                                  " needs correction mode hold or still (--correction-mode, +hold, +still), not paper");
  if (c.supervised && c.supervisor != "embedded" && c.supervisor != "oracle" && c.supervisor != "openai")
    throw std::invalid_argument("--supervisor '" + c.supervisor + "': expected embedded, oracle or openai");
  return c;
}

namespace {

struct EpisodeJobSpec {
  sim::TaskFamily family;
  int trial;
  int config;
  int index;  // in the whole grid
};

struct EpisodeOut {
  nlohmann::json row;
  std::vector<double> keyframe_ms, step_ms;
  std::vector<Frame> frames;
  std::string example;  // RLDS, when recording
  bool corrected_success = false;
};

struct Worker {
  std::unique_ptr<sim::SimWorker> sim;
  std::unique_ptr<learn::PolicyBackend> policy;
  std::map<std::string, std::unique_ptr<Supervisor>> embedded;  // by model directory
  std::unique_ptr<Supervisor> openai;
};

// The hand's offset from the expert's grasp pose when the gripper first closed (null: never).
nlohmann::json first_close(const sim::TaskMetrics& m) {
  if (!m.closed) return nullptr;
  const sim::Pose& o = m.close_offset;
  nlohmann::json j = {{"x", o.x}, {"y", o.y}, {"z", o.z}, {"yaw", o.yaw}};
  if (!m.close_block.empty()) {
    j["nearest_block"] = m.close_block;
    j["on_target"] = m.close_on_target;
  }
  return j;
}

// The failure taxonomy's reading of an episode (sim/taxonomy.h): its class (null for a success)
// and the facts it rests on, as episodes.jsonl holds them.
void add_failure(const Outcome& outcome, nlohmann::json& row) {
  if (!outcome.reading) return;  // no taxonomy: the row is "not classified"
  const sim::FailureReading& r = *outcome.reading;
  const sim::FailureFacts& f = r.facts;
  auto step = [](int s) { return s < 0 ? nlohmann::json(nullptr) : nlohmann::json(s); };
  auto name = [](const std::string& n) { return n.empty() ? nlohmann::json(nullptr) : nlohmann::json(n); };
  row["failure"] = r.failure ? nlohmann::json(sim::to_string(*r.failure)) : nlohmann::json(nullptr);
  row["failure_facts"] = {{"object", f.object},
                          {"first_close_step", step(f.first_close_step)},
                          {"held_steps", f.held_steps},
                          {"held_other", name(f.held_other)},
                          {"slip_step", step(f.slip_step)},
                          {"placed_step", step(f.placed_step)},
                          {"held_at_end", f.held_at_end},
                          {"knocked", name(f.knocked)},
                          {"goal_gap_m", f.goal_gap_m},
                          {"nearly_met", f.nearly_met},
                          {"observe_ms", std::round(f.observe_ms * 1e5) / 1e5}};
}

// Of one configuration's rows: how many failed, and how many of those fell in each class (then
// "not classified": a row of a log from before the taxonomy).
nlohmann::json failure_counts(const nlohmann::json& episodes, const std::string& config) {
  int failed = 0;
  std::map<std::string, int> counts;
  for (const auto& name : sim::failure_class_names()) counts[name] = 0;
  counts[sim::kNotClassified] = 0;
  for (const auto& e : episodes) {
    if (e["config"] != config || e["success"].get<bool>()) continue;
    ++failed;
    const auto it = e.find("failure");
    ++counts[it != e.end() && it->is_string() ? it->get<std::string>() : std::string(sim::kNotClassified)];
  }
  return {{"failed", failed}, {"classes", counts}};
}

// The taxonomy's own cost a step, over a configuration's rows that timed it: its mean, and its
// share of a whole step (the controller's latency, rendering and physics). A timing: results.json
// has it under the configuration's latency.
nlohmann::json taxonomy_cost(const nlohmann::json& episodes, const std::string& config) {
  double observe = 0, step = 0, most = 0;
  int n = 0;
  for (const auto& e : episodes) {
    if (e["config"] != config || !e.contains("failure_facts") || !e.contains("env_ms_per_step") ||
        e["steps"].get<int>() == 0)
      continue;
    const double o = e["failure_facts"].value("observe_ms", 0.0);
    double latency = 0;
    for (const char* key : {"step_ms", "keyframe_ms"})
      for (const auto& v : e[key]) latency += v.get<double>();
    observe += o;
    most = std::max(most, o);
    step += latency / e["steps"].get<int>() + e["env_ms_per_step"].get<double>();
    ++n;
  }
  if (n == 0) return nullptr;
  return {{"episodes", n},
          {"observe_ms", observe / n},
          {"observe_ms_max", most},
          {"step_ms", step / n},
          {"share", step > 0 ? observe / step : 0.0}};
}

sim::EpisodeResult to_episode_result(const SimEnv& env, const EpisodeLog& log, bool png) {
  sim::EpisodeResult r;
  r.task = env.task();
  r.metrics = env.metrics();
  r.perturbations = log.disturbances;
  auto index = [&](const char* camera) {
    return static_cast<std::size_t>(std::find(log.cameras.begin(), log.cameras.end(), camera) - log.cameras.begin());
  };
  const std::size_t i0 = index("image_0"), i1 = index("image_1");
  for (std::size_t t = 0; t < log.recorded.size(); ++t) {
    const RecordedStep& s = log.recorded[t];
    sim::StepRecord step;
    const Frame& a = s.observation.images.at(i0);
    const Frame& b = s.observation.images.at(i1);
    step.image_0 = png ? encode_png(a.rgb.data(), a.width, a.height) : encode_jpeg(a.rgb.data(), a.width, a.height, 90);
    step.image_1 = png ? encode_png(b.rgb.data(), b.width, b.height) : encode_jpeg(b.rgb.data(), b.width, b.height, 90);
    step.state = s.observation.state;
    step.action = s.action;
    step.is_first = t == 0;
    step.is_last = t + 1 == log.recorded.size();
    step.is_terminal = step.is_last && log.outcome.success;
    step.reward = step.is_terminal ? 1.0f : 0.0f;
    r.steps.push_back(std::move(step));
  }
  return r;
}

// Where the gripper first closed in the block tasks (drawer excluded): how often on the named
// block, and there the median offsets from the expert's grasp pose. Grasps that fail split into
// "the wrong block" (grounding) and "the right block, badly" (precision, timing).
nlohmann::json first_close_summary(const nlohmann::json& episodes, const std::string& config) {
  int n = 0, closed = 0, on_target = 0;
  std::vector<double> xy, z;
  for (const auto& e : episodes) {
    if (e["config"] != config || e["task"] == "drawer") continue;
    ++n;
    const auto& f = e["first_close"];
    if (f.is_null()) continue;
    ++closed;
    if (!f.value("on_target", false)) continue;
    ++on_target;
    xy.push_back(std::hypot(f["x"].get<double>(), f["y"].get<double>()));
    z.push_back(f["z"].get<double>());
  }
  return {{"episodes", n},
          {"closed", closed},
          {"on_target", on_target},
          {"median_xy_offset_m", on_target ? nlohmann::json(percentile(xy, 0.5)) : nlohmann::json(nullptr)},
          {"median_z_offset_m", on_target ? nlohmann::json(percentile(z, 0.5)) : nlohmann::json(nullptr)}};
}

nlohmann::json latency_summary(const std::vector<double>& ms) {
  const double mean = ms.empty() ? 0 : std::accumulate(ms.begin(), ms.end(), 0.0) / static_cast<double>(ms.size());
  return {{"steps", ms.size()}, {"mean_ms", mean}, {"p50_ms", percentile(ms, 0.5)}, {"p95_ms", percentile(ms, 0.95)}};
}

nlohmann::json rate(int k, int n) {
  const auto [lo, hi] = wilson_interval(k, n);
  return {{"k", k}, {"n", n}, {"rate", n ? static_cast<double>(k) / n : 0.0}, {"ci95", {lo, hi}}};
}

// Per-step latencies in episodes.jsonl, to the microsecond (`fpc eval merge` summarises them).
nlohmann::json rounded(const std::vector<double>& ms) {
  nlohmann::json a = nlohmann::json::array();
  for (double v : ms) a.push_back(std::round(v * 1000) / 1000);
  return a;
}

bool corrected_success(const nlohmann::json& row) {
  return row["corrections"].get<int>() > 0 && row["success"].get<bool>();
}

// The contact sheets of a run: in grid order, up to (sheets + 1) / 2 episodes the supervisor
// corrected into a success, then the first failure and the first success. A function of the
// ordered episode rows alone, so a merge of shards picks exactly what one run picks.
nlohmann::json select_sheets(const nlohmann::json& rows, int sheets) {
  int corrected = 0, failed = 0, succeeded = 0;
  nlohmann::json list = nlohmann::json::array();
  for (const auto& e : rows) {
    const bool success = e["success"];
    std::string why;
    if (corrected_success(e) && corrected < (sheets + 1) / 2) {
      why = "the supervisor corrected it, success";
      ++corrected;
    } else if (!success && !failed && sheets > 1) {
      why = "failure";
      ++failed;
    } else if (success && !succeeded && sheets > 2) {
      why = "success";
      ++succeeded;
    }
    if (why.empty() || static_cast<int>(list.size()) >= sheets) continue;
    list.push_back({{"title", e["config"].get<std::string>() + ", " + e["task"].get<std::string>() + " trial " +
                                  std::to_string(e["trial"].get<int>()) + ": " + why + " (\"" +
                                  e["instruction"].get<std::string>() + "\")"},
                    {"file", sheet_file(e)}});
  }
  return list;
}

// The episodes of one process (a shard, or the whole grid) whose frames may end up on a sheet:
// every episode select_sheets could pick from any merge of shards is among its own shard's first
// M corrected successes, first M + 1 successes or first failure (M = (sheets + 1) / 2).
class SheetCandidates {
 public:
  explicit SheetCandidates(int sheets) : sheets_(sheets) {}
  bool keep(const nlohmann::json& row) {
    if (sheets_ <= 0) return false;
    const int m = (sheets_ + 1) / 2;
    const bool success = row["success"];
    bool keep = false;
    if (corrected_success(row) && corrected_ < m) keep = true, ++corrected_;
    if (success && succeeded_ < m + 1) keep = true, ++succeeded_;
    if (!success && failed_ < 1) keep = true, ++failed_;
    return keep;
  }

 private:
  int sheets_, corrected_ = 0, succeeded_ = 0, failed_ = 0;
};

void remove_unselected_sheets(const std::string& out, const nlohmann::json& selected) {
  std::set<std::string> keep;
  for (const auto& s : selected) keep.insert(s["file"].get<std::string>());
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(fs::path(out) / "sheets", ec))
    if (entry.path().extension() == ".png" && !keep.count("sheets/" + entry.path().filename().string()))
      fs::remove(entry.path(), ec);
}

// The task families the --cross-model supervisor was trained on (its config.json "families").
nlohmann::json cross_families(const EvalOptions& o) {
  if (o.cross_model.empty()) return nullptr;
  const fs::path config = fs::path(o.cross_model) / "config.json";
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(config.string()));
  } catch (const std::exception& e) {
    throw std::invalid_argument("--cross-model '" + o.cross_model + "': " + e.what());
  }
  if (!j.contains("families") || !j["families"].is_array() || j["families"].empty())
    throw std::invalid_argument(
        "--cross-model '" + o.cross_model + "': " + config.string() +
        " names no task families (train it with fpc train supervisor on fpc sim failures data)");
  return j["families"];
}

// The cross-platform table: per family, whether the +cross supervisor saw it in training, and
// the task success of no-supervisor, fpc (a supervisor trained on every family) and fpc+cross;
// paired differences over the unseen families.
nlohmann::json cross_platform(const nlohmann::json& header, const nlohmann::json& episodes) {
  const auto& seen = header["options"]["cross_families"];
  if (!seen.is_array()) return nullptr;
  nlohmann::json rows = nlohmann::json::array();
  std::map<std::string, std::vector<int>> unseen;  // config -> successes on unseen families, paired order
  for (const auto& task : header["options"]["tasks"]) {
    const bool was_seen = std::find(seen.begin(), seen.end(), task) != seen.end();
    nlohmann::json row = {{"task", task}, {"seen", was_seen}};
    for (const char* config : {"no-supervisor", "fpc", "fpc+cross"}) {
      int k = 0, n = 0;
      for (const auto& e : episodes) {
        if (e["config"] != config || e["task"] != task) continue;
        ++n;
        k += e["success"].get<bool>();
        if (!was_seen) unseen[config].push_back(e["success"].get<bool>());
      }
      row[config] = rate(k, n);
    }
    rows.push_back(row);
  }
  nlohmann::json out = {{"model", header["options"]["cross_model"]}, {"families_seen", seen}, {"tasks", rows}};
  if (!unseen["fpc+cross"].empty()) {
    out["unseen"] = {{"fpc+cross vs no-supervisor", paired(unseen["fpc+cross"], unseen["no-supervisor"])},
                     {"fpc+cross vs fpc", paired(unseen["fpc+cross"], unseen["fpc"])}};
  }
  return out;
}

// What defines a run (results.json "options", "config_order", "not_applicable" and each
// configuration's resolved settings): two outputs with equal headers ran the same grid.
nlohmann::json eval_header(const EvalOptions& o, const std::vector<EvalConfig>& configs,
                           const std::vector<std::string>& names, const nlohmann::json& not_applicable) {
  const ControllerConfig& c = o.controller;
  nlohmann::json options = {{"tasks", nlohmann::json::array()},
                            {"trials", o.trials},
                            {"split", o.split},
                            {"seed", o.seed},
                            {"seeds", {o.seed, o.seed + static_cast<std::uint64_t>(o.trials) - 1}},
                            {"shard", std::to_string(o.shard_index) + "/" + std::to_string(o.shard_count)},
                            {"policy", o.policy},
                            {"supervisor", o.supervisor},
                            {"supervisor_model", o.supervisor_model},
                            {"no_correction_model", o.no_correction_model},
                            {"cross_model", o.cross_model},
                            {"cross_families", cross_families(o)},
                            {"supervisor_camera", c.supervisor_camera},
                            {"perturb", {{"min", o.perturb.min}, {"max", o.perturb.max}}},
                            {"correction_mode", to_string(c.mode)},
                            {"max_retries", c.max_retries},
                            {"step_growth", c.step_growth},
                            {"settle_steps", c.settle_steps},
                            {"lift", c.lift},
                            {"correction_steps", c.correction_steps},
                            {"small_step", c.steps.small_step},
                            {"large_step", c.steps.large_step},
                            {"lookahead", c.lookahead},
                            {"replan", c.replan},
                            {"on_failure", to_string(c.on_failure)},
                            {"on_policy_failure", to_string(c.on_policy_failure)},
                            {"fusion", to_string(c.fusion.method)},
                            {"fusion_history", c.fusion.history},  // 0: the chunk length
                            {"alpha", c.fusion.alpha},
                            {"lambda", c.fusion.lambda},
                            {"delta_g", c.trigger.delta_g},
                            {"triggers", c.trigger.names},
                            {"max_translation", c.safety.max_translation},
                            {"debounce", c.safety.debounce_steps},
                            {"image_size", o.image_size},
                            {"expert_noise", o.expert_noise},
                            {"sheets", o.sheets},
                            {"jobs", o.jobs},
                            {"variant", o.variant}};
  for (auto f : o.families) options["tasks"].push_back(sim::to_string(f));
  // fpc's added triggers' parameters, where a configuration runs them (a run of the paper's
  // trigger alone has none to name).
  for (const auto& cfg : configs) {
    const TriggerConfig& tc = cfg.controller.trigger;
    if (tc.uses("hesitation"))
      options["hesitation"] = {{"steps", tc.hesitation.steps},
                               {"motion", tc.hesitation.motion},
                               {"cooldown", tc.hesitation.cooldown},
                               {"rule", to_string(tc.hesitation.rule)},
                               {"agreement", tc.hesitation.agreement}};
    if (tc.uses("after-grasp"))
      options["after_grasp"] = {{"steps", tc.after_grasp.steps}, {"min_closure", tc.after_grasp.min_closure}};
    // fpc's corrections that last, where a configuration carries them out
    const ControllerConfig& cc = cfg.controller;
    if (cc.regrasp)
      options["regrasp"] = {{"open_steps", cc.regrasp_open_steps},
                            {"lift", cc.regrasp_lift},
                            {"lift_steps", cc.regrasp_lift_steps},
                            {"max_regrasps", cc.max_regrasps},
                            {"close_unasked", cc.regrasp_close_unasked}};
    if (cc.commit) options["commit"] = true;
  }
  nlohmann::json meta = nlohmann::json::array();
  for (const auto& cfg : configs) {
    meta.push_back({{"name", cfg.name},
                    {"supervised", cfg.supervised},
                    {"supervisor", cfg.supervised ? cfg.supervisor : "none"},
                    {"perturb", cfg.perturb},
                    {"fusion", to_string(cfg.controller.fusion.method)},
                    {"correction_mode", to_string(cfg.controller.mode)},
                    {"triggers", cfg.controller.trigger.names}});
    for (const auto& [key, on] :
         {std::pair{"regrasp", cfg.controller.regrasp}, std::pair{"commit", cfg.controller.commit}})
      if (on) meta.back()[key] = true;  // named only when on: a run from before them had neither
  }
  return {{"options", options}, {"config_order", names}, {"not_applicable", not_applicable}, {"configs", meta}};
}

nlohmann::json header_of(const nlohmann::json& results) {
  // An output written before fpc had triggers other than the paper's ran that one alone.
  const nlohmann::json paper_trigger = nlohmann::json::array({"gripper"});
  nlohmann::json meta = nlohmann::json::array();
  for (const auto& name : results.at("config_order")) {
    const auto& c = results.at("configs").at(name.get<std::string>());
    meta.push_back({{"name", name},
                    {"supervised", c.at("supervised")},
                    {"supervisor", c.at("supervisor")},
                    {"perturb", c.at("perturb")},
                    {"fusion", c.at("fusion")},
                    {"correction_mode", c.at("correction_mode")},
                    {"triggers", c.value("triggers", paper_trigger)}});
    for (const char* key : {"regrasp", "commit"})
      if (c.contains(key)) meta.back()[key] = c.at(key);
  }
  nlohmann::json options = results.at("options");
  if (options.is_object() && !options.contains("triggers")) options["triggers"] = paper_trigger;
  return {{"options", options},
          {"config_order", results.at("config_order")},
          {"not_applicable", results.at("not_applicable")},
          {"configs", meta}};
}

// Equal runs: everything but the number of parallel jobs (and, for shards of one grid, the shard).
bool same_run(const nlohmann::json& results, nlohmann::json header, bool any_shard = false) {
  nlohmann::json other = header_of(results);
  for (nlohmann::json* h : {&header, &other}) {
    (*h)["options"].erase("jobs");
    if (any_shard) (*h)["options"].erase("shard");
  }
  return other == header;
}

// Tables, comparisons and sheets of a run from its header and its episode rows in grid order.
nlohmann::json summarize_eval(const nlohmann::json& header, const nlohmann::json& episodes) {
  nlohmann::json results;
  results["options"] = header["options"];
  const auto& tasks = header["options"]["tasks"];
  std::map<std::string, std::vector<int>> success_by_config;  // in (family, trial) order
  for (const auto& meta : header["configs"]) {
    const std::string name = meta["name"];
    nlohmann::json cj;
    int all_k = 0, all_g = 0, all_n = 0, calls = 0, failures = 0, corrections = 0, disturbances = 0, stopped = 0;
    int policy_failures = 0, regrasps = 0, commits = 0;
    std::map<std::string, int> kinds;
    const nlohmann::json triggers = meta.value("triggers", nlohmann::json::array({"gripper"}));
    std::map<std::string, TriggerCounts> by_trigger;
    for (const auto& trigger : triggers) by_trigger[trigger.get<std::string>()];
    std::vector<double> keyframe_ms, step_ms;
    double rate_sum = 0, grasp_sum = 0;
    for (const auto& task : tasks) {
      int k = 0, g = 0, cnt = 0;
      for (const auto& e : episodes) {
        if (e["config"] != name || e["task"] != task) continue;
        ++cnt;
        k += e["success"].get<bool>();
        g += e["grasped"].get<bool>();
        calls += e["supervisor_calls"].get<int>();
        failures += e["supervisor_failures"].get<int>();
        policy_failures += e["policy_failures"].get<int>();
        corrections += e["corrections"].get<int>();
        regrasps += e.value("regrasps", 0);  // rows from before them have none
        commits += e.value("commits", 0);
        disturbances += e["disturbances"].get<int>();
        stopped += e["stopped"].get<bool>();
        for (const auto& [kind, v] : e["answers"].items()) kinds[kind] += v.get<int>();
        if (e.contains("calls_by_trigger"))
          for (const auto& [trigger, v] : e["calls_by_trigger"].items()) {
            TriggerCounts& n = by_trigger[trigger];
            n.calls += v.at("calls").get<int>();
            n.nos += v.at("nos").get<int>();
            n.corrections += v.at("corrections").get<int>();
          }
        for (const auto& v : e["keyframe_ms"]) keyframe_ms.push_back(v.get<double>());
        for (const auto& v : e["step_ms"]) step_ms.push_back(v.get<double>());
        success_by_config[name].push_back(e["success"].get<bool>());
      }
      cj["tasks"][task.get<std::string>()] = {{"grasp", rate(g, cnt)}, {"task", rate(k, cnt)}};
      all_k += k;
      all_g += g;
      all_n += cnt;
      rate_sum += cnt ? static_cast<double>(k) / cnt : 0;
      grasp_sum += cnt ? static_cast<double>(g) / cnt : 0;
    }
    const double nf = static_cast<double>(tasks.size());
    cj["average"] = {{"task", rate(all_k, all_n)}, {"grasp", rate(all_g, all_n)}};
    cj["average"]["task"]["rate"] = rate_sum / nf;
    cj["average"]["grasp"]["rate"] = grasp_sum / nf;
    cj["episodes"] = all_n;
    for (const char* key : {"supervised", "supervisor", "perturb", "fusion", "correction_mode"}) cj[key] = meta[key];
    cj["triggers"] = triggers;
    for (const char* key : {"regrasp", "commit"})
      if (meta.contains(key)) cj[key] = meta[key];
    cj["supervisor_calls_per_episode"] = all_n ? static_cast<double>(calls) / all_n : 0.0;
    cj["corrections_per_episode"] = all_n ? static_cast<double>(corrections) / all_n : 0.0;
    cj["regrasps_per_episode"] = all_n ? static_cast<double>(regrasps) / all_n : 0.0;
    cj["commits_per_episode"] = all_n ? static_cast<double>(commits) / all_n : 0.0;
    cj["supervisor_failures"] = failures;
    cj["policy_failures"] = policy_failures;
    cj["disturbances"] = disturbances;
    cj["stopped"] = stopped;
    cj["answers"] = kinds;
    for (const auto& [trigger, n] : by_trigger) {
      auto per_episode = [&](int k) { return all_n ? static_cast<double>(k) / all_n : 0.0; };
      cj["calls_by_trigger"][trigger] = {{"calls", n.calls},
                                         {"nos", n.nos},
                                         {"corrections", n.corrections},
                                         {"calls_per_episode", per_episode(n.calls)},
                                         {"nos_per_episode", per_episode(n.nos)},
                                         {"corrections_per_episode", per_episode(n.corrections)}};
    }
    cj["first_close"] = first_close_summary(episodes, name);
    cj["failures"] = failure_counts(episodes, name);
    cj["latency"] = {{"non_keyframe", latency_summary(step_ms)},
                     {"keyframe", latency_summary(keyframe_ms)},
                     {"failure_taxonomy", taxonomy_cost(episodes, name)}};
    results["configs"][name] = cj;
  }
  const std::vector<std::string> names = header["config_order"];
  results["config_order"] = names;
  results["not_applicable"] = header["not_applicable"];
  results["episodes"] = episodes.size();
  nlohmann::json comparisons = nlohmann::json::object();
  auto compare = [&](const std::string& a, const std::string& b) {
    if (success_by_config.count(a) && success_by_config.count(b))
      comparisons[a + " vs " + b] = paired(success_by_config[a], success_by_config[b]);
  };
  compare("fpc", "no-supervisor");
  compare("fpc+perturb", "no-supervisor+perturb");
  for (const auto& c : names)
    if (c != "fpc" && c != "no-supervisor") compare("fpc", c);
  results["comparisons"] = comparisons;
  auto avg = [&](const std::string& c) -> double {
    return results["configs"].contains(c) ? results["configs"][c]["average"]["task"]["rate"].get<double>() : NAN;
  };
  if (results["configs"].contains("fpc+perturb") && results["configs"].contains("no-supervisor+perturb"))
    results["disturbance_drop"] = {{"no-supervisor", avg("no-supervisor") - avg("no-supervisor+perturb")},
                                   {"fpc", avg("fpc") - avg("fpc+perturb")}};
  results["sheets"] = select_sheets(episodes, header["options"]["sheets"].get<int>());
  if (header["options"].contains("cross_families") && header["options"]["cross_families"].is_array())
    results["cross_platform"] = cross_platform(header, episodes);
  return results;
}

// results.json (last: its presence means the output is complete), episodes.csv / .jsonl,
// results.md and report.html.
void write_eval_outputs(const std::string& out, const nlohmann::json& results, const nlohmann::json& episodes) {
  // A server's error text may be cut inside a UTF-8 character: such bytes become U+FFFD, they
  // never stop the writer.
  constexpr auto kReplace = nlohmann::json::error_handler_t::replace;
  fs::create_directories(out);
  std::ostringstream csv;
  csv << "config,task,trial,seed,success,grasped,steps,stopped,keyframes,disturbances,supervisor_calls,corrections,"
         "supervisor_failures,policy_ms_per_step\n";
  for (const auto& e : episodes)
    csv << e["config"].get<std::string>() << ',' << e["task"].get<std::string>() << ',' << e["trial"] << ','
        << e["seed"] << ',' << int(e["success"].get<bool>()) << ',' << int(e["grasped"].get<bool>()) << ','
        << e["steps"] << ',' << int(e["stopped"].get<bool>()) << ',' << e["keyframes"] << ',' << e["disturbances"]
        << ',' << e["supervisor_calls"] << ',' << e["corrections"] << ',' << e["supervisor_failures"] << ','
        << e["policy_ms_per_step"].get<double>() << '\n';
  write_file_atomic((fs::path(out) / "episodes.csv").string(), csv.str());
  std::ostringstream jl;
  for (const auto& e : episodes) jl << e.dump(-1, ' ', false, kReplace) << '\n';
  write_file_atomic((fs::path(out) / "episodes.jsonl").string(), jl.str());
  write_file_atomic((fs::path(out) / "results.md").string(), results_markdown(results));
  write_file_atomic((fs::path(out) / "report.html").string(), results_html(results));
  write_file_atomic((fs::path(out) / "results.json").string(), results.dump(2, ' ', false, kReplace) + "\n");
}

}  // namespace

nlohmann::json call_json(const SupervisorCall& call) {
  return {
      {"step", call.step}, {"trigger", call.trigger}, {"event", to_string(call.event)}, {"kind", to_string(call.kind)},
      {"text", call.text}, {"early", call.early},     {"wait_ms", 1000 * call.wait_s}};
}

nlohmann::json trigger_counts_json(const EpisodeLog& log) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [trigger, n] : log.by_trigger)
    out[trigger] = {{"calls", n.calls}, {"nos", n.nos}, {"corrections", n.corrections}};
  return out;
}

nlohmann::json run_eval(const EvalOptions& o) {
  if (o.out.empty()) throw std::invalid_argument("eval: --out is required");
  if (o.families.empty()) throw std::invalid_argument("eval: no task families");
  if (o.trials < 1) throw std::invalid_argument("eval: --trials must be >= 1");
  if (o.jobs < 1) throw std::invalid_argument("eval: --jobs must be >= 1");
  if (o.record_format != "jpeg" && o.record_format != "png")
    throw std::invalid_argument("eval: --record-format '" + o.record_format + "': expected jpeg or png");
  if (o.shard_count < 1 || o.shard_index < 0 || o.shard_index >= o.shard_count)
    throw std::invalid_argument("eval: bad shard");
  if (o.record && o.shard_count > 1)
    throw std::invalid_argument(
        "eval: --record with --shard: fpc eval merge does not join recordings; record in one "
        "process");
  if (o.sheets < 0) throw std::invalid_argument("eval: --sheets must be >= 0");
  std::vector<std::string> names = o.configs;
  if (o.perturb.enabled())
    for (const char* extra : {"no-supervisor+perturb", "fpc+perturb"})
      if (std::find(names.begin(), names.end(), extra) == names.end()) names.push_back(extra);
  if (!o.cross_model.empty())
    for (const char* extra : {"fpc", "no-supervisor", "fpc+cross"})
      if (std::find(names.begin(), names.end(), extra) == names.end()) names.push_back(extra);
  // A configuration that measures nothing with its backend is not run but named: the embedded
  // supervisor and the oracle never read the prompt's examples, so "no-examples" would equal "fpc".
  std::vector<EvalConfig> configs;
  nlohmann::json not_applicable = nlohmann::json::object();
  for (auto it = names.begin(); it != names.end();) {
    EvalConfig c = resolve_config(*it, o);
    if (!c.controller.prompt.examples && c.supervised && c.supervisor != "openai") {
      not_applicable[*it] =
          "the " + c.supervisor + " supervisor never reads the prompt's examples; --supervisor openai runs it";
      it = names.erase(it);
      continue;
    }
    configs.push_back(std::move(c));
    ++it;
  }
  if (configs.empty()) throw std::invalid_argument("eval: no configuration measures anything with these backends");
  std::set<std::string> embedded_models;  // every embedded supervisor the configurations use
  bool need_openai = false;
  for (const auto& c : configs) {
    if (c.supervised && c.supervisor == "embedded") embedded_models.insert(c.supervisor_model);
    need_openai = need_openai || (c.supervised && c.supervisor == "openai");
  }
  for (const std::string& dir : embedded_models) {
    if (!fs::exists(fs::path(dir) / "config.json"))
      throw std::invalid_argument("supervisor model '" + dir +
                                  "': no config.json (train one with "
                                  "fpc train supervisor, or pass --supervisor-model)");
    if (dir != o.supervisor_model && supervisor_model_camera(dir) != supervisor_model_camera(o.supervisor_model))
      throw std::invalid_argument("supervisor model '" + dir + "' was trained on another camera than '" +
                                  o.supervisor_model + "'");
  }
  const nlohmann::json header = eval_header(o, configs, names, not_applicable);
  if (o.skip_done && fs::is_regular_file(fs::path(o.out) / "results.json")) {
    try {
      nlohmann::json done = nlohmann::json::parse(read_file((fs::path(o.out) / "results.json").string()));
      if (same_run(done, header)) {
        done["skipped"] = true;
        return done;
      }
    } catch (const nlohmann::json::exception&) {
    }
  }
  fs::create_directories(o.out);
  fs::remove(fs::path(o.out) / "results.json");  // results.json appears last: present means complete
  // Batch-1 inference is dispatch-bound: one torch thread is as fast as two or faster (bench_learn
  // on the 2-core machine: 13.0 vs 13.7 ms a chunk for the shipped policy, 13.6 vs 17-19 ms for
  // the earlier two-camera one), so parallel episodes, not threads, use the cores.
  const int threads = o.threads > 0 ? o.threads : 1;
  // Check the policy loads before starting workers (a clear error, once).
  if (o.policy != "expert") load_policy(o.policy, threads, o.remote);

  // The (task, trial, configuration) grid in one fixed order; shard I/N runs the jobs whose
  // index is I mod N, and `fpc eval merge` puts them back in this order.
  std::vector<EpisodeJobSpec> jobs;
  int index = 0;
  for (sim::TaskFamily f : o.families)
    for (int i = 0; i < o.trials; ++i)
      for (int c = 0; c < static_cast<int>(configs.size()); ++c, ++index)
        if (index % o.shard_count == o.shard_index) jobs.push_back({f, i, c, index});
  const int n = static_cast<int>(jobs.size());

  std::map<std::string, std::unique_ptr<RldsWriter>> writers;
  if (o.record)
    for (const auto& c : configs)
      writers[c.name] = std::make_unique<RldsWriter>((fs::path(o.out) / "rlds" / c.name).string(), "fpc_eval", "train",
                                                     static_cast<std::int64_t>(o.trials * o.families.size()));
  nlohmann::json episodes = nlohmann::json::array();
  SheetCandidates candidates(o.sheets);
  Progress progress(o.title, "episodes", n);
  ordered_parallel(
      n, o.jobs,
      [&] {
        auto w = std::make_unique<Worker>();
        w->sim = sim::make_sim_worker(o.image_size);
        if (o.policy != "expert") w->policy = load_policy(o.policy, threads, o.remote);
        for (const std::string& dir : embedded_models) w->embedded[dir] = make_embedded_supervisor(dir, threads);
        if (need_openai) w->openai = make_openai_supervisor(o.openai);
        return w;
      },
      [&](std::unique_ptr<Worker>& w, int k) {
        const EpisodeJobSpec& job = jobs[static_cast<std::size_t>(k)];
        const EvalConfig& cfg = configs[static_cast<std::size_t>(job.config)];
        const std::uint64_t seed = o.seed + static_cast<std::uint64_t>(job.trial);
        SimEnv env(w->sim->scene, w->sim->renderer, job.family, seed, o.variant,
                   cfg.perturb ? o.perturb : sim::PerturbConfig{0, 0});
        std::unique_ptr<learn::PolicyBackend> expert;
        learn::PolicyBackend* policy = w->policy.get();
        if (!policy) {
          expert = make_expert_policy(env, 16, o.expert_noise, seed);
          policy = expert.get();
        }
        std::unique_ptr<Supervisor> oracle;
        Supervisor* supervisor = nullptr;
        if (cfg.supervised) {
          if (cfg.supervisor == "oracle") {
            oracle = make_oracle_supervisor(env, cfg.controller.language);
            supervisor = oracle.get();
          } else {
            supervisor = cfg.supervisor == "openai" ? w->openai.get() : w->embedded.at(cfg.supervisor_model).get();
          }
        }
        ControllerConfig cc = cfg.controller;
        cc.seed = seed;
        cc.record = o.record;
        cc.keep_frames = o.sheets > 0 ? 8 : 0;
        EpisodeLog log = run_episode(env, *policy, supervisor, cc);
        EpisodeOut out;
        std::map<std::string, int> kinds;
        for (const auto& call : log.calls) kinds[to_string(call.kind)]++;
        double policy_s = 0, env_s = 0;
        for (const auto& t : log.timing) {
          (t.keyframe || t.asked ? out.keyframe_ms : out.step_ms).push_back(1000 * t.latency_s());
          policy_s += t.policy_s;
          env_s += t.env_s;
        }
        nlohmann::json calls = nlohmann::json::array();
        for (const auto& call : log.calls) calls.push_back(call_json(call));
        out.row = {{"job", job.index},
                   {"config", cfg.name},
                   {"task", sim::to_string(job.family)},
                   {"trial", job.trial},
                   {"seed", seed},
                   {"instruction", env.instruction()},
                   {"success", log.outcome.success},
                   {"grasped", log.outcome.grasped},
                   {"steps", log.steps},
                   {"stopped", log.stopped},
                   {"keyframes", log.keyframes},
                   {"disturbances", log.disturbances},
                   {"supervisor_calls", log.calls.size()},
                   {"corrections", log.corrections},
                   {"regrasps", log.regrasps},
                   {"unasked_closes", log.unasked_closes},
                   {"commits", log.commits},
                   {"supervisor_failures", log.supervisor_failures},
                   {"policy_failures", log.policy_failures},
                   {"policy_error", log.policy_error},
                   {"early_answers_used", log.early_used},
                   {"first_close", first_close(env.metrics())},
                   {"answers", kinds},
                   {"calls_by_trigger", trigger_counts_json(log)},
                   {"safety",
                    {{"non_finite", log.safety.non_finite},
                     {"clamped", log.safety.clamped},
                     {"workspace", log.safety.workspace},
                     {"debounced", log.safety.debounced}}},
                   {"policy_ms_per_step", log.steps ? 1000 * policy_s / log.steps : 0.0},
                   {"env_ms_per_step", log.steps ? 1000 * env_s / log.steps : 0.0},
                   {"keyframe_ms", rounded(out.keyframe_ms)},
                   {"step_ms", rounded(out.step_ms)},
                   {"calls", calls}};
        add_failure(log.outcome, out.row);
        out.frames = std::move(log.frames);
        if (o.record)
          out.example = sim::serialize_episode(to_episode_result(env, log, o.record_format == "png"), job.trial);
        return out;
      },
      [&](int k, EpisodeOut&& e) {
        const std::string& name = e.row["config"].get_ref<const std::string&>();
        if (o.record) writers[name]->write(e.example);
        if (candidates.keep(e.row) && !e.frames.empty()) {
          std::vector<sim::Image> frames;
          for (const auto& f : e.frames) frames.push_back({f.width, f.height, f.rgb});
          fs::create_directories(fs::path(o.out) / "sheets");
          sim::write_contact_sheet((fs::path(o.out) / sheet_file(e.row)).string(), frames, 8);
        }
        episodes.push_back(std::move(e.row));
        progress.update(k + 1);
      });
  progress.finish();
  for (auto& [name, writer] : writers)
    writer->finish(sim::sim_features(o.image_size, true, o.record_format),
                   "fpc eval closed-loop episodes, configuration " + name + ".");

  nlohmann::json results = summarize_eval(header, episodes);
  const nlohmann::json selected = results["sheets"];
  remove_unselected_sheets(o.out, selected);
  write_eval_outputs(o.out, results, episodes);
  return results;
}

nlohmann::json merge_eval(const std::vector<std::string>& inputs, const std::string& out, int sheets) {
  if (inputs.empty()) throw std::invalid_argument("eval merge: no inputs");
  nlohmann::json header, rows = nlohmann::json::array();
  std::vector<std::string> shards;
  std::map<std::string, fs::path> sheet_source;  // sheet file -> the shard directory holding it
  for (const std::string& in : inputs) {
    const fs::path dir(in);
    const fs::path results_file = dir / "results.json", episodes_file = dir / "episodes.jsonl";
    for (const fs::path& f : {results_file, episodes_file}) {
      std::error_code ec;
      const fs::file_status st = fs::status(f, ec);  // ENOENT is "not found", not an error here
      if (ec && st.type() != fs::file_type::not_found)
        throw std::invalid_argument("eval merge: '" + f.string() + "' cannot be read (" + ec.message() + ")");
      if (st.type() != fs::file_type::regular)
        throw std::invalid_argument("eval merge: '" + in + "' has no " + f.filename().string() +
                                    " (not a finished fpc eval output)");
    }
    nlohmann::json r;
    try {
      r = parse_json_bounded(read_file(results_file.string()), "eval merge: '" + results_file.string() + "'");
    } catch (const std::runtime_error& e) {
      throw std::invalid_argument(e.what());
    }
    nlohmann::json h;
    try {
      h = header_of(r);
      (void)h["options"].at("shard").get<std::string>();
      (void)r.at("episodes").get<int>();
    } catch (const nlohmann::json::exception& e) {
      throw std::invalid_argument("eval merge: '" + results_file.string() + "': " + e.what() +
                                  " (not written by this fpc eval)");
    }
    shards.push_back(h["options"]["shard"]);
    if (header.is_null()) {
      header = h;
      for (const auto& name : header["config_order"])
        if (!name.is_string() || !file_safe_name(name.get<std::string>()))
          throw std::invalid_argument("eval merge: '" + results_file.string() + "': configuration " + json_brief(name) +
                                      " is not a name fpc eval writes (letters, digits, _ + - .)");
    }
    if (!same_run(r, header, /*any_shard=*/true))
      throw std::invalid_argument("eval merge: '" + in + "' was run with other options or configurations than '" +
                                  inputs.front() + "' (results.json \"header\" differs)");
    std::ifstream f(episodes_file);
    if (!f) throw std::invalid_argument("eval merge: '" + in + "' has no episodes.jsonl");
    std::string line;
    int n = 0, count = 0;
    while (std::getline(f, line)) {
      ++n;
      nlohmann::json row;
      const std::string where = "eval merge: '" + episodes_file.string() + "' line " + std::to_string(n);
      try {
        row = parse_json_bounded(line, where);
        check_episode_row(row, header, where);
      } catch (const nlohmann::json::exception& e) {
        throw std::invalid_argument(where + ": " + e.what());
      } catch (const std::runtime_error& e) {
        throw std::invalid_argument(e.what());
      }
      std::error_code ec;
      // A sheet is taken only as a regular file of the shard's own sheets/ (no symlink followed).
      const std::string sheet = sheet_file(row);
      if (fs::symlink_status(dir / sheet, ec).type() == fs::file_type::regular) sheet_source[sheet] = dir;
      rows.push_back(std::move(row));
      ++count;
    }
    if (count != r["episodes"].get<int>())
      throw std::invalid_argument("eval merge: '" + episodes_file.string() + "' has " + std::to_string(count) +
                                  " episodes, results.json says " + r["episodes"].dump());
  }
  check_shards_complete(shards, "eval merge");
  std::stable_sort(rows.begin(), rows.end(), [](const nlohmann::json& a, const nlohmann::json& b) {
    return a["job"].get<int>() < b["job"].get<int>();
  });
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (rows[i]["job"].get<int>() != static_cast<int>(i))
      throw std::invalid_argument("eval merge: episode " + std::to_string(i) + " of the grid is " +
                                  (i && rows[i]["job"] == rows[i - 1]["job"] ? "repeated" : "missing"));
  header["options"]["shard"] = "0/1";
  if (sheets >= 0) header["options"]["sheets"] = sheets;
  nlohmann::json results = summarize_eval(header, rows);
  results["merged_from"] = shards;
  fs::create_directories(fs::path(out) / "sheets");
  for (const auto& s : results["sheets"]) {
    const std::string file = s["file"];
    const auto it = sheet_source.find(file);
    if (it == sheet_source.end()) throw std::invalid_argument("eval merge: no shard holds the contact sheet " + file);
    if (fs::exists(fs::path(out) / file) && fs::equivalent(it->second / file, fs::path(out) / file)) continue;
    const std::string tmp = (fs::path(out) / file).string() + ".tmp";
    fs::copy_file(it->second / file, tmp, fs::copy_options::overwrite_existing);
    fs::rename(tmp, fs::path(out) / file);
  }
  remove_unselected_sheets(out, results["sheets"]);  // an earlier run's sheets in OUT
  write_eval_outputs(out, results, rows);
  return results;
}

}  // namespace fpc::runtime
