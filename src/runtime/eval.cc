#include "runtime/eval.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "data/jpeg.h"
#include "data/png.h"
#include "data/rlds_writer.h"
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
    } else if (m == "paper" || m == "hold") {
      c.controller.mode = parse_correction_mode(m);
    } else if (m == "lookahead") {
      if (c.controller.lookahead == 0) c.controller.lookahead = 5;
    } else {
      throw std::invalid_argument("eval config '" + spec + "': unknown modifier '+" + m +
                                  "' (perturb, oracle, paper, hold, lookahead)");
    }
  }
  if (c.supervised && c.supervisor != "embedded" && c.supervisor != "oracle" && c.supervisor != "openai")
    throw std::invalid_argument("--supervisor '" + c.supervisor + "': expected embedded, oracle or openai");
  return c;
}

namespace {

struct EpisodeJobSpec {
  sim::TaskFamily family;
  int trial;
  int config;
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

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

// Where the gripper first closed in the block tasks (drawer excluded): how often on the named
// block, and there the median offsets from the expert's grasp pose. Grasps that fail split into
// "the wrong block" (grounding) and "the right block, badly" (precision, timing).
nlohmann::json first_close_summary(const std::vector<nlohmann::json>& episodes, const std::string& config) {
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

// Paired difference of task success (a - b) over shared (family, trial) seeds, with a normal
// 95% interval of the mean difference, and the discordant pair counts (McNemar).
nlohmann::json paired(const std::vector<int>& a, const std::vector<int>& b) {
  const std::size_t n = std::min(a.size(), b.size());
  if (n == 0) return nullptr;
  double sum = 0, sq = 0;
  int a_only = 0, b_only = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = a[i] - b[i];
    sum += d;
    sq += d * d;
    a_only += a[i] && !b[i];
    b_only += b[i] && !a[i];
  }
  const double mean = sum / static_cast<double>(n);
  const double var = n > 1 ? (sq - static_cast<double>(n) * mean * mean) / static_cast<double>(n - 1) : 0.0;
  const double half = 1.959963984540054 * std::sqrt(std::max(var, 0.0) / static_cast<double>(n));
  return {
      {"pairs", n}, {"difference", mean}, {"ci95", {mean - half, mean + half}}, {"a_only", a_only}, {"b_only", b_only}};
}

}  // namespace

nlohmann::json run_eval(const EvalOptions& o) {
  if (o.out.empty()) throw std::invalid_argument("eval: --out is required");
  if (o.families.empty()) throw std::invalid_argument("eval: no task families");
  if (o.trials < 1) throw std::invalid_argument("eval: --trials must be >= 1");
  if (o.jobs < 1) throw std::invalid_argument("eval: --jobs must be >= 1");
  if (o.record_format != "jpeg" && o.record_format != "png")
    throw std::invalid_argument("eval: --record-format '" + o.record_format + "': expected jpeg or png");
  std::vector<std::string> names = o.configs;
  if (o.perturb.enabled())
    for (const char* extra : {"no-supervisor+perturb", "fpc+perturb"})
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
  fs::create_directories(o.out);
  // Batch-1 inference is dispatch-bound: one torch thread is as fast as two or faster (bench_learn
  // on the 2-core machine: 13.0 vs 13.7 ms a chunk for the shipped policy, 13.6 vs 17-19 ms for
  // the earlier two-camera one), so parallel episodes, not threads, use the cores.
  const int threads = o.threads > 0 ? o.threads : 1;
  // Check the policy loads before starting workers (a clear error, once).
  if (o.policy != "expert") load_policy(o.policy, threads, o.remote);

  std::vector<EpisodeJobSpec> jobs;
  for (sim::TaskFamily f : o.families)
    for (int i = 0; i < o.trials; ++i)
      for (int c = 0; c < static_cast<int>(configs.size()); ++c) jobs.push_back({f, i, c});
  const int n = static_cast<int>(jobs.size());

  std::map<std::string, std::unique_ptr<RldsWriter>> writers;
  if (o.record)
    for (const auto& c : configs)
      writers[c.name] = std::make_unique<RldsWriter>((fs::path(o.out) / "rlds" / c.name).string(), "fpc_eval", "train",
                                                     static_cast<std::int64_t>(o.trials * o.families.size()));
  nlohmann::json episodes = nlohmann::json::array();
  std::map<std::string, std::vector<double>> keyframe_ms, step_ms;
  struct Sheet {
    std::string title, file;
    std::vector<Frame> frames;
  };
  std::vector<Sheet> sheets;
  int sheet_corrected = 0, sheet_failed = 0, sheet_success = 0;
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
        double policy_s = 0;
        for (const auto& t : log.timing) {
          (t.keyframe ? out.keyframe_ms : out.step_ms).push_back(1000 * t.latency_s());
          policy_s += t.policy_s;
        }
        nlohmann::json calls = nlohmann::json::array();
        for (const auto& call : log.calls)
          calls.push_back({{"step", call.step},
                           {"event", to_string(call.event)},
                           {"kind", to_string(call.kind)},
                           {"text", call.text},
                           {"early", call.early},
                           {"wait_ms", 1000 * call.wait_s}});
        out.row = {{"config", cfg.name},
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
                   {"supervisor_failures", log.supervisor_failures},
                   {"policy_failures", log.policy_failures},
                   {"policy_error", log.policy_error},
                   {"early_answers_used", log.early_used},
                   {"first_close", first_close(env.metrics())},
                   {"answers", kinds},
                   {"safety",
                    {{"non_finite", log.safety.non_finite},
                     {"clamped", log.safety.clamped},
                     {"workspace", log.safety.workspace},
                     {"debounced", log.safety.debounced}}},
                   {"policy_ms_per_step", log.steps ? 1000 * policy_s / log.steps : 0.0},
                   {"calls", calls}};
        out.corrected_success = log.corrections > 0 && log.outcome.success;
        out.frames = std::move(log.frames);
        if (o.record)
          out.example = sim::serialize_episode(to_episode_result(env, log, o.record_format == "png"), job.trial);
        return out;
      },
      [&](int k, EpisodeOut&& e) {
        const std::string& name = e.row["config"].get_ref<const std::string&>();
        auto& km = keyframe_ms[name];
        km.insert(km.end(), e.keyframe_ms.begin(), e.keyframe_ms.end());
        auto& sm = step_ms[name];
        sm.insert(sm.end(), e.step_ms.begin(), e.step_ms.end());
        if (o.record) writers[name]->write(e.example);
        const bool success = e.row["success"];
        std::string why;
        if (e.corrected_success && sheet_corrected < (o.sheets + 1) / 2) {
          why = "the supervisor corrected it, success";
          ++sheet_corrected;
        } else if (!success && !sheet_failed && o.sheets > 1) {
          why = "failure";
          ++sheet_failed;
        } else if (success && !sheet_success && o.sheets > 2) {
          why = "success";
          ++sheet_success;
        }
        if (!why.empty() && static_cast<int>(sheets.size()) < o.sheets && !e.frames.empty()) {
          char file[128];
          std::snprintf(file, sizeof file, "sheets/%s_%s_trial%d.png", name.c_str(),
                        e.row["task"].get<std::string>().c_str(), e.row["trial"].get<int>());
          std::string title = name + ", " + e.row["task"].get<std::string>() + " trial " +
                              std::to_string(e.row["trial"].get<int>()) + ": " + why + " (\"" +
                              e.row["instruction"].get<std::string>() + "\")";
          sheets.push_back({title, file, std::move(e.frames)});
        }
        episodes.push_back(std::move(e.row));
        progress.update(k + 1);
      });
  progress.finish();
  for (auto& [name, writer] : writers)
    writer->finish(sim::sim_features(o.image_size, true, o.record_format),
                   "fpc eval closed-loop episodes, configuration " + name + ".");

  // Aggregate.
  nlohmann::json results;
  results["options"] = {{"tasks", nlohmann::json::array()},
                        {"trials", o.trials},
                        {"seed", o.seed},
                        {"policy", o.policy},
                        {"supervisor", o.supervisor},
                        {"supervisor_model", o.supervisor_model},
                        {"no_correction_model", o.no_correction_model},
                        {"supervisor_camera", o.controller.supervisor_camera},
                        {"perturb", {{"min", o.perturb.min}, {"max", o.perturb.max}}},
                        {"correction_mode", to_string(o.controller.mode)},
                        {"max_retries", o.controller.max_retries},
                        {"small_step", o.controller.steps.small_step},
                        {"large_step", o.controller.steps.large_step},
                        {"lookahead", o.controller.lookahead},
                        {"on_failure", to_string(o.controller.on_failure)},
                        {"fusion", to_string(o.controller.fusion.method)},
                        {"fusion_history", o.controller.fusion.history},  // 0: the chunk length
                        {"jobs", o.jobs},
                        {"variant", o.variant}};
  for (auto f : o.families) results["options"]["tasks"].push_back(sim::to_string(f));
  std::map<std::string, std::vector<int>> success_by_config;  // in (family, trial) order
  for (const auto& c : configs) {
    nlohmann::json cj;
    int all_k = 0, all_g = 0, all_n = 0, calls = 0, failures = 0, corrections = 0, disturbances = 0, stopped = 0;
    int policy_failures = 0;
    std::map<std::string, int> kinds;
    double rate_sum = 0, grasp_sum = 0;
    for (auto f : o.families) {
      int k = 0, g = 0, cnt = 0;
      for (const auto& e : episodes) {
        if (e["config"] != c.name || e["task"] != sim::to_string(f)) continue;
        ++cnt;
        k += e["success"].get<bool>();
        g += e["grasped"].get<bool>();
        calls += e["supervisor_calls"].get<int>();
        failures += e["supervisor_failures"].get<int>();
        policy_failures += e["policy_failures"].get<int>();
        corrections += e["corrections"].get<int>();
        disturbances += e["disturbances"].get<int>();
        stopped += e["stopped"].get<bool>();
        for (const auto& [kind, v] : e["answers"].items()) kinds[kind] += v.get<int>();
        success_by_config[c.name].push_back(e["success"].get<bool>());
      }
      cj["tasks"][sim::to_string(f)] = {{"grasp", rate(g, cnt)}, {"task", rate(k, cnt)}};
      all_k += k;
      all_g += g;
      all_n += cnt;
      rate_sum += cnt ? static_cast<double>(k) / cnt : 0;
      grasp_sum += cnt ? static_cast<double>(g) / cnt : 0;
    }
    const double nf = static_cast<double>(o.families.size());
    cj["average"] = {{"task", rate(all_k, all_n)}, {"grasp", rate(all_g, all_n)}};
    cj["average"]["task"]["rate"] = rate_sum / nf;
    cj["average"]["grasp"]["rate"] = grasp_sum / nf;
    cj["episodes"] = all_n;
    cj["supervised"] = c.supervised;
    cj["supervisor"] = c.supervised ? c.supervisor : "none";
    cj["perturb"] = c.perturb;
    cj["fusion"] = to_string(c.controller.fusion.method);
    cj["correction_mode"] = to_string(c.controller.mode);
    cj["supervisor_calls_per_episode"] = all_n ? static_cast<double>(calls) / all_n : 0.0;
    cj["corrections_per_episode"] = all_n ? static_cast<double>(corrections) / all_n : 0.0;
    cj["supervisor_failures"] = failures;
    cj["policy_failures"] = policy_failures;
    cj["disturbances"] = disturbances;
    cj["stopped"] = stopped;
    cj["answers"] = kinds;
    cj["first_close"] = first_close_summary(episodes, c.name);
    cj["latency"] = {{"non_keyframe", latency_summary(step_ms[c.name])},
                     {"keyframe", latency_summary(keyframe_ms[c.name])}};
    results["configs"][c.name] = cj;
  }
  results["config_order"] = names;
  results["not_applicable"] = not_applicable;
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
  nlohmann::json sheet_list = nlohmann::json::array();
  fs::create_directories(fs::path(o.out) / "sheets");
  for (const auto& s : sheets) {
    std::vector<sim::Image> frames;
    for (const auto& f : s.frames) frames.push_back({f.width, f.height, f.rgb});
    sim::write_contact_sheet((fs::path(o.out) / s.file).string(), frames, 8);
    sheet_list.push_back({{"title", s.title}, {"file", s.file}});
  }
  results["sheets"] = sheet_list;

  // A server's error text may be cut inside a UTF-8 character: such bytes become U+FFFD, they
  // never stop the writer.
  constexpr auto kReplace = nlohmann::json::error_handler_t::replace;
  write_file_atomic((fs::path(o.out) / "results.json").string(), results.dump(2, ' ', false, kReplace) + "\n");
  std::ostringstream csv;
  csv << "config,task,trial,seed,success,grasped,steps,stopped,keyframes,disturbances,supervisor_calls,corrections,"
         "supervisor_failures,policy_ms_per_step\n";
  for (const auto& e : episodes)
    csv << e["config"].get<std::string>() << ',' << e["task"].get<std::string>() << ',' << e["trial"] << ','
        << e["seed"] << ',' << int(e["success"].get<bool>()) << ',' << int(e["grasped"].get<bool>()) << ','
        << e["steps"] << ',' << int(e["stopped"].get<bool>()) << ',' << e["keyframes"] << ',' << e["disturbances"]
        << ',' << e["supervisor_calls"] << ',' << e["corrections"] << ',' << e["supervisor_failures"] << ','
        << e["policy_ms_per_step"].get<double>() << '\n';
  write_file_atomic((fs::path(o.out) / "episodes.csv").string(), csv.str());
  std::ostringstream jl;
  for (const auto& e : episodes) jl << e.dump(-1, ' ', false, kReplace) << '\n';
  write_file_atomic((fs::path(o.out) / "episodes.jsonl").string(), jl.str());
  write_file_atomic((fs::path(o.out) / "results.md").string(), results_markdown(results));
  write_file_atomic((fs::path(o.out) / "report.html").string(), results_html(results));
  return results;
}

}  // namespace fpc::runtime
