#include "serve/policy_server.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>

#include "policy/msgpack_numpy.h"
#include "runtime/eval.h"
#include "runtime/policy_loader.h"

namespace fpc::serve {

namespace {

using policy::NdArray;
using policy::Value;
using Clock = std::chrono::steady_clock;

// Local models are stateless between calls: connections share a few copies (one per server
// thread), each predict() borrowing one.
class PolicyPool {
 public:
  void add(std::unique_ptr<learn::PolicyBackend> p) {
    free_.push_back(p.get());
    all_.push_back(std::move(p));
  }
  learn::PolicyBackend& front() { return *all_.front(); }
  template <typename F>
  auto with(F f) {
    learn::PolicyBackend* p;
    {
      std::unique_lock<std::mutex> lock(m_);
      cv_.wait(lock, [&] { return !free_.empty(); });
      p = free_.back();
      free_.pop_back();
    }
    struct Return {
      PolicyPool* pool;
      learn::PolicyBackend* p;
      ~Return() {
        std::lock_guard<std::mutex> lock(pool->m_);
        pool->free_.push_back(p);
        pool->cv_.notify_one();
      }
    } back{this, p};
    return f(*p);
  }

 private:
  std::vector<std::unique_ptr<learn::PolicyBackend>> all_;
  std::vector<learn::PolicyBackend*> free_;
  std::mutex m_;
  std::condition_variable cv_;
};

class PooledPolicy final : public learn::PolicyBackend {
 public:
  explicit PooledPolicy(PolicyPool& pool) : pool_(pool), cameras_(pool.front().cameras()) {}
  std::vector<Action> predict(const learn::PolicyObservation& o, std::uint64_t seed) override {
    return pool_.with([&](learn::PolicyBackend& p) { return p.predict(o, seed); });
  }
  int horizon() const override { return pool_.front().horizon(); }
  std::vector<std::string> cameras() const override { return cameras_; }

 private:
  PolicyPool& pool_;
  std::vector<std::string> cameras_;
};

// One embedded supervisor model shared by all connections, one answer at a time.
class SerializedSupervisor final : public runtime::Supervisor {
 public:
  explicit SerializedSupervisor(std::unique_ptr<runtime::Supervisor> s) : s_(std::move(s)) {}
  runtime::SupervisorReply ask(const runtime::SupervisorQuery& q) override {
    std::lock_guard<std::mutex> lock(m_);
    return s_->ask(q);
  }

 private:
  std::unique_ptr<runtime::Supervisor> s_;
  std::mutex m_;
};

struct Shared {
  PolicyServeOptions o;
  policy::PolicySpec spec;
  bool remote = false;
  PolicyPool pool;
  std::unique_ptr<runtime::Supervisor> supervisor;
  std::vector<std::string> cameras;  // what each observation must hold (the controller's order)
  std::atomic<std::uint64_t> episodes{0};
  Value metadata;
  std::mutex log_m;  // --log: one episode's line at a time, flushed as it is written
  std::ofstream log;
};

// Mean and count of a set of per-step figures.
struct Mean {
  double sum = 0;
  int n = 0;
  void add(double x) {
    sum += x;
    ++n;
  }
  nlohmann::json json() const { return n ? nlohmann::json(std::round(1e3 * sum / n) / 1e3) : nlohmann::json(); }
};

// One harness observation under the spec.
struct Request {
  runtime::Observation obs;
  std::string prompt;
  std::optional<std::uint64_t> seed, noise_seed;
  std::optional<double> gripper_command;
  std::optional<std::array<double, 3>> commanded;
  std::optional<runtime::Workspace> workspace;
  bool reset = false;
};

// Numbers from a numpy array, a number, or a list of them nested to any shape (a plain Python
// [[lo x3], [hi x3]] as much as np.array of it), flattened in row-major order.
void append_numbers(const Value& v, const std::string& what, std::vector<double>& out, int depth) {
  if (v.kind == Value::Kind::kNdArray) {
    const std::vector<double> a = v.array.to_doubles(what);
    out.insert(out.end(), a.begin(), a.end());
  } else if (v.kind == Value::Kind::kArray && depth < 4) {
    for (const Value& x : v.items) append_numbers(x, what, out, depth + 1);
  } else if (v.is_number()) {
    out.push_back(v.as_double());
  } else {
    throw std::invalid_argument(what + ": expected numbers, found " + v.kind_name());
  }
}

std::vector<double> numbers(const Value& v, const std::string& what) {
  std::vector<double> out;
  append_numbers(v, what, out, 0);
  return out;
}

std::string brief_numbers(const std::vector<double>& v) {
  std::string out;
  for (double d : v) out += (out.empty() ? "" : ", ") + std::to_string(d);
  return "[" + out + "]";
}

Request decode_request(const Shared& s, const Value& v) {
  if (v.kind != Value::Kind::kMap) throw std::invalid_argument("observation: expected a map, got " + v.kind_name());
  const policy::PolicySpec& spec = s.spec;
  Request r;
  for (const std::string& camera : s.cameras) {
    const policy::ImageSpec* im = nullptr;
    for (const auto& i : spec.images)
      if (i.camera == camera) im = &i;
    if (!im) throw std::logic_error("spec has no image for camera " + camera);  // checked at start
    const Value* x = v.find(im->key);
    if (!x)
      throw std::invalid_argument("observation: no '" + im->key + "' (spec '" + spec.name + "': camera " + camera +
                                  ")");
    if (x->kind != Value::Kind::kNdArray)
      throw std::invalid_argument("observation '" + im->key + "': " + x->kind_name() +
                                  ", expected a uint8 [H, W, 3] array");
    const NdArray& a = x->array;
    // The decoder checked that the shape's product fits and matches the bytes (msgpack_numpy.cc);
    // a side must also fit the int a Frame holds.
    constexpr std::int64_t kMaxSide = 1 << 15;
    if (a.dtype != "|u1" || a.shape.size() != 3 || a.shape[2] != 3 || a.shape[0] < 1 || a.shape[1] < 1 ||
        a.shape[0] > kMaxSide || a.shape[1] > kMaxSide) {
      throw std::invalid_argument("observation '" + im->key + "': dtype " + a.dtype + " shape " +
                                  policy::shape_text(a.shape) + ", expected uint8 [H, W, 3], H and W in [1, " +
                                  std::to_string(kMaxSide) + "] (openpi_client.image_tools.convert_to_uint8)");
    }
    runtime::Frame f;
    f.height = static_cast<int>(a.shape[0]);
    f.width = static_cast<int>(a.shape[1]);
    f.rgb.assign(a.data.begin(), a.data.end());
    r.obs.images.push_back(std::move(f));
  }
  std::array<double, 7> state{};
  if (!spec.state.key.empty()) {
    const Value* x = v.find(spec.state.key);
    if (!x)
      throw std::invalid_argument("observation: no '" + spec.state.key + "' (the state, spec '" + spec.name + "')");
    state = policy::decode_state(spec.state, numbers(*x, "observation '" + spec.state.key + "'"),
                                 "observation '" + spec.state.key + "'");
    for (double d : state)
      if (!std::isfinite(d)) throw std::invalid_argument("observation '" + spec.state.key + "': not finite");
  }
  for (const auto& es : spec.extra_states) {
    const Value* x = v.find(es.key);
    if (!x) throw std::invalid_argument("observation: no '" + es.key + "'");
    const auto part =
        policy::decode_state(es, numbers(*x, "observation '" + es.key + "'"), "observation '" + es.key + "'");
    for (std::size_t i = 0; i < es.layout.size(); ++i) {
      const std::string& f = es.layout[i];
      if (f == "gripper" || f == "gripper_open" || f == "finger" || f == "-finger") state[6] = part[6];
    }
  }
  r.obs.state = state;
  r.obs.pose = {state[0], state[1], state[2], state[5]};
  const Value* p = v.find(spec.prompt_key);
  if (!p || p->kind != Value::Kind::kString)
    throw std::invalid_argument("observation: no text '" + spec.prompt_key + "' (the instruction)");
  r.prompt = p->s;
  auto number = [](const Value& x, const std::string& key) {
    if (!x.is_number() && x.kind != Value::Kind::kBool)
      throw std::invalid_argument("observation '" + key + "': expected a number, got " + x.kind_name());
    const double d = x.as_double();
    if (!std::isfinite(d)) throw std::invalid_argument("observation '" + key + "': not finite");
    return d;
  };
  auto integer = [&](const Value& x, const std::string& key) {
    if (x.kind == Value::Kind::kInt && x.i >= 0) return static_cast<std::uint64_t>(x.i);
    const double d = number(x, key);
    if (d < 0 || d >= 18446744073709551616.0 || d != std::floor(d))
      throw std::invalid_argument("observation '" + key + "': expected a whole number >= 0");
    return static_cast<std::uint64_t>(d);
  };
  if (const Value* x = v.find("fpc/seed")) r.seed = integer(*x, "fpc/seed");
  if (const Value* x = v.find("fpc/noise_seed")) r.noise_seed = integer(*x, "fpc/noise_seed");
  if (const Value* x = v.find("fpc/gripper_command")) r.gripper_command = number(*x, "fpc/gripper_command");
  if (const Value* x = v.find("fpc/reset")) r.reset = number(*x, "fpc/reset") != 0;
  if (const Value* x = v.find("fpc/commanded_position")) {
    const auto c = numbers(*x, "observation 'fpc/commanded_position'");
    if (c.size() != 3) throw std::invalid_argument("observation 'fpc/commanded_position': expected 3 values");
    r.commanded = std::array<double, 3>{c[0], c[1], c[2]};
    if (!runtime::finite_position(*r.commanded))
      throw std::invalid_argument("observation 'fpc/commanded_position': not finite (" + brief_numbers(c) + ")");
  }
  if (const Value* x = v.find("fpc/workspace")) {
    const auto w = numbers(*x, "observation 'fpc/workspace'");
    if (w.size() != 6) throw std::invalid_argument("observation 'fpc/workspace': expected [[lo x3], [hi x3]]");
    runtime::Workspace ws;
    ws.lo = {w[0], w[1], w[2]};
    ws.hi = {w[3], w[4], w[5]};
    if (!runtime::valid_workspace(ws))
      throw std::invalid_argument("observation 'fpc/workspace': " + brief_numbers(w) +
                                  " is not a box (NaN, or a lower bound above its upper bound)");
    r.workspace = ws;
  }
  return r;
}

Value actions_value(const policy::PolicySpec& spec, const std::vector<Action>& rows,
                    const std::array<double, 7>& state) {
  std::vector<double> flat;
  for (const Action& a : rows) {
    const auto row = policy::encode_action(spec.action, a, state);
    flat.insert(flat.end(), row.begin(), row.end());
  }
  return Value::ndarray(NdArray::from_doubles(
      flat, {static_cast<std::int64_t>(rows.size()), static_cast<std::int64_t>(spec.action.dim)}, spec.action.dtype));
}

class FpcSession final : public policy::WsSession {
 public:
  explicit FpcSession(Shared& s) : s_(s) {
    if (s_.remote) {
      own_ = runtime::load_policy(s_.o.policy, s_.o.threads, s_.o.remote);
      policy_ = own_.get();
    } else {
      pooled_ = std::make_unique<PooledPolicy>(s_.pool);
      policy_ = pooled_.get();
    }
    if (!s_.o.chunk)
      controller_ = std::make_unique<runtime::Controller>(*policy_, s_.supervisor.get(), s_.o.controller);
  }

  std::string metadata() override { return policy::pack(s_.metadata); }

  std::string on_message(const std::string& bytes) override {
    const auto t0 = Clock::now();
    Request r = decode_request(s_, policy::unpack(bytes, "observation"));
    Value out = Value::object();
    bool stepped = false;  // the controller stepped (not after a fail-safe stop)
    if (s_.o.chunk) {
      learn::PolicyObservation po;
      const auto& im = r.obs.images;
      for (std::size_t i = 0; i < im.size(); ++i) {
        if (im[i].width != im[0].width || im[i].height != im[0].height)
          throw std::invalid_argument("observation: the policy's cameras must share one image size");
        po.images.push_back(im[i].rgb.data());
      }
      po.width = im.empty() ? 0 : im[0].width;
      po.height = im.empty() ? 0 : im[0].height;
      po.pose = r.obs.pose;
      po.state = r.obs.state;
      po.gripper = r.gripper_command.value_or(r.obs.state[6] > 0.5 ? 1.0 : 0.0);
      po.instruction = r.prompt;
      const std::vector<Action> chunk = policy_->predict(po, r.noise_seed.value_or(s_.o.seed * 1000003ull + calls_++));
      out.set("actions", actions_value(s_.spec, chunk, r.obs.state));
    } else {
      const std::array<double, 3> position{r.obs.state[0], r.obs.state[1], r.obs.state[2]};
      const bool jumped = started_ && std::hypot(position[0] - last_[0], position[1] - last_[1],
                                                 position[2] - last_[2]) > s_.o.episode_jump;
      if (!started_ || r.reset || r.prompt != prompt_ || jumped) {
        if (started_) write_log(r.reset ? "fpc/reset" : r.prompt != prompt_ ? "new prompt" : "state jump");
        episode_ = s_.episodes++;
        seed_ = r.seed.value_or(s_.o.seed + episode_);
        controller_->reset(r.prompt, seed_);
        prompt_ = r.prompt;
        started_ = true;
        stopped_ = false;
        server_ms_.clear();
      }
      last_ = position;
      runtime::StepContext ctx;
      ctx.commanded = r.commanded.value_or(position);
      if (r.workspace) ctx.workspace = *r.workspace;
      Action a;
      a.gripper() = controller_->gripper();
      runtime::StepResult step;
      if (!stopped_) {
        step = controller_->step(r.obs, ctx);
        stepped = true;
        a = step.action;
        stopped_ = step.stop;
      }
      out.set("actions", actions_value(s_.spec, {a}, r.obs.state));
      Value info = Value::object();
      info.set("step", Value::integer(controller_->steps() - 1));
      info.set("keyframe", Value::boolean(step.timing.keyframe));
      info.set("stop", Value::boolean(stopped_));
      info.set("policy_failed", Value::boolean(step.timing.policy_failed));
      const auto& calls = controller_->log().calls;
      if (step.timing.asked && !calls.empty() && calls.back().step == controller_->steps() - 1) {
        info.set("supervisor_trigger", Value::string(calls.back().trigger));
        info.set("supervisor_kind", Value::string(runtime::to_string(calls.back().kind)));
        info.set("supervisor_text", Value::string(calls.back().text));
      }
      info.set("policy_ms", Value::number(1000 * step.timing.policy_s));
      info.set("supervisor_ms", Value::number(1000 * step.timing.supervisor_s));
      out.set("fpc", info);
    }
    Value timing = Value::object();
    const double infer_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    timing.set("infer_ms", Value::number(infer_ms));
    out.set("server_timing", timing);
    if (stepped) server_ms_.push_back(infer_ms);
    return policy::pack(out);
  }

  ~FpcSession() override {
    try {
      if (started_) write_log("connection closed");
    } catch (const std::exception&) {  // a destructor does not throw; the line is lost, the server goes on
    }
  }

 private:
  Shared& s_;
  std::unique_ptr<learn::PolicyBackend> own_;
  std::unique_ptr<PooledPolicy> pooled_;
  learn::PolicyBackend* policy_ = nullptr;
  std::unique_ptr<runtime::Controller> controller_;
  bool started_ = false, stopped_ = false;
  std::string prompt_;
  std::array<double, 3> last_{};
  std::uint64_t calls_ = 0;
  std::uint64_t episode_ = 0, seed_ = 0;
  std::vector<double> server_ms_;  // each controller step's whole time in the server (decode to encode)

  // --log: the episode that just ended, as one JSON line. `end` says what ended it (the harness
  // sends no episode boundary: a reset, a new prompt, the state's jump, or the connection's close).
  void write_log(const char* end) {
    if (!s_.log.is_open()) return;
    const runtime::EpisodeLog& l = controller_->log();
    nlohmann::json calls = nlohmann::json::array();
    for (const auto& c : l.calls) calls.push_back(runtime::call_json(c));
    // Per step, keyframes apart from the others: the policy, the supervisor, fpc's own part
    // (fusion, trigger, correction, safety) and the server's whole time for the call.
    Mean policy[2], supervisor[2], fpc[2], server[2];
    for (std::size_t t = 0; t < l.timing.size(); ++t) {
      const auto& st = l.timing[t];
      const int k = st.keyframe || st.asked ? 1 : 0;
      policy[k].add(1000 * st.policy_s);
      supervisor[k].add(1000 * st.supervisor_s);
      fpc[k].add(1000 * st.runtime_s);
      if (t < server_ms_.size()) server[k].add(server_ms_[t]);
    }
    auto ms = [&](int k) {
      return nlohmann::json{{"steps", policy[k].n},
                            {"policy", policy[k].json()},
                            {"supervisor", supervisor[k].json()},
                            {"fpc", fpc[k].json()},
                            {"server", server[k].json()}};
    };
    const nlohmann::json line = {{"episode", episode_},
                                 {"seed", seed_},
                                 {"prompt", prompt_},
                                 {"end", end},
                                 {"steps", l.steps},
                                 {"keyframes", l.keyframes},
                                 {"corrections", l.corrections},
                                 {"regrasps", l.regrasps},
                                 {"commits", l.commits},
                                 {"supervisor_failures", l.supervisor_failures},
                                 {"policy_failures", l.policy_failures},
                                 {"stopped", l.stopped},
                                 {"calls", calls},
                                 {"calls_by_trigger", runtime::trigger_counts_json(l)},
                                 {"ms", {{"other", ms(0)}, {"keyframe", ms(1)}}}};
    std::lock_guard<std::mutex> lock(s_.log_m);
    // A prompt is the client's text: bytes that are not UTF-8 are replaced, not thrown on.
    s_.log << line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) << '\n' << std::flush;
  }
};

std::atomic<policy::WsServer*> g_server{nullptr};

}  // namespace

void serve_policy(const PolicyServeOptions& o, const std::function<void(int)>& on_ready) {
  auto shared = std::make_unique<Shared>();
  Shared& s = *shared;
  s.o = o;
  if (!o.chunk) o.controller.validate();  // the loop's settings refused at start, not at each connection
  s.spec = policy::load_policy_spec(o.spec);
  // fpc serve always speaks openpi's protocol; of another protocol's spec it takes the keys and
  // the conventions (a SIMPLER loop sending CogACT's "images" and "task_description").
  s.remote = policy::is_remote_policy(o.policy);
  const int copies = std::max(1, o.server.threads);
  std::vector<std::string> policy_cameras;
  if (s.remote) {
    policy_cameras = runtime::load_policy(o.policy, o.threads, o.remote)->cameras();  // reachable, and its cameras
  } else {
    for (int i = 0; i < copies; ++i) s.pool.add(runtime::load_policy(o.policy, o.threads, o.remote));
    policy_cameras = s.pool.front().cameras();
  }
  const bool supervised = !o.chunk && o.supervisor != "none";
  if (supervised) {
    if (o.supervisor == "embedded") {
      s.supervisor =
          std::make_unique<SerializedSupervisor>(runtime::make_embedded_supervisor(o.supervisor_model, o.threads));
    } else if (o.supervisor == "openai") {
      s.supervisor = runtime::make_openai_supervisor(o.openai);
    } else {
      throw std::invalid_argument("serve: --supervisor '" + o.supervisor +
                                  "': expected embedded, openai or none (the oracle needs fpc's simulator)");
    }
  }
  s.cameras = policy_cameras;
  const std::vector<std::string> views =
      supervised ? runtime::split_views(o.controller.supervisor_camera) : std::vector<std::string>{};
  for (const std::string& v : views)  // the supervisor's camera, or each of its views side by side
    if (std::find(s.cameras.begin(), s.cameras.end(), v) == s.cameras.end()) s.cameras.push_back(v);
  for (const std::string& c : s.cameras) {
    bool found = false;
    for (const auto& i : s.spec.images) found = found || i.camera == c;
    const bool policy_camera = std::find(policy_cameras.begin(), policy_cameras.end(), c) != policy_cameras.end();
    if (!found)
      throw std::invalid_argument("serve: the " + std::string(policy_camera ? "policy" : "supervisor") +
                                  " sees camera " + c + ", which spec '" + s.spec.name +
                                  "' maps to no observation key");
  }
  nlohmann::json meta = {
      {"server", "fpc serve"},
      {"mode", o.chunk ? "chunk" : "fpc"},
      {"actions_per_call", o.chunk ? "the policy's chunk [H, D]" : "1: fused, supervised, corrected, safety-limited"},
      {"policy", o.policy},
      {"supervisor", supervised ? o.supervisor : "none"},
      {"fusion", o.chunk ? "none" : std::string(to_string(o.controller.fusion.method))},
      {"fusion_history", o.controller.fusion.history},
      {"triggers", o.chunk || !supervised ? std::vector<std::string>{} : o.controller.trigger.names},
      {"cameras", s.cameras},
      {"policy_spec", s.spec.to_json()},
      {"episodes", "one per connection; a new one on fpc/reset, a new prompt, or the state moving more than " +
                       std::to_string(o.episode_jump) + " m between calls"},
  };
  s.metadata = policy::from_json(meta);
  if (!o.log.empty()) {
    if (o.chunk) throw std::invalid_argument("serve: --log records FPC's episodes; --chunk has none");
    s.log.open(o.log, std::ios::app);
    if (!s.log) throw std::runtime_error("serve: --log " + o.log + ": cannot open for appending");
  }
  policy::WsServer server(o.server,
                          [&s]() -> std::unique_ptr<policy::WsSession> { return std::make_unique<FpcSession>(s); });
  g_server = &server;
  if (on_ready) on_ready(server.port());
  server.run();
  g_server = nullptr;
}

void stop_policy_server() {
  if (policy::WsServer* s = g_server.load()) s->stop();
}

}  // namespace fpc::serve
