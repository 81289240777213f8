// fpc eval, fpc demo, fpc serve-supervisor: the closed loop (runtime/).
#include <pthread.h>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>

#include "apps/commands.h"
#include "apps/language_options.h"
#include "core/atomic_file.h"
#include "core/shard.h"
#include "core/strings.h"
#include "learn/learn_api.h"
#include "policy/policy_spec.h"
#include "runtime/eval.h"
#include "runtime/rollout_failures.h"
#include "runtime/supervisor_client.h"
#include "runtime/supervisor_eval.h"
#include "serve/policy_server.h"
#include "sim/failures.h"
#include "sim/recorder.h"

namespace fpc::apps {

namespace fs = std::filesystem;

namespace {

// SIGINT and SIGTERM go to one thread that calls `stop` (a server's stop is not async-signal-safe,
// so it never runs inside a signal handler). Call before the server starts its threads, so they
// inherit the blocked mask.
void stop_on_signals(void (*stop)()) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  std::thread([set, stop] {
    int sig = 0;
    sigwait(&set, &sig);
    stop();
  }).detach();
}

std::vector<sim::TaskFamily> parse_families(const std::string& spec) {
  if (spec == "all") return sim::all_task_families();
  std::vector<sim::TaskFamily> out;
  std::stringstream ss(spec);
  for (std::string t; std::getline(ss, t, ',');) out.push_back(sim::parse_task_family(t));
  return out;
}

// The shipped models: ./models, else next to the executable (build/../models).
std::string models_dir() {
  if (fs::exists("models/supervisor/config.json") || fs::exists("models/policy/config.json")) return "models";
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    for (const fs::path& d : {exe.parent_path() / "models", exe.parent_path().parent_path() / "models"})
      if (fs::exists(d / "supervisor" / "config.json") || fs::exists(d / "policy" / "config.json")) return d.string();
  }
  return "models";
}

struct RuntimeOptions {
  runtime::EvalOptions eval;
  LanguageOptions language;
  std::string tasks = "all", perturb = "0", mode = "hold", on_failure = "fail-open", fusion = "dual-stream";
  std::string on_policy_failure = "fail-safe";
  std::string triggers = "gripper", hesitation_rule = "still";
  bool force_camera = false;
  bool no_examples = false;
  std::string split = "test", shard = "0/1";
  CLI::Option* seed_option = nullptr;
};

// The loop's options, shared by eval, demo and serve: policy, supervisor, fusion, corrections,
// safety, language.
void add_loop_options(CLI::App* cmd, RuntimeOptions* r) {
  auto& o = r->eval;
  auto& c = o.controller;
  cmd->add_option("--policy", o.policy,
                  "policy: model directory, TorchScript .pt file, expert (sim only), or a server: ws://HOST:PORT "
                  "(openpi), http://HOST:PORT/act (OpenVLA), http://HOST:PORT/api/inference (CogACT)");
  cmd->add_option("--policy-spec", o.remote.spec,
                  "remote policy: its conventions, a preset (" + join(policy::policy_preset_names()) +
                      ") or a JSON file; auto: the server's own (fpc serve) or the URL's usual model")
      ->capture_default_str();
  cmd->add_option("--policy-timeout", o.remote.timeout_s, "remote policy: seconds per attempt, the whole exchange")
      ->capture_default_str();
  cmd->add_option("--policy-retries", o.remote.retries, "remote policy: further attempts (backoff 0.25 s, doubling)")
      ->capture_default_str();
  cmd->add_option("--policy-api-key-env", o.remote.api_key_env,
                  "remote policy: environment variable with its API key (openpi: Authorization: Api-Key)")
      ->capture_default_str();
  cmd->add_option("--unnorm-key", o.remote.unnorm_key,
                  "OpenVLA policy: the dataset statistics to un-normalise with (default: the spec's, bridge_orig)");
  cmd->add_option("--on-policy-failure", r->on_policy_failure,
                  "policy unreachable: fail-safe (hold, stop) or fail-open (go on with the last chunk's rows)")
      ->capture_default_str();
  cmd->add_option("--supervisor", o.supervisor, "supervisor backend: embedded, oracle or openai")
      ->capture_default_str();
  cmd->add_option("--supervisor-model", o.supervisor_model, "embedded supervisor model directory");
  cmd->add_option("--no-correction-model", o.no_correction_model,
                  "no-correction-data configuration: a supervisor trained on --no-correction data (the paper's "
                  "w/o correction)");
  cmd->add_option("--cross-model", o.cross_model,
                  "the supervisor's cross-platform capability: a supervisor trained on some task families "
                  "(fpc+cross, compared with fpc family by family)");
  c.supervisor_camera = "auto";
  cmd->add_option("--supervisor-camera", c.supervisor_camera,
                  "camera the supervisor sees: image_0, image_1 (wrist), or auto (the embedded model's own; image_0, "
                  "gen-data's, for a served VLM)")
      ->capture_default_str();
  cmd->add_flag("--force-camera", r->force_camera, "show the supervisor another camera than it was trained on");
  cmd->add_option("--url", o.openai.base_url, "openai backend: base URL (POST URL/chat/completions)")
      ->capture_default_str();
  cmd->add_option("--model", o.openai.model, "openai backend: model name (default: the one the server lists first)");
  cmd->add_option("--api-key-env", o.openai.api_key_env, "openai backend: environment variable with the API key")
      ->capture_default_str();
  cmd->add_option("--timeout", o.openai.timeout_s, "openai backend: seconds per attempt")->capture_default_str();
  cmd->add_option("--retries", o.openai.retries, "openai backend: further attempts")->capture_default_str();
  cmd->add_option("--on-failure", r->on_failure, "supervisor failure: fail-open (execute) or fail-safe (hold, stop)")
      ->capture_default_str();
  cmd->add_option("--correction-mode", r->mode,
                  "paper (Algorithm 2), hold (keep the gripper, ask again) or still (hold, the hand moving by the "
                  "correction alone)")
      ->capture_default_str();
  cmd->add_option("--max-retries", c.max_retries, "hold mode: Nos in a row before the change goes ahead")
      ->capture_default_str();
  cmd->add_option("--settle-steps", c.settle_steps,
                  "hold / still mode: steps of no motion after a corrected No before asking again (0: at once)")
      ->capture_default_str();
  cmd->add_option("--correction-steps", c.correction_steps,
                  "hold / still mode: a corrected No's motion lasts N steps, the correction in each, the policy's "
                  "motion waiting (1: Algorithm 2's one step)")
      ->capture_default_str();
  cmd->add_option("--lift", c.lift,
                  "hold / still mode, at a close: the correction's steps between as many up (+LIFT in z each) and "
                  "down (0: off)")
      ->capture_default_str();
  cmd->add_flag("--regrasp", c.regrasp,
                "fpc's, hold / still mode: an after-grasp No (the grasp failed) opens the gripper in place, backs "
                "off up with it open, moves across by the correction, and the policy resumes afresh (adds the "
                "after-grasp trigger in eval; +regrasp per configuration)");
  cmd->add_option("--regrasp-open-steps", c.regrasp_open_steps,
                  "regrasp: steps with the gripper commanded open and no motion (the fingers release)")
      ->capture_default_str();
  cmd->add_option("--regrasp-lift", c.regrasp_lift, "regrasp: the back-off, m in z a step with the gripper open")
      ->capture_default_str();
  cmd->add_option("--regrasp-lift-steps", c.regrasp_lift_steps, "regrasp: steps of the back-off (0: none)")
      ->capture_default_str();
  cmd->add_option("--max-regrasps", c.max_regrasps,
                  "regrasp: at most this many an episode (then an after-grasp No moves the hand, the gripper kept)")
      ->capture_default_str();
  cmd->add_flag("--regrasp-close-unasked", c.regrasp_close_unasked,
                "regrasp: the policy's first close after a regrasp executes without the gripper trigger's question "
                "(still a keyframe); the after-grasp question judges it (fewer calls)");
  cmd->add_flag("--commit", c.commit,
                "fpc's, hold / still mode: a gripper change's No with a correction executes the change once the "
                "correction is carried out, not asked again (+commit per configuration)");
  cmd->add_option("--step-growth", c.step_growth,
                  "hold mode: a further No in the same direction multiplies that axis's Small step by this "
                  "(capped at --large-step; 1: the fixed step)")
      ->capture_default_str();
  cmd->add_option("--lookahead", c.lookahead, "query the supervisor up to this many steps early (0: off)")
      ->capture_default_str();
  cmd->add_option("--triggers", r->triggers,
                  "when the supervisor is asked: gripper (the paper's: a gripper change), plus fpc's hesitation "
                  "(the hand stalls) and after-grasp (the close question again after a close), comma-separated")
      ->capture_default_str();
  cmd->add_option("--hesitation-steps", c.trigger.hesitation.steps,
                  "hesitation: the window N, steps without a gripper change")
      ->capture_default_str();
  cmd->add_option("--hesitation-motion", c.trigger.hesitation.motion,
                  "hesitation (rule still): asks when the net commanded translation over the window is below this "
                  "(m)")
      ->capture_default_str();
  cmd->add_option("--hesitation-rule", r->hesitation_rule,
                  "hesitation: still (the hand barely moves), disagree (the fusion's chunks stop agreeing) or either")
      ->capture_default_str();
  cmd->add_option("--hesitation-agreement", c.trigger.hesitation.agreement,
                  "hesitation (rule disagree): asks when the window's mean chunk agreement (a cosine) is below this")
      ->capture_default_str();
  cmd->add_option("--hesitation-cooldown", c.trigger.hesitation.cooldown,
                  "hesitation: at most one question per W steps")
      ->capture_default_str();
  cmd->add_option("--after-grasp-steps", c.trigger.after_grasp.steps,
                  "after-grasp: asks the close question again this many steps after a close")
      ->capture_default_str();
  cmd->add_option("--after-grasp-closure", c.trigger.after_grasp.min_closure,
                  "after-grasp, fpc's closure gate: asks only when the fingers closed at least this far (the "
                  "measured closure, 1 = shut: nothing between them; the state must carry the gripper); 0: always")
      ->capture_default_str();
  cmd->add_option("--replan", c.replan, "query the policy every N steps")->capture_default_str();
  cmd->add_option("--fusion", r->fusion, "fusion method of the base configuration")->capture_default_str();
  cmd->add_option("--alpha", c.fusion.alpha, "fusion alpha")->capture_default_str();
  cmd->add_option("--lambda", c.fusion.lambda, "fusion lambda")->capture_default_str();
  cmd->add_option("--history", c.fusion.history, "fusion: chunks fused per step N (0 = the chunk length)")
      ->capture_default_str();
  cmd->add_option("--max-translation", c.safety.max_translation, "safety: metres per step and axis")
      ->capture_default_str();
  cmd->add_option("--debounce", c.safety.debounce_steps, "safety: steps between gripper changes")
      ->capture_default_str();
  cmd->add_option("--threads", o.threads, "torch threads (0: one; batch-1 inference is fastest on one)")
      ->capture_default_str();
  r->language.add_to(*cmd);
}

// The evaluation's options: which episodes, where the results go.
void add_eval_options(CLI::App* cmd, RuntimeOptions* r) {
  auto& o = r->eval;
  cmd->add_option("--tasks", r->tasks, "task families: all or a comma list of pick_place, stack, put_in, drawer")
      ->capture_default_str();
  cmd->add_option("--trials", o.trials, "trials per task family and configuration")->capture_default_str();
  cmd->add_option("--split", r->split,
                  "scene seeds: test (200000 + i, where figures are reported) or tune (100000 + i, where defaults are "
                  "chosen)")
      ->capture_default_str();
  r->seed_option = cmd->add_option("--seed", o.seed, "scene seed of trial 0 (trial i: seed + i), instead of --split");
  cmd->add_option("--shard", r->shard,
                  "I/N: run the (task, trial, configuration) jobs with index % N == I (fpc eval merge joins them); "
                  "slurm: I and N from the Slurm array job")
      ->capture_default_str();
  cmd->add_flag("--skip-done", o.skip_done, "do nothing when --out already holds this run's complete results");
  cmd->add_option("--perturb", r->perturb, "motion disturbance MIN:MAX metres for +perturb configurations")
      ->capture_default_str();
  cmd->add_option("--out", o.out, "output directory");
  o.jobs = available_cores();
  cmd->add_option("--jobs", o.jobs, "episodes in parallel (default: the cores this process may use)")
      ->capture_default_str();
  cmd->add_option("--expert-noise", o.expert_noise, "policy expert: action noise (m)")->capture_default_str();
  cmd->add_flag("--variant", o.variant, "visual variants (lighting, table, camera)");
  cmd->add_flag("--record", o.record, "write every episode as RLDS under OUT/rlds/CONFIG");
  cmd->add_option("--record-format", o.record_format, "recorded images: jpeg, or png (lossless: replays bit for bit)")
      ->capture_default_str();
  cmd->add_option("--sheets", o.sheets, "contact sheets in the report")->capture_default_str();
}

void add_controller_options(CLI::App* cmd, RuntimeOptions* r) {
  add_loop_options(cmd, r);
  add_eval_options(cmd, r);
}

void resolve(RuntimeOptions* r) {
  auto& o = r->eval;
  // The defaults name the shipped models wherever they are (./models or next to the executable).
  const std::string models = models_dir();
  if (o.policy == "models/policy") o.policy = models + "/policy";
  if (o.supervisor_model == "models/supervisor") o.supervisor_model = models + "/supervisor";
  o.families = parse_families(r->tasks);
  if (r->seed_option && r->seed_option->count() > 0) {
    o.split = "custom";
  } else {
    o.split = r->split;
    o.seed = runtime::split_seed(r->split);
  }
  if (o.trials > static_cast<int>(runtime::kSplitSize) && o.split != "custom")
    throw std::invalid_argument("--trials " + std::to_string(o.trials) + ": a split holds " +
                                std::to_string(runtime::kSplitSize) + " seeds");
  std::tie(o.shard_index, o.shard_count) = parse_shard(r->shard);
  o.perturb = sim::parse_perturb(r->perturb);
  o.controller.mode = runtime::parse_correction_mode(r->mode);
  o.controller.on_failure = runtime::parse_failure_policy(r->on_failure);
  o.controller.on_policy_failure = runtime::parse_failure_policy(r->on_policy_failure);
  o.controller.fusion.method = parse_fusion_method(r->fusion);
  o.controller.trigger.names = parse_trigger_names(r->triggers);
  o.controller.trigger.hesitation.rule = parse_hesitation_rule(r->hesitation_rule);
  o.controller.trigger.validate();
  r->language.resolve();
  o.controller.language = r->language.language;
  o.controller.supervisor_camera = runtime::resolve_supervisor_camera(o.controller.supervisor_camera, o.supervisor,
                                                                      o.supervisor_model, r->force_camera);
  o.controller.language = runtime::resolve_supervisor_language(o.controller.language, o.supervisor, o.supervisor_model);
  o.controller.steps = r->language.correction;
}

void print_results(const nlohmann::json& results, const std::string& out) {
  std::cout << runtime::results_markdown(results) << "report: " << (fs::path(out) / "report.html").string() << "\n";
}

// Trains the default models with the commands of models/README.md (when the demo finds none).
void train_default_models(const std::string& dir) {
  const fs::path d(dir), work = d / "_training";
  const bool policy = !fs::exists(d / "policy" / "model.pt");
  std::cerr << "demo: " << (policy ? "no shipped models" : "no shipped supervisor") << " in " << dir
            << (policy ? "; training them (about 35 minutes on 2 cores)\n"
                       : "; training it on the policy's rollouts (about 10 minutes on 2 cores)\n");
  if (policy) {
    learn::configure_training_allocator();  // before the recording's threads make their own arenas
    sim::RecordOptions rec;
    rec.families = sim::all_task_families();
    rec.episodes = 200;
    rec.noise = 0.01;  // DART: noisy transit, clean labels (models/README.md)
    rec.out = (work / "sim_train").string();
    rec.jobs = 2;
    sim::record_dataset(rec);
    learn::TrainPolicyOptions p;
    p.data = {rec.out};
    p.out = (d / "policy").string();
    learn::learn_api().train_policy(p);  // the defaults are the shipped recipe
  }
  if (!fs::exists(d / "supervisor" / "model.pt")) {
    // The shipped recipe (models/README.md): the expert's displaced keyframes and the policy's own
    // rollout keyframes, both labelled by pose (the rollouts without their Large corrections).
    sim::FailureOptions f;
    f.families = sim::all_task_families();
    f.episodes = 100;
    f.camera = "wrist";
    f.label = sim::FailureLabel::kPose;
    f.out = (work / "fail_wrist_pose").string();
    f.jobs = 2;
    sim::generate_sim_failures(f);
    runtime::RolloutFailureOptions r;
    r.families = f.families;
    r.episodes = 100;  // seeds 300000 up
    r.policy = (d / "policy").string();
    r.controller.supervisor_camera = "image_1";  // the wrist camera
    r.label = sim::FailureLabel::kPose;
    r.out = (work / "rollouts_wrist_pose").string();
    r.jobs = 2;
    runtime::generate_rollout_failures(r);
    learn::TrainSupervisorOptions s;
    s.data = {f.out, r.out};
    s.out = (d / "supervisor").string();
    learn::learn_api().train_supervisor(s);
  }
}

}  // namespace

void add_runtime_commands(CLI::App& app) {
  {
    auto r = std::make_shared<RuntimeOptions>();
    r->eval.configs = {"fpc", "no-supervisor", "no-correction", "no-examples", "latest", "mean", "no-decay"};
    CLI::App* cmd = app.add_subcommand("eval", "closed-loop evaluation: tasks x trials x configurations, report");
    cmd->add_option("--configs", r->eval.configs,
                    "configurations: fpc, no-supervisor, no-correction, no-correction-data, no-examples, latest, mean, "
                    "no-decay, act, adaptive, each with optional +perturb, +oracle, +paper, +hold, +lookahead, "
                    "+hesitation, +after-grasp, +regrasp, +commit")
        ->delimiter(',')
        ->capture_default_str();
    add_controller_options(cmd, r.get());
    cmd->get_option("--out")->description("output directory (required)");
    auto merge_inputs = std::make_shared<std::vector<std::string>>();
    auto merge_out = std::make_shared<std::string>();
    auto merge_sheets = std::make_shared<int>(-1);
    CLI::App* merge = cmd->add_subcommand(
        "merge", "join the outputs of fpc eval --shard I/N runs into the results one process would write");
    merge->add_option("inputs", *merge_inputs, "fpc eval output directories, one per shard")
        ->required()
        ->expected(1, -1);
    merge->add_option("--out", *merge_out, "merged output directory")->required();
    merge->add_option("--sheets", *merge_sheets, "contact sheets in the report (default: the shards')");
    merge->callback([merge_inputs, merge_out, merge_sheets] {
      const auto results = runtime::merge_eval(*merge_inputs, *merge_out, *merge_sheets);
      std::cerr << "eval merge: " << merge_inputs->size() << " shards, " << results["episodes"] << " episodes -> "
                << *merge_out << "\n";
      print_results(results, *merge_out);
    });
    auto compare_pairs = std::make_shared<std::vector<std::string>>();
    auto compare_drops = std::make_shared<std::vector<std::string>>();
    auto compare_json = std::make_shared<std::string>();
    CLI::App* compare = cmd->add_subcommand(
        "compare", "paired comparisons pooled across fpc eval runs (policy or supervisor seeds), and the drop ratio");
    compare
        ->add_option("--pair", *compare_pairs,
                     "A_DIR:A_CONFIG,B_DIR:B_CONFIG: A - B over their shared (task, scene seed) trials; repeat to "
                     "pool")
        ->take_all();
    compare->add_option("--drop", *compare_drops,
                        "a run with fpc, fpc+perturb, no-supervisor and no-supervisor+perturb; repeat to pool");
    compare->add_option("--json", *compare_json, "also write the figures to this JSON file");
    compare->callback([compare_pairs, compare_drops, compare_json] {
      const auto c = runtime::compare_evals(*compare_pairs, *compare_drops);
      if (!compare_json->empty()) write_file_atomic(*compare_json, c.dump(2) + "\n");
      std::cout << runtime::compare_markdown(c);
    });
    cmd->callback([r, cmd] {
      if (cmd->got_subcommand("merge") || cmd->got_subcommand("compare")) return;
      if (r->eval.out.empty()) throw CLI::RequiredError("--out");
      resolve(r.get());
      const auto results = runtime::run_eval(r->eval);
      if (results.value("skipped", false)) {
        std::cout << "eval: " << r->eval.out << " already holds this run's results (shard "
                  << results["options"]["shard"].get<std::string>() << "): skipped\n";
        return;
      }
      print_results(results, r->eval.out);
    });
  }
  {
    auto r = std::make_shared<RuntimeOptions>();
    // 24 paired trials per family (192 episodes, ~3.5 min on 2 cores) on the test seeds: the
    // README's fpc and no-supervisor rows, with an interval that says something.
    r->eval.trials = 24;
    r->eval.out = "results/demo";
    r->eval.configs = {"fpc", "no-supervisor"};
    r->eval.title = "fpc demo";
    CLI::App* cmd =
        app.add_subcommand("demo", "the main job: FPC against the same policy without the supervisor, with a report");
    add_controller_options(cmd, r.get());
    cmd->callback([r] {
      const std::string models = models_dir();
      if (!fs::exists(fs::path(models) / "policy" / "model.pt") ||
          !fs::exists(fs::path(models) / "supervisor" / "model.pt"))
        train_default_models(models);
      resolve(r.get());
      std::cout << "fpc demo: " << r->eval.trials << " trials per task family, FPC vs no supervisor, policy "
                << r->eval.policy << ", supervisor " << r->eval.supervisor_model << "\n";
      print_results(runtime::run_eval(r->eval), r->eval.out);
    });
  }
  {
    auto r = std::make_shared<RuntimeOptions>();
    auto so = std::make_shared<serve::PolicyServeOptions>();
    auto api_key_env = std::make_shared<std::string>("FPC_SERVE_API_KEY");
    CLI::App* cmd = app.add_subcommand(
        "serve", "FPC as a policy server on openpi's websocket protocol: one episode per connection, one action back");
    add_loop_options(cmd, r.get());
    cmd->get_option("--supervisor")->description("supervisor backend: embedded, openai or none");
    cmd->add_option("--spec", so->spec,
                    "the harness's conventions (observation keys, state, actions): a preset (" +
                        join(policy::policy_preset_names()) + ") or a JSON file")
        ->capture_default_str();
    cmd->add_flag("--chunk", so->chunk, "serve the policy's chunk unchanged (no fusion, no supervisor)");
    cmd->add_option("--host", so->server.host, "address to listen on (0.0.0.0: every interface)")
        ->capture_default_str();
    cmd->add_option("--port", so->server.port, "port (0: any free port)")->capture_default_str();
    cmd->add_option("--workers", so->server.threads, "connections served at once (one policy copy each)")
        ->capture_default_str();
    cmd->add_option("--max-connections", so->server.max_connections, "open connections at most (one more gets 503)")
        ->capture_default_str();
    cmd->add_option("--request-timeout", so->server.request_timeout_s,
                    "seconds a client may take to open its websocket (a slower one is dropped)")
        ->capture_default_str();
    cmd->add_option("--serve-key-env", *api_key_env,
                    "environment variable with the key clients must send (Authorization: Api-Key KEY); unset: none")
        ->capture_default_str();
    cmd->add_option("--seed", so->seed, "episode seed when the harness sends no fpc/seed (episode e: seed + e)")
        ->capture_default_str();
    cmd->add_option("--episode-jump", so->episode_jump, "metres the state may jump between calls before a new episode")
        ->capture_default_str();
    cmd->add_option("--log", so->log,
                    "JSONL file, appended: one line per finished episode (supervisor answers, ms a step: policy, "
                    "supervisor, fpc, the server's whole call; keyframes apart)");
    cmd->callback([r, so, api_key_env] {
      resolve(r.get());
      const auto& e = r->eval;
      so->policy = e.policy;
      so->remote = e.remote;
      so->supervisor = e.supervisor;
      so->supervisor_model = e.supervisor_model;
      so->openai = e.openai;
      so->controller = e.controller;
      so->threads = e.threads > 0 ? e.threads : 1;
      if (const char* key = std::getenv(api_key_env->c_str())) so->server.api_key = key;
      stop_on_signals(serve::stop_policy_server);
      serve::serve_policy(*so, [&](int port) {
        std::cout << "serve: " << (so->chunk ? "policy chunks" : "FPC") << " around " << so->policy << ", spec "
                  << so->spec << ", on ws://" << so->server.host << ":" << port
                  << (so->server.api_key.empty() ? "" : " (API key required)") << std::endl;
      });
    });
  }
  {
    auto e = std::make_shared<runtime::SupervisorEvalOptions>();
    auto model = std::make_shared<std::string>();
    auto language = std::make_shared<LanguageOptions>();
    e->openai.retries = 2;
    CLI::App* cmd = app.add_subcommand(
        "eval-supervisor",
        "score a supervisor (embedded, or any VLM behind an OpenAI-compatible server) on failure records");
    cmd->add_option("--data", e->data, "gen-data / sim failures output directories")->required()->expected(1, -1);
    cmd->add_option("--backend", e->backend, "embedded or openai")->capture_default_str();
    cmd->add_option("--model", *model,
                    "embedded: the model directory (default models/supervisor); openai: the served model's name "
                    "(default: the one the server lists first)");
    cmd->add_option("--url", e->openai.base_url, "openai: base URL (POST URL/chat/completions)")->capture_default_str();
    cmd->add_option("--api-key-env", e->openai.api_key_env, "openai: environment variable with the API key")
        ->capture_default_str();
    cmd->add_option("--timeout", e->openai.timeout_s, "openai: seconds per attempt")->capture_default_str();
    cmd->add_option("--retries", e->openai.retries, "openai: further attempts (429, 5xx, transport)")
        ->capture_default_str();
    cmd->add_flag("!--no-keep-alive", e->openai.keep_alive, "openai: a new connection per request (for comparison)");
    cmd->add_option("--concurrency", e->concurrency, "requests in flight (embedded: model copies)")
        ->capture_default_str();
    cmd->add_option("--threads", e->threads, "embedded: torch threads per copy")->capture_default_str();
    cmd->add_option(
        "--camera", e->camera,
        "openai: the camera the served model was trained on (image_0, image_1); checked against the records'");
    cmd->add_flag("--force", e->force, "evaluate even when the records' camera is not the supervisor's");
    cmd->add_option("--out", e->out,
                    "summary JSON (default: DATA/eval_supervisor_BACKEND_MODEL.json); answers beside it");
    language->add_to(*cmd);
    cmd->callback([e, model, language] {
      if (e->backend == "embedded")
        e->model = model->empty() ? models_dir() + "/supervisor" : *model;
      else
        e->openai.model = *model;
      language->resolve();
      e->language = language->language;
      const auto r = runtime::run_supervisor_eval(*e);
      // A percentage, or "-" where the measure is undefined (one class only; no p_no from the backend).
      auto percent = [](const nlohmann::json& x, bool fraction = false) {
        char buf[16];
        if (x.is_number())
          std::snprintf(buf, sizeof buf, fraction ? "%.3f" : "%.1f%%", (fraction ? 1 : 100) * x.get<double>());
        return x.is_number() ? std::string(buf) : std::string("-");
      };
      auto row = [&](const std::string& name, const nlohmann::json& m) {
        std::printf("%-28s %8s %9s %8s %8s %10s %10s %11d\n", name.c_str(), percent(m["yes_no_accuracy"]).c_str(),
                    percent(m["balanced_accuracy"]).c_str(),
                    percent(m.value("roc_auc", nlohmann::json()), true).c_str(), percent(m["exact_match"]).c_str(),
                    percent(m["direction_accuracy"]).c_str(), percent(m["magnitude_accuracy"]).c_str(),
                    m["unparsable"].get<int>());
      };
      std::printf("%-28s %8s %9s %8s %8s %10s %10s %11s\n", "", "yes/no", "balanced", "roc-auc", "exact", "direction",
                  "magnitude", "unparsable");
      for (const char* k : {"supervisor", "always_yes", "majority_answer"}) row(k, r[k]);
      if (r.contains("by_trigger"))
        for (const auto& [trigger, t] : r["by_trigger"].items()) {
          const std::string n = " (" + std::to_string(t["records"].get<int>()) + ")";
          row(trigger + n, t["supervisor"]);
          row(trigger + " always_yes" + n, t["always_yes"]);
        }
      std::cout << r["records"] << " records (" << r["camera"]["records"].get<std::string>() << "), "
                << r["failed_requests"] << " failed requests, " << static_cast<int>(r["records_per_s"].get<double>())
                << " records/s; written to " << r["written_to"].get<std::string>() << ", answers in "
                << r["answers_file"].get<std::string>() << "\n";
    });
  }
  {
    auto s = std::make_shared<runtime::ServeOptions>();
    s->model_dir = "models/supervisor";
    CLI::App* cmd = app.add_subcommand(
        "serve-supervisor", "serve the embedded supervisor behind an OpenAI-compatible POST /v1/chat/completions");
    cmd->add_option("--model", s->model_dir, "supervisor model directory")->capture_default_str();
    cmd->add_option("--host", s->host, "address to listen on")->capture_default_str();
    cmd->add_option("--port", s->port, "port (0: any free port)")->capture_default_str();
    cmd->add_option("--threads", s->threads, "torch threads (0: all cores)")->capture_default_str();
    cmd->add_option("--name", s->model_name, "the served model's name (requests must name it; GET /v1/models)")
        ->capture_default_str();
    cmd->add_option("--max-pixels", s->max_pixels, "images whose header claims more pixels are refused")
        ->capture_default_str();
    cmd->add_option("--max-body", s->max_body_bytes, "request body limit, bytes")->capture_default_str();
    cmd->add_option("--max-connections", s->max_connections, "open connections at most (one more gets 503)")
        ->capture_default_str();
    cmd->add_option("--request-timeout", s->request_timeout_s,
                    "seconds a request's headers and body may take to arrive (a slower client is dropped)")
        ->capture_default_str();
    cmd->add_option("--http-threads", s->http_threads, "requests handled at once (answers take turns on the model)")
        ->capture_default_str();
    auto api_key_env = std::make_shared<std::string>("FPC_SUPERVISOR_API_KEY");
    cmd->add_option("--api-key-env", *api_key_env,
                    "environment variable with the key clients must send (Authorization: Bearer KEY); unset: none")
        ->capture_default_str();
    cmd->add_flag("--allow-remote-images", s->allow_remote_images,
                  "fetch http(s):// image URLs (data URLs always work)");
    cmd->callback([s, api_key_env] {
      if (s->model_dir == "models/supervisor") s->model_dir = models_dir() + "/supervisor";
      if (const char* key = std::getenv(api_key_env->c_str())) s->api_key = key;
      stop_on_signals(runtime::stop_server);
      runtime::serve_supervisor(*s, [&](int port) {
        std::cout << "serve-supervisor: " << s->model_dir << " on http://" << s->host << ":" << port << "/v1"
                  << (s->api_key.empty() ? "" : " (API key required)") << std::endl;
      });
    });
  }
}

}  // namespace fpc::apps
