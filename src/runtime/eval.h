// `fpc eval`: the closed loop over task families x trials x configurations, seeds shared across
// configurations (so rows are paired), with the paper's tables (Table 3: Grasp / Task success
// per task; Table 7: the ablations), 95% confidence intervals, supervisor statistics, step
// latency split into keyframe and non-keyframe steps, and an HTML report.
//
// Configurations: a base name and optional +modifiers.
//   fpc            dual-stream fusion + supervisor + correction + prompt examples
//   no-supervisor  the same policy and fusion, no supervisor
//   no-correction  the supervisor predicts failure only (its clauses are dropped at inference: fpc's form)
//   no-correction-data  the paper's form: a supervisor trained on Yes/No-only data (--no-correction-model)
//   no-examples    the prompt without its example samples
//   latest, mean, no-decay, act, adaptive   fpc with another fusion method
//   +perturb       motion disturbance at keyframes (--perturb); +oracle  the oracle supervisor;
//   +paper / +hold correction mode;  +lookahead  early supervisor queries;
//   +hesitation / +after-grasp  fpc's added triggers beside the paper's (supervisor/trigger.h);
//   +cross         the supervisor in --cross-model (trained on some task families only)
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "policy/remote_policy.h"
#include "runtime/controller.h"
#include "runtime/supervisor_client.h"
#include "sim/perturbation.h"
#include "sim/tasks.h"

namespace fpc::runtime {

inline constexpr std::uint64_t kTuneSeed = 100000, kTestSeed = 200000, kSplitSize = 100000;
// The first seed of a split ("tune" or "test"); throws std::invalid_argument.
std::uint64_t split_seed(const std::string& split);

struct EvalOptions {
  std::vector<sim::TaskFamily> families;
  int trials = 24;  // per family and configuration
  std::vector<std::string> configs = {"fpc", "no-supervisor"};
  sim::PerturbConfig perturb{0, 0};     // for +perturb configurations; when set, fpc+perturb and
                                        // no-supervisor+perturb are added if missing
  std::string supervisor = "embedded";  // embedded | oracle | openai
  std::string supervisor_model = "models/supervisor";
  // The paper's "w/o correction": a supervisor trained on Yes/No-only data (gen-data / sim failures
  // --no-correction), for the no-correction-data configuration.
  std::string no_correction_model;
  // The supervisor's cross-platform capability (paper Fig. 7, in fpc's suite): a supervisor
  // trained on some task families (its config.json "families"), used by +cross configurations
  // (fpc+cross is added when set) and compared with the full one family by family, seen and unseen.
  std::string cross_model;
  OpenAiOptions openai;
  // A model directory, a TorchScript .pt file, "expert", or a policy server (ws://HOST:PORT,
  // http://HOST:PORT/act, http://HOST:PORT/api/inference) reached with `remote`.
  std::string policy = "models/policy";
  policy::RemoteOptions remote;
  double expert_noise = 0.0;
  ControllerConfig controller;  // the base every configuration starts from
  // Scene seeds: trial i uses seed + i. Defaults were chosen on the tuning range (kTuneSeed...)
  // only; figures are reported on the test range (kTestSeed...). Both are far from the seeds
  // training data is recorded with (0...).
  std::string split = "test";  // tune | test | custom (an explicit --seed)
  std::uint64_t seed = kTestSeed;
  int shard_index = 0, shard_count = 1;  // run the grid's jobs with index % count == index
  bool skip_done = false;                // OUT already holds this run's complete results: return them
  std::string out;
  int jobs = 1;
  int threads = 0;  // torch threads per job (0: one, the fastest for batch-1 inference)
  int image_size = 128;
  bool variant = false;
  bool record = false;                 // write every episode as RLDS under OUT/rlds/CONFIG
  std::string record_format = "jpeg";  // png: lossless, so a recording replays bit for bit
  int sheets = 4;                      // contact sheets in the report
  bool progress = true;
  std::string title = "fpc eval";
};

// A configuration name resolved against the base controller config.
struct EvalConfig {
  std::string name;
  ControllerConfig controller;
  bool supervised = true;
  bool perturb = false;
  std::string supervisor;        // backend for this configuration
  std::string supervisor_model;  // embedded: the model directory (no-correction-data: --no-correction-model)
};
EvalConfig resolve_config(const std::string& name, const EvalOptions& options);  // throws std::invalid_argument

// One supervisor call as eval's episodes.jsonl and `fpc serve --log` write it.
nlohmann::json call_json(const SupervisorCall& call);
// An episode's calls, Nos and corrections per trigger: {"gripper": {"calls": 3, "nos": 1, ...}}.
nlohmann::json trigger_counts_json(const EpisodeLog& log);

// Runs the evaluation, writes OUT/results.json, episodes.csv, results.md and report.html, and
// returns results.json's content.
nlohmann::json run_eval(const EvalOptions& options);

// `fpc eval merge`: joins the outputs of `fpc eval --shard I/N` runs of one grid into OUT, the
// same results.json (latency figures aside), tables, report and sheets one process writes.
// sheets >= 0 overrides the shards' --sheets. Throws std::invalid_argument naming the input.
nlohmann::json merge_eval(const std::vector<std::string>& inputs, const std::string& out, int sheets = -1);

// `fpc eval compare`: paired comparisons pooled across runs (policy or supervisor seeds, each an
// `fpc eval` output). Each pair is "A_DIR:A_CONFIG,B_DIR:B_CONFIG"; trials pair by (task, scene seed)
// within a pair, and the pooled figure is the paired difference over all pairs' trials (normal
// 95% interval, as fpc eval's own). Each drop run (DIR) holds fpc, fpc+perturb, no-supervisor and
// no-supervisor+perturb; pooled over the runs: the drops under disturbance, their ratio (FPC's
// over no supervisor's) and a bootstrap 95% interval of the ratio over trials (10000 resamples,
// seed 0). Throws std::invalid_argument naming the file, line or configuration at fault.
nlohmann::json compare_evals(const std::vector<std::string>& pairs, const std::vector<std::string>& drop_runs);
std::string compare_markdown(const nlohmann::json& comparison);

// Markdown tables of a results.json (what fpc eval prints).
std::string results_markdown(const nlohmann::json& results);
// The HTML report (tables, bar charts with error bars, latency plot, contact sheets).
std::string results_html(const nlohmann::json& results);

// Wilson score interval for k successes in n trials (95%).
std::pair<double, double> wilson_interval(int k, int n);

}  // namespace fpc::runtime
