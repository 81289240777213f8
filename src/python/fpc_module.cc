// `import fpc`: fpc's C++ under Python (pybind11). The same objects the CLI drives: fusion
// (CogACT's ensembler interface), the supervisor's language, supervisor backends, the step-wise
// Controller, fpc's MuJoCo suite, and the gen-data / eval commands. No libtorch here: the
// embedded models load libfpc_learn.so on first use, as the CLI does. The GIL is released
// during fpc's own work; C++ exceptions arrive as ValueError (bad arguments) or RuntimeError.
#include <dlfcn.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "core/strings.h"
#include "data/failure_dataset.h"
#include "data/failure_writer.h"
#include "data/jpeg.h"
#include "data/preview.h"
#include "fusion/fusion_stream.h"
#include "policy/policy_spec.h"
#include "runtime/controller.h"
#include "runtime/eval.h"
#include "runtime/policy_loader.h"
#include "runtime/sim_env.h"
#include "runtime/supervisor_client.h"
#include "runtime/supervisor_eval.h"
#include "sim/episode.h"
#include "sim/tasks.h"
#include "supervisor/answer.h"
#include "supervisor/correction.h"
#include "supervisor/prompt.h"
#include "supervisor/trigger.h"

namespace py = pybind11;
using namespace pybind11::literals;

namespace fpc::python {

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Image = py::array_t<std::uint8_t, py::array::c_style>;

// Converts a Python object to a float array, or ValueError naming the argument.
Array as_array(const py::handle& h, const char* name) {
  Array a = Array::ensure(h);  // no copy when it is already C-contiguous float64
  if (!a) throw py::value_error(std::string(name) + ": expected an array of numbers");
  return a;
}

Action action_of(const py::handle& h, const char* name) {
  Array a = as_array(h, name);
  if (!a || a.ndim() != 1 || a.shape(0) != kActionDim)
    throw py::value_error(std::string(name) + ": expected 7 numbers [dx, dy, dz, drx, dry, drz, g]");
  Action out;
  for (int i = 0; i < kActionDim; ++i) out[i] = a.at(i);
  return out;
}

std::vector<Action> chunk_of(const py::handle& h, const char* name) {
  Array a = as_array(h, name);
  if (!a || a.ndim() != 2 || a.shape(1) != kActionDim || a.shape(0) < 1 || a.shape(0) > policy::kMaxChunkRows) {
    std::string shape;
    if (a)
      for (py::ssize_t d = 0; d < a.ndim(); ++d) shape += (d ? ", " : "") + std::to_string(a.shape(d));
    throw py::value_error(std::string(name) + ": expected an [H, 7] chunk (H at most " +
                          std::to_string(policy::kMaxChunkRows) + "), got shape [" + shape + "]");
  }
  std::vector<Action> chunk(static_cast<std::size_t>(a.shape(0)));
  const double* p = a.data();
  for (std::size_t k = 0; k < chunk.size(); ++k)
    for (int i = 0; i < kActionDim; ++i) chunk[k][i] = p[k * kActionDim + static_cast<std::size_t>(i)];
  return chunk;
}

py::array_t<double> to_array(const Action& a) {
  py::array_t<double> out(kActionDim);
  std::copy(a.v.begin(), a.v.end(), out.mutable_data());
  return out;
}

runtime::Frame frame_of(const py::handle& h, const std::string& name) {
  if (!py::isinstance<py::array>(h) || !py::array::ensure(h).dtype().is(py::dtype::of<std::uint8_t>()))
    throw py::value_error(name + ": expected a uint8 [H, W, 3] image");
  Image a = Image::ensure(h);  // a C-contiguous view (a copy only when the array is strided)
  if (!a || a.ndim() != 3 || a.shape(2) != 3 || a.shape(0) < 1 || a.shape(1) < 1)
    throw py::value_error(name + ": expected a uint8 [H, W, 3] image");
  runtime::Frame f;
  f.height = static_cast<int>(a.shape(0));
  f.width = static_cast<int>(a.shape(1));
  f.rgb.assign(a.data(), a.data() + a.size());
  return f;
}

py::array frame_to_array(const runtime::Frame& f) {
  py::array_t<std::uint8_t> out({f.height, f.width, 3});
  std::copy(f.rgb.begin(), f.rgb.end(), out.mutable_data());
  return std::move(out);
}

// The ensembler of CogACT's interface over fpc's fusion: `pred_action_horizon` chunks fused.
class Ensembler {
 public:
  Ensembler(int pred_action_horizon, const std::string& method, double alpha, double lam, double beta, double act_k) {
    if (pred_action_horizon < 1) throw py::value_error("pred_action_horizon: must be >= 1");
    config_.method = parse_fusion_method(method);
    config_.alpha = alpha;
    config_.lambda = lam;
    config_.beta = beta;
    config_.act_k = act_k;
    config_.history = pred_action_horizon;
    config_.validate();
  }
  void reset() { stream_.reset(); }
  py::array_t<double> ensemble_action(const py::handle& cur_action) {
    const std::vector<Action> chunk = chunk_of(cur_action, "cur_action");
    if (!stream_) {
      if (config_.history > static_cast<int>(chunk.size()))
        throw py::value_error("cur_action: " + std::to_string(chunk.size()) + " rows, fewer than pred_action_horizon " +
                              std::to_string(config_.history));
      stream_.emplace(config_, static_cast<int>(chunk.size()));
    }
    if (static_cast<int>(chunk.size()) != stream_->history().horizon())
      throw py::value_error("cur_action: " + std::to_string(chunk.size()) + " rows after chunks of " +
                            std::to_string(stream_->history().horizon()));
    return to_array(stream_->step(chunk));
  }
  std::string method() const { return std::string(to_string(config_.method)); }

 private:
  FusionConfig config_;
  std::optional<FusionStream> stream_;
};

// A Python callable as the policy: it gets the observation dict step() got.
class CallablePolicy final : public learn::PolicyBackend {
 public:
  CallablePolicy(py::function f, std::vector<std::string> cameras) : f_(std::move(f)), cameras_(std::move(cameras)) {}
  std::vector<Action> predict(const learn::PolicyObservation& o, std::uint64_t seed) override {
    py::gil_scoped_acquire gil;
    py::dict obs = current_ ? py::dict(*current_) : py::dict();
    obs["instruction"] = o.instruction;
    obs["gripper_command"] = o.gripper;
    obs["seed"] = seed;
    py::object out = f_(obs);
    return chunk_of(out, "the policy's return value");
  }
  int horizon() const override { return 0; }
  std::vector<std::string> cameras() const override { return cameras_; }
  void set_observation(const py::dict* obs) { current_ = obs; }

 private:
  py::function f_;
  std::vector<std::string> cameras_;
  const py::dict* current_ = nullptr;
};

// A Python callable as the supervisor: fn(image, instruction, event) -> the answer text, for
// harnesses whose supervisor is Python (a privileged oracle, a VLM client of their own). Its
// exceptions are the backend's failures: the controller's on_failure decides, as for a timeout.
class CallableSupervisor final : public runtime::Supervisor {
 public:
  explicit CallableSupervisor(py::function f) : f_(std::move(f)) {}
  ~CallableSupervisor() override {
    py::gil_scoped_acquire gil;
    f_ = py::function();
  }
  runtime::SupervisorReply ask(const runtime::SupervisorQuery& q) override {
    py::gil_scoped_acquire gil;
    try {
      py::object image = q.image ? py::object(frame_to_array(*q.image)) : py::object(py::none());
      py::object out = f_(image, q.instruction, std::string(to_string(q.event)));
      if (!py::isinstance<py::str>(out))
        return {
            false, "",
            "the supervisor callable returned " + std::string(py::str(py::type::of(out))) + ", not the answer text"};
      return {true, out.cast<std::string>(), ""};
    } catch (py::error_already_set& e) {
      std::string what = e.what();  // its first line: "KeyError: 'x'" (pybind11 appends the traceback)
      what = what.substr(0, what.find('\n'));
      return {false, "", "the supervisor callable raised " + what};
    }
  }

 private:
  py::function f_;
};

struct PySupervisor {
  std::shared_ptr<runtime::Supervisor> backend;
  LanguageConfig language;
  std::string camera;
};

Answer parse_or_throw(const std::string& text, const LanguageConfig& lang) {
  const ParseResult r = parse_answer(text, lang);
  if (!r.ok) throw py::value_error("answer '" + text + "': " + r.error);
  return r.answer;
}

// The shipped models: ./models, else the ones installed beside this extension (pip install ., cmake
// --install), else the source tree's.
std::string models_dir() {
  std::vector<std::string> dirs = {"models"};
  Dl_info self{};
  if (::dladdr(reinterpret_cast<void*>(&models_dir), &self) && self.dli_fname)
    dirs.push_back((std::filesystem::path(self.dli_fname).parent_path() / "models").string());
  dirs.push_back(FPC_SOURCE_DIR "/models");
  for (const std::string& d : dirs)
    if (std::filesystem::exists(d + "/policy/config.json")) return d;
  return "models";
}

// triggers=: "gripper,hesitation" or ["gripper", "hesitation"].
std::vector<std::string> trigger_names_of(const py::object& triggers) {
  if (py::isinstance<py::str>(triggers)) return parse_trigger_names(triggers.cast<std::string>());
  if (!py::isinstance<py::sequence>(triggers))
    throw py::value_error("triggers: expected a comma list (\"gripper,hesitation\") or a list of names");
  std::vector<std::string> names;
  for (const py::handle& name : triggers.cast<py::sequence>()) {
    if (!py::isinstance<py::str>(name)) throw py::value_error("triggers: the names must be strings");
    names.push_back(name.cast<std::string>());
  }
  return names;
}

class PyController {
 public:
  PyController(py::object policy, std::optional<PySupervisor> supervisor, const std::string& fusion, int history,
               double alpha, double lam, const std::string& correction_mode, int max_retries, int lookahead,
               const std::string& on_failure, const std::string& on_policy_failure,
               const std::string& supervisor_camera, std::vector<std::string> policy_cameras, int threads,
               double policy_timeout, int policy_retries, const std::string& policy_spec, double small_step,
               double large_step, int settle_steps, int correction_steps, double lift, const py::object& triggers,
               int hesitation_steps, double hesitation_motion, int hesitation_cooldown,
               const std::string& hesitation_rule, double hesitation_agreement, int after_grasp_steps,
               double after_grasp_closure, bool regrasp, int regrasp_open_steps, double regrasp_lift,
               int regrasp_lift_steps, int max_regrasps, bool regrasp_close_unasked, bool commit) {
    runtime::ControllerConfig c;
    c.trigger.names = trigger_names_of(triggers);
    c.trigger.hesitation.steps = hesitation_steps;
    c.trigger.hesitation.motion = hesitation_motion;
    c.trigger.hesitation.cooldown = hesitation_cooldown;
    c.trigger.hesitation.rule = parse_hesitation_rule(hesitation_rule);
    c.trigger.hesitation.agreement = hesitation_agreement;
    c.trigger.after_grasp.steps = after_grasp_steps;
    c.trigger.after_grasp.min_closure = after_grasp_closure;
    c.trigger.validate();
    c.settle_steps = settle_steps;
    c.correction_steps = correction_steps;
    c.lift = lift;
    c.regrasp = regrasp;
    c.regrasp_open_steps = regrasp_open_steps;
    c.regrasp_lift = regrasp_lift;
    c.regrasp_lift_steps = regrasp_lift_steps;
    c.max_regrasps = max_regrasps;
    c.regrasp_close_unasked = regrasp_close_unasked;
    c.commit = commit;
    c.steps.small_step = small_step;
    c.steps.large_step = large_step;
    c.steps.validate();
    c.fusion.method = parse_fusion_method(fusion);
    c.fusion.history = history;
    c.fusion.alpha = alpha;
    c.fusion.lambda = lam;
    c.mode = runtime::parse_correction_mode(correction_mode);
    c.max_retries = max_retries;
    c.lookahead = lookahead;
    c.on_failure = runtime::parse_failure_policy(on_failure);
    c.on_policy_failure = runtime::parse_failure_policy(on_policy_failure);
    if (supervisor) {
      supervisor_ = supervisor->backend;
      c.language = supervisor->language;
      c.supervisor_camera = supervisor_camera == "auto" ? supervisor->camera : canonical_camera(supervisor_camera);
    }
    if (py::isinstance<py::function>(policy)) {
      auto p = std::make_unique<CallablePolicy>(policy.cast<py::function>(), std::move(policy_cameras));
      callable_ = p.get();
      policy_ = std::move(p);
    } else {
      std::string name = policy.cast<std::string>();
      if (name == "models/policy") name = models_dir() + "/policy";
      policy::RemoteOptions remote;
      remote.timeout_s = policy_timeout;
      remote.retries = policy_retries;
      remote.spec = policy_spec;
      py::gil_scoped_release release;
      policy_ = runtime::load_policy(name, threads, remote);
    }
    controller_ = std::make_unique<runtime::Controller>(*policy_, supervisor_.get(), c);
  }

  void reset(const std::string& instruction, std::uint64_t seed) { controller_->reset(instruction, seed); }

  // An observation dict into the controller's observation and step context (the commanded position,
  // the workspace), checked.
  void read_observation(const py::dict& obs, runtime::Observation& o, runtime::StepContext& ctx) const {
    for (const std::string& cam : controller_->cameras()) {
      if (!obs.contains(cam.c_str()))
        throw py::value_error("observation: no '" + cam + "' image (the controller needs " +
                              join(controller_->cameras()) + ")");
      o.images.push_back(frame_of(obs[cam.c_str()], "observation['" + cam + "']"));
    }
    if (obs.contains("state")) {
      Array s = as_array(obs["state"], "observation['state']");
      if (!s || s.ndim() != 1 || s.shape(0) != 7)
        throw py::value_error("observation['state']: expected 7 numbers [x, y, z, roll, pitch, yaw, gripper closure]");
      for (int i = 0; i < 7; ++i) o.state[static_cast<std::size_t>(i)] = s.at(i);
      o.pose = {o.state[0], o.state[1], o.state[2], o.state[5]};
    }
    ctx.commanded = {o.state[0], o.state[1], o.state[2]};
    if (obs.contains("commanded_position")) {
      Array c = as_array(obs["commanded_position"], "observation['commanded_position']");
      if (!c || c.size() != 3) throw py::value_error("observation['commanded_position']: expected 3 numbers");
      ctx.commanded = {c.data()[0], c.data()[1], c.data()[2]};
      if (!runtime::finite_position(ctx.commanded))
        throw py::value_error("observation['commanded_position']: not finite");
    }
    if (obs.contains("workspace")) {
      Array w = as_array(obs["workspace"], "observation['workspace']");
      if (!w || w.size() != 6) throw py::value_error("observation['workspace']: expected [[lo x3], [hi x3]]");
      ctx.workspace.lo = {w.data()[0], w.data()[1], w.data()[2]};
      ctx.workspace.hi = {w.data()[3], w.data()[4], w.data()[5]};
      if (!runtime::valid_workspace(ctx.workspace))
        throw py::value_error("observation['workspace']: not a box (NaN, or a lower bound above its upper bound)");
    }
  }

  py::array_t<double> step(const py::dict& obs, const py::object& disturb) {
    runtime::Observation o;
    runtime::StepContext ctx;
    read_observation(obs, o, ctx);
    py::object disturbed;  // the displaced observation, alive until the step ends
    if (!disturb.is_none()) {
      // At a keyframe (once per gripper change, not on its retries), before the supervisor looks:
      // disturb() displaces the hand and returns the observation then, or None for no disturbance.
      ctx.disturb = [&](runtime::Observation& out, runtime::StepContext& x) {
        py::gil_scoped_acquire gil;
        py::object r = disturb();
        if (r.is_none()) return false;
        if (!py::isinstance<py::dict>(r))
          throw py::type_error("disturb(): expected the displaced observation (a dict) or None");
        disturbed = r;
        runtime::Observation o2;
        read_observation(disturbed.cast<py::dict>(), o2, x);
        out = std::move(o2);
        return true;
      };
    }
    if (callable_) callable_->set_observation(&obs);
    runtime::StepResult r;
    {
      py::gil_scoped_release release;  // a callable policy takes it back while it runs
      r = controller_->step(o, ctx);
    }
    if (callable_) callable_->set_observation(nullptr);
    disturbed_ = !disturbed.is_none();
    last_ = r;
    return to_array(r.action);
  }

  py::dict info() const {
    py::dict d;
    d["step"] = controller_->steps() - 1;
    d["keyframe"] = last_.timing.keyframe;
    d["stop"] = last_.stop;
    d["policy_failed"] = last_.timing.policy_failed;
    d["policy_ms"] = 1000 * last_.timing.policy_s;
    d["supervisor_ms"] = 1000 * last_.timing.supervisor_s;
    d["disturbed"] = disturbed_;
    const auto& calls = controller_->log().calls;
    if (last_.timing.asked && !calls.empty() && calls.back().step == controller_->steps() - 1) {
      d["supervisor_trigger"] = calls.back().trigger;
      d["supervisor_kind"] = runtime::to_string(calls.back().kind);
      d["supervisor_text"] = calls.back().text;
    }
    return d;
  }

  py::dict log() const {
    const runtime::EpisodeLog& l = controller_->log();
    py::list calls;
    for (const auto& c : l.calls)
      calls.append(py::dict("step"_a = c.step, "trigger"_a = c.trigger, "event"_a = std::string(to_string(c.event)),
                            "kind"_a = runtime::to_string(c.kind), "text"_a = c.text));
    py::dict by_trigger;
    for (const auto& [name, n] : l.by_trigger)
      by_trigger[name.c_str()] = py::dict("calls"_a = n.calls, "nos"_a = n.nos, "corrections"_a = n.corrections);
    return py::dict("steps"_a = l.steps, "keyframes"_a = l.keyframes, "corrections"_a = l.corrections,
                    "regrasps"_a = l.regrasps, "unasked_closes"_a = l.unasked_closes, "commits"_a = l.commits,
                    "disturbances"_a = l.disturbances, "supervisor_failures"_a = l.supervisor_failures,
                    "policy_failures"_a = l.policy_failures, "stopped"_a = l.stopped, "calls"_a = calls,
                    "by_trigger"_a = by_trigger);
  }

  std::vector<std::string> cameras() const { return controller_->cameras(); }

 private:
  std::unique_ptr<learn::PolicyBackend> policy_;
  CallablePolicy* callable_ = nullptr;
  bool disturbed_ = false;  // the last step's disturb() displaced the hand
  std::shared_ptr<runtime::Supervisor> supervisor_;
  std::unique_ptr<runtime::Controller> controller_;
  runtime::StepResult last_;
};

// fpc's MuJoCo suite, gymnasium-style.
class SimEnvironment {
 public:
  SimEnvironment(const std::string& task, std::uint64_t seed, bool variant, int image_size,
                 std::vector<std::string> cameras)
      : family_(sim::parse_task_family(task)), seed_(seed), variant_(variant), cameras_(std::move(cameras)) {
    if (image_size < 16) throw py::value_error("image_size: must be >= 16");
    worker_ = sim::make_sim_worker(image_size);
  }
  py::tuple reset(std::optional<std::uint64_t> seed) {
    if (seed) seed_ = *seed;
    env_ = std::make_unique<runtime::SimEnv>(worker_->scene, worker_->renderer, family_, seed_, variant_);
    t_ = 0;
    return py::make_tuple(observe(), info());
  }
  py::tuple step(const py::handle& action) {
    if (!env_) throw std::runtime_error("sim: call reset() first");
    const Action a = action_of(action, "action");
    {
      py::gil_scoped_release release;
      env_->step(a);
    }
    ++t_;
    const runtime::Outcome out = env_->outcome();
    return py::make_tuple(observe(), out.success ? 1.0 : 0.0, out.success, t_ >= env_->max_steps(), info());
  }
  py::dict observe() {
    if (!env_) throw std::runtime_error("sim: call reset() first");
    runtime::Observation o;
    {
      py::gil_scoped_release release;
      env_->observe(cameras_, o);
    }
    py::dict d;
    for (std::size_t i = 0; i < cameras_.size(); ++i) d[cameras_[i].c_str()] = frame_to_array(o.images[i]);
    py::array_t<double> state(7);
    std::copy(o.state.begin(), o.state.end(), state.mutable_data());
    d["state"] = state;
    const auto c = env_->commanded_position();
    d["commanded_position"] = py::make_tuple(c[0], c[1], c[2]);
    const runtime::Workspace w = env_->workspace();
    d["workspace"] =
        py::make_tuple(py::make_tuple(w.lo[0], w.lo[1], w.lo[2]), py::make_tuple(w.hi[0], w.hi[1], w.hi[2]));
    d["prompt"] = env_->instruction();
    return d;
  }
  py::dict info() const {
    const runtime::Outcome out = env_->outcome();
    return py::dict("step"_a = t_, "grasped"_a = out.grasped, "success"_a = out.success, "seed"_a = seed_);
  }
  std::string instruction() const { return env_ ? env_->instruction() : ""; }
  int max_steps() const { return env_ ? env_->max_steps() : 0; }
  std::uint64_t seed() const { return seed_; }

 private:
  sim::TaskFamily family_;
  std::uint64_t seed_;
  bool variant_;
  std::vector<std::string> cameras_;
  std::unique_ptr<sim::SimWorker> worker_;
  std::unique_ptr<runtime::SimEnv> env_;
  int t_ = 0;
};

GripperEvent event_of(const std::string& e) { return parse_gripper_event(e); }

py::object json_to_py(const nlohmann::json& j);

// gen-data's output (fpc_failure.jsonl, images/, dataset_info.json, stats.json, preview) from
// records a Python loop makes: LIBERO's annotated keyframes (fpc.libero failures).
class PyFailureWriter {
 public:
  PyFailureWriter(const std::string& out, bool corrections, bool examples) : out_(out) {
    if (out.empty()) throw py::value_error("out: a folder");
    std::filesystem::create_directories(out);
    std::filesystem::remove(std::filesystem::path(out) / kFailureJsonl);
    PromptConfig p;
    p.examples = examples;
    writer_ = std::make_unique<FailureWriter>(out, OutputFormat::kShareGpt, p, LanguageConfig{}, corrections);
  }
  void add(const py::handle& image, const std::string& instruction, const std::string& event, const py::handle& delta,
           const Answer& answer, std::int64_t episode, int step, const std::string& camera, const std::string& dataset,
           const std::string& file, const std::string& split) {
    if (!writer_) throw std::runtime_error("FailureWriter: finished");
    const runtime::Frame f = frame_of(image, "image");
    Array d = as_array(delta, "delta");
    if (!d || d.ndim() != 1 || d.shape(0) != kAxes) throw py::value_error("delta: expected [dx, dy, dz, drz]");
    FailureRecord r;
    r.dataset = dataset;
    r.split = split;
    r.file = file;
    r.camera = camera;
    r.instruction = instruction;
    r.episode = episode;
    r.step = r.keyframe = step;
    r.event = parse_gripper_event(event);
    for (int i = 0; i < kAxes; ++i) r.delta[static_cast<std::size_t>(i)] = d.at(i);
    r.answer = answer;
    const std::string jpeg = encode_jpeg(f.rgb.data(), f.width, f.height, 90);
    r.image = jpeg;
    writer_->add(r);
    ++records_;
  }
  py::object finish(const py::dict& stats) {
    if (!writer_) throw std::runtime_error("FailureWriter: finished");
    const std::string text = py::module_::import("json").attr("dumps")(stats).cast<std::string>();
    nlohmann::ordered_json s = nlohmann::ordered_json::parse(text);
    s.update(writer_->answer_stats());
    writer_->finish(s);
    writer_.reset();
    write_failure_preview(out_);
    return json_to_py(nlohmann::json::parse(s.dump()));
  }
  std::int64_t records() const { return records_; }

 private:
  std::string out_;
  std::unique_ptr<FailureWriter> writer_;
  std::int64_t records_ = 0;
};

std::string ask_text(PySupervisor& s, const py::handle& image, const std::string& instruction,
                     const std::string& event) {
  const runtime::Frame f = frame_of(image, "image");
  runtime::SupervisorQuery q;
  q.image = &f;
  q.instruction = instruction;
  q.event = event_of(event);
  q.prompt = build_prompt(instruction, q.event, s.language);
  runtime::SupervisorReply r;
  {
    py::gil_scoped_release release;
    r = s.backend->ask(q);
  }
  if (!r.ok) throw std::runtime_error("supervisor: " + r.error);
  return r.text;
}

struct PyTrigger {
  GripperTrigger trigger;
  TriggerConfig config;
};

py::object json_to_py(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

}  // namespace

}  // namespace fpc::python

using namespace fpc;
using namespace fpc::python;

namespace fpc {
void bind_rlds(py::module_& m);  // rlds_module.cc: fpc.RldsWriter
}  // namespace fpc

PYBIND11_MODULE(_fpc, m) {
  m.doc() = "FPC-VLA in C++: fusion, the supervisor's language and backends, the step-wise controller, fpc's sim.";
  fpc::bind_rlds(m);

  py::class_<Ensembler>(m, "Ensembler", "CogACT's AdaptiveEnsembler interface over any of fpc's fusion methods.")
      .def(py::init<int, const std::string&, double, double, double, double>(), "pred_action_horizon"_a,
           "method"_a = "dual-stream", "alpha"_a = 0.1, "lam"_a = 0.01, "beta"_a = 0.01, "act_k"_a = 0.01,
           "pred_action_horizon: the chunks fused per step (N); method: dual-stream, latest, mean, no-decay, act, "
           "adaptive.")
      .def("reset", &Ensembler::reset, "Forgets the chunk history (a new episode).")
      .def("ensemble_action", &Ensembler::ensemble_action, "cur_action"_a,
           "Adds the [H, 7] chunk predicted now; returns the fused [7] action for now.")
      .def_property_readonly("method", &Ensembler::method);

  py::class_<Answer>(m, "Answer", "A supervisor answer: approve (Yes) or No with per-axis corrections.")
      .def(py::init<>())
      .def_readwrite("approve", &Answer::approve)
      .def_property_readonly("has_correction", &Answer::has_correction)
      .def_property_readonly(
          "axes",
          [](const Answer& a) {
            py::dict d;
            const char* names[] = {"x", "y", "z", "rz"};
            for (int i = 0; i < kAxes; ++i) {
              const AxisClause& c = a.axes[static_cast<std::size_t>(i)];
              if (c.present())
                d[names[i]] = py::make_tuple(c.sign, c.magnitude == Magnitude::kLarge ? "large" : "small");
            }
            return d;
          },
          "{axis: (sign, 'small' | 'large')} for the axes with a clause")
      .def("__repr__", [](const Answer& a) { return "fpc.Answer('" + render_answer(a, LanguageConfig{}) + "')"; })
      .def("__eq__", [](const Answer& a, const Answer& b) { return a == b; });

  m.def(
      "prompt",
      [](const std::string& instruction, const std::string& event, bool examples) {
        PromptConfig p;
        p.examples = examples;
        return build_prompt(instruction, event_of(event), LanguageConfig{}, p);
      },
      "instruction"_a, "event"_a = "close", "examples"_a = true, "The supervisor's prompt (paper Table 2).");
  m.def(
      "parse_answer", [](const std::string& text) { return parse_or_throw(text, LanguageConfig{}); }, "text"_a,
      "Parses a (possibly sloppy) answer; ValueError with the reason when it does not parse.");
  m.def(
      "render_answer", [](const Answer& a) { return render_answer(a, LanguageConfig{}); }, "answer"_a);
  m.def(
      "render_delta",
      [](double dx, double dy, double dz, double drz) {
        return render_delta({dx, dy, dz, drz}, LanguageConfig{});
      },
      "dx"_a, "dy"_a, "dz"_a, "drz"_a,
      "The answer for a pose change (paper Sec. 3.4 thresholds), as gen-data writes it.");
  m.def(
      "correct",
      [](const py::handle& action, const Answer& answer, double small_step, double large_step) {
        CorrectionConfig c;
        c.small_step = small_step;
        c.large_step = large_step;
        c.validate();
        return to_array(apply_correction(action_of(action, "action"), answer, c));
      },
      "action"_a, "answer"_a, "small_step"_a = 0.01, "large_step"_a = 0.1,
      "Algorithm 2's correction: a + [dx, dy, dz, 0, 0, drz, 0] for the answer's clauses.");

  py::class_<PyTrigger>(m, "Trigger", "The keyframe trigger |g_t - g_{t-1}| > delta_g (paper Eq. g).")
      .def(py::init([](double delta_g) {
             PyTrigger t;
             t.config.delta_g = delta_g;
             return t;
           }),
           "delta_g"_a = 0.5)
      .def(
          "update", [](PyTrigger& t, double g) { return t.trigger.update(g, t.config); }, "g"_a,
          "Whether gripper command g (1 = closed) makes this step a keyframe; remembers g.")
      .def(
          "event",
          [](const PyTrigger& t, double g) { return std::string(to_string(keyframe_event(t.trigger.previous, g))); },
          "g"_a, "close or open: what a change to g would do")
      .def_property_readonly("previous", [](const PyTrigger& t) { return t.trigger.previous; })
      .def("reset", [](PyTrigger& t) { t.trigger.previous = 0; });

  py::class_<PySupervisor>(m, "Supervisor", "A supervisor backend: the embedded model or a VLM behind an OpenAI API.")
      .def_static(
          "embedded",
          [](const std::string& model_dir, int threads) {
            const std::string dir = model_dir == "models/supervisor" ? models_dir() + "/supervisor" : model_dir;
            py::gil_scoped_release release;
            return PySupervisor{runtime::make_embedded_supervisor(dir, threads),
                                runtime::supervisor_model_language(dir),
                                runtime::resolve_supervisor_camera("auto", "embedded", dir, false)};
          },
          "model_dir"_a = "models/supervisor", "threads"_a = 1)
      .def_static(
          "openai",
          [](const std::string& url, const std::string& model, const std::string& api_key_env, double timeout,
             int retries, const std::string& camera) {
            runtime::OpenAiOptions o;
            o.base_url = url;
            o.model = model;
            o.api_key_env = api_key_env;
            o.timeout_s = timeout;
            o.retries = retries;
            return PySupervisor{runtime::make_openai_supervisor(o), LanguageConfig{}, canonical_camera(camera)};
          },
          "url"_a, "model"_a = "", "api_key_env"_a = "OPENAI_API_KEY", "timeout"_a = 10.0, "retries"_a = 1,
          "camera"_a = "image_0")
      .def_static(
          "callable",
          [](py::function fn, const std::string& camera) {
            return PySupervisor{std::make_shared<CallableSupervisor>(std::move(fn)), LanguageConfig{},
                                canonical_camera(camera)};
          },
          "fn"_a, "camera"_a = "image_1",
          "fn(image, instruction, event) -> answer text: a supervisor written in Python (an oracle, a VLM client). "
          "Its exceptions count as the backend failing.")
      .def_readonly("camera", &PySupervisor::camera, "the camera this supervisor should be shown")
      .def("ask_text", &ask_text, "image"_a, "instruction"_a, "event"_a = "close",
           "The answer text for a keyframe image (RuntimeError when the backend fails).")
      .def(
          "ask",
          [](PySupervisor& s, const py::handle& image, const std::string& instruction, const std::string& event) {
            return parse_or_throw(ask_text(s, image, instruction, event), s.language);
          },
          "image"_a, "instruction"_a, "event"_a = "close", "The parsed answer for a keyframe image.");

  py::class_<PyFailureWriter>(
      m, "FailureWriter", "gen-data's output from a Python loop's keyframe records (fpc train supervisor reads it).")
      .def(py::init<const std::string&, bool, bool>(), "out"_a, "corrections"_a = true, "examples"_a = true)
      .def("add", &PyFailureWriter::add, "image"_a, "instruction"_a, "event"_a, "delta"_a, "answer"_a, "episode"_a,
           "step"_a, "camera"_a = "wrist", "dataset"_a = "fpc_python", "file"_a = "", "split"_a = "train",
           "One record: the keyframe image (uint8 [H, W, 3], JPEG-encoded here), the answer (fpc.parse_answer of "
           "fpc.render_delta), delta [dx, dy, dz, drz] for meta.delta.")
      .def("finish", &PyFailureWriter::finish, "stats"_a,
           "Writes stats.json (these entries and the answer counts), dataset_info.json and the preview, then "
           "fpc_failure.jsonl into place; returns the stats.")
      .def_property_readonly("records", &PyFailureWriter::records);

  py::class_<PyController>(m, "Controller", "FPC's closed loop, step by step, for a harness that owns the environment.")
      .def(
          py::init<py::object, std::optional<PySupervisor>, const std::string&, int, double, double, const std::string&,
                   int, int, const std::string&, const std::string&, const std::string&, std::vector<std::string>, int,
                   double, int, const std::string&, double, double, int, int, double, const py::object&, int, double,
                   int, const std::string&, double, int, double, bool, int, double, int, int, bool, bool>(),
          "policy"_a, "supervisor"_a = py::none(), "fusion"_a = "dual-stream", "history"_a = 4, "alpha"_a = 0.1,
          "lam"_a = 0.01, "correction_mode"_a = "hold", "max_retries"_a = 3, "lookahead"_a = 0,
          "on_failure"_a = "fail-open", "on_policy_failure"_a = "fail-safe", "supervisor_camera"_a = "auto",
          "policy_cameras"_a = std::vector<std::string>{"image_1"}, "threads"_a = 1, "policy_timeout"_a = 10.0,
          "policy_retries"_a = 1, "policy_spec"_a = "auto", "small_step"_a = 0.01, "large_step"_a = 0.1,
          "settle_steps"_a = 0, "correction_steps"_a = 1, "lift"_a = 0.0, "triggers"_a = "gripper",
          "hesitation_steps"_a = 8, "hesitation_motion"_a = 0.01, "hesitation_cooldown"_a = 20,
          "hesitation_rule"_a = "still", "hesitation_agreement"_a = 0.0, "after_grasp_steps"_a = 5,
          "after_grasp_closure"_a = 0.0, "regrasp"_a = false, "regrasp_open_steps"_a = 5, "regrasp_lift"_a = 0.02,
          "regrasp_lift_steps"_a = 5, "max_regrasps"_a = 2, "regrasp_close_unasked"_a = false, "commit"_a = false,
          "small_step / large_step: what a Small / Large clause adds to the action (m, rad; Algorithm 2's step "
          "sizes). settle_steps: hold / still mode, steps of no motion after a corrected No before asking "
          "again. correction_steps: hold / still mode, a corrected No's motion lasts this many steps, the "
          "policy's motion waiting. lift > 0: at a close, those steps between as many up (+lift in z each) and "
          "down. triggers: when the supervisor is asked, \"gripper\" (the paper's: a gripper change) plus fpc's "
          "\"hesitation\" (the hand stalls with the gripper unchanged for hesitation_steps, its net commanded "
          "motion below hesitation_motion; or, hesitation_rule \"disagree\" / \"either\", the fusion's chunk "
          "agreement below hesitation_agreement; at most once per hesitation_cooldown steps) and \"after-grasp\" "
          "(the close question again after_grasp_steps after a close; with after_grasp_closure > 0 only when "
          "the measured closure, state[6], reached it: fingers stopped short hold something), as "
          "\"gripper,hesitation\" or a list; "
          "log()[\"calls\"] names each call's trigger. fpc's corrections that last (hold / still mode, off by "
          "default): regrasp=True (with the after-grasp trigger), at most max_regrasps times an episode, answers "
          "its No by opening in place for regrasp_open_steps, backing off regrasp_lift_steps of +regrasp_lift (m) "
          "in z, open, then (a corrected No) across by the correction for correction_steps, and the policy "
          "resumes with its chunk history cleared (regrasp_close_unasked=True: its next close goes ahead unasked, "
          "the after-grasp question judging it); commit=True makes a gripper change's corrected No execute the "
          "change once the correction is carried out, not asked again; log()[\"regrasps\"], "
          "log()[\"commits\"] count them. policy: a model directory, TorchScript file, server URL "
          "(ws://, http://.../act, .../api/inference), or a callable observation -> [H, 7] chunk (it sees "
          "policy_cameras' images).")
      .def("reset", &PyController::reset, "instruction"_a, "seed"_a = 0, "Starts an episode.")
      .def("step", &PyController::step, "observation"_a, "disturb"_a = py::none(),
           "observation: {camera: uint8 [H, W, 3], 'state': [7], optional 'commanded_position', 'workspace'} -> the "
           "[7] action to execute. disturb: a callable the controller calls at a keyframe (once per gripper "
           "change, before the supervisor looks: the paper's motion disturbance); it displaces the hand and "
           "returns the observation then, or None for none (info['disturbed'], log()['disturbances']).")
      .def_property_readonly("info", &PyController::info, "what the last step did")
      .def_property_readonly("cameras", &PyController::cameras, "the images each observation must hold")
      .def("log", &PyController::log, "the episode so far");

  py::module_ simm = m.def_submodule("sim", "fpc's MuJoCo tabletop suite, gymnasium-style.");
  py::class_<SimEnvironment>(simm, "Env")
      .def("reset", &SimEnvironment::reset, "seed"_a = py::none(), "-> (observation, info)")
      .def("step", &SimEnvironment::step, "action"_a, "-> (observation, reward, terminated, truncated, info)")
      .def("observe", &SimEnvironment::observe)
      .def_property_readonly("instruction", &SimEnvironment::instruction)
      .def_property_readonly("max_steps", &SimEnvironment::max_steps)
      .def_property_readonly("seed", &SimEnvironment::seed);
  simm.def(
      "make",
      [](const std::string& task, std::uint64_t seed, bool variant, int image_size, std::vector<std::string> cameras) {
        auto env = std::make_unique<SimEnvironment>(task, seed, variant, image_size, std::move(cameras));
        env->reset(std::nullopt);
        return env;
      },
      "task"_a, "seed"_a = 0, "variant"_a = false, "image_size"_a = 128,
      "cameras"_a = std::vector<std::string>{"image_0", "image_1"}, "task: pick_place, stack, put_in or drawer.");

  m.def(
      "gen_data",
      [](const std::string& out, const std::string& rlds, std::vector<std::string> hdf5, const std::string& spec,
         const std::string& split, const std::string& camera, std::int64_t max_episodes, const std::string& lerobot,
         const std::string& episodes) {
        GenDataOptions o;
        o.out = out;
        o.rlds_dir = rlds;
        o.hdf5_files = std::move(hdf5);
        o.lerobot_dir = lerobot;
        o.episodes = episodes;
        o.spec = spec;
        o.split = split;
        o.camera = camera;
        o.max_episodes = max_episodes;
        nlohmann::json r;
        {
          py::gil_scoped_release release;
          r = generate_failure_dataset(o);
        }
        return json_to_py(r);
      },
      "out"_a, "rlds"_a = "", "hdf5"_a = std::vector<std::string>{}, "spec"_a = "", "split"_a = "train",
      "camera"_a = "", "max_episodes"_a = -1, "lerobot"_a = "", "episodes"_a = "",
      "fpc gen-data: the failure dataset from an RLDS directory, HDF5 files or a LeRobot dataset (lerobot=DIR, "
      "episodes=\"0-9,12\"); returns stats.json as a dict.");
  m.def(
      "eval",
      [](const std::string& out, const std::string& tasks, int trials, std::vector<std::string> configs,
         const std::string& policy, const std::string& supervisor, std::uint64_t seed, int jobs) {
        runtime::EvalOptions o;
        o.out = out;
        o.trials = trials;
        o.configs = std::move(configs);
        o.policy = policy == "models/policy" ? models_dir() + "/policy" : policy;
        o.supervisor = supervisor;
        o.supervisor_model = models_dir() + "/supervisor";
        o.seed = seed;
        o.jobs = jobs;
        o.sheets = 0;
        if (tasks == "all") {
          o.families = sim::all_task_families();
        } else {
          std::stringstream ss(tasks);
          for (std::string t; std::getline(ss, t, ',');) o.families.push_back(sim::parse_task_family(t));
        }
        o.controller.supervisor_camera =
            runtime::resolve_supervisor_camera("auto", supervisor, o.supervisor_model, false);
        nlohmann::json r;
        {
          py::gil_scoped_release release;
          r = runtime::run_eval(o);
        }
        return json_to_py(r);
      },
      "out"_a, "tasks"_a = "all", "trials"_a = 6, "configs"_a = std::vector<std::string>{"fpc", "no-supervisor"},
      "policy"_a = "models/policy", "supervisor"_a = "embedded", "seed"_a = 100000, "jobs"_a = 1,
      "fpc eval: the closed loop; returns results.json as a dict.");
}
