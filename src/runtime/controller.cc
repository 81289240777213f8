#include "runtime/controller.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <memory>
#include <optional>
#include <stdexcept>

#include "core/side_by_side.h"
#include "core/strings.h"
#include "data/failure_dataset.h"
#include "fusion/fusion_stream.h"
#include "policy/policy_spec.h"
#include "supervisor/answer.h"

namespace fpc::runtime {

CorrectionMode parse_correction_mode(const std::string& name) {
  if (name == "paper") return CorrectionMode::kPaper;
  if (name == "hold") return CorrectionMode::kHold;
  if (name == "still") return CorrectionMode::kStill;
  throw std::invalid_argument("correction mode '" + name + "': expected paper, hold or still");
}

FailurePolicy parse_failure_policy(const std::string& name) {
  if (name == "fail-open") return FailurePolicy::kFailOpen;
  if (name == "fail-safe") return FailurePolicy::kFailSafe;
  throw std::invalid_argument("supervisor failure policy '" + name + "': expected fail-open or fail-safe");
}

std::string to_string(CorrectionMode mode) {
  switch (mode) {
    case CorrectionMode::kPaper:
      return "paper";
    case CorrectionMode::kHold:
      return "hold";
    case CorrectionMode::kStill:
      break;
  }
  return "still";
}
std::string to_string(FailurePolicy policy) { return policy == FailurePolicy::kFailOpen ? "fail-open" : "fail-safe"; }

std::string to_string(AnswerKind kind) {
  switch (kind) {
    case AnswerKind::kYes:
      return "yes";
    case AnswerKind::kNoCorrection:
      return "no_correction";
    case AnswerKind::kNoBare:
      return "no_bare";
    case AnswerKind::kMalformed:
      return "malformed";
    case AnswerKind::kFailed:
      return "failed";
  }
  return "?";
}

void ControllerConfig::validate() const {
  fusion.validate();
  language.validate();
  steps.validate();
  safety.validate();
  trigger.validate();
  if (replan < 1) throw std::invalid_argument("controller: replan must be >= 1");
  if (max_retries < 0) throw std::invalid_argument("controller: max_retries must be >= 0");
  if (!(std::isfinite(step_growth) && step_growth >= 1))
    throw std::invalid_argument("controller: step_growth must be >= 1");
  if (lookahead < 0) throw std::invalid_argument("controller: lookahead must be >= 0");
  if (settle_steps < 0) throw std::invalid_argument("controller: settle_steps must be >= 0");
  if (!(std::isfinite(lift) && lift >= 0)) throw std::invalid_argument("controller: lift must be >= 0");
  if (correction_steps < 1) throw std::invalid_argument("controller: correction_steps must be >= 1");
  if ((lift > 0 || correction_steps > 1) && mode == CorrectionMode::kPaper)
    throw std::invalid_argument(
        "controller: lift and correction_steps need correction mode hold or still (paper mode does not hold)");
  if (regrasp_open_steps < 1)
    throw std::invalid_argument("controller: regrasp_open_steps (--regrasp-open-steps) must be >= 1");
  if (regrasp_lift_steps < 0)
    throw std::invalid_argument("controller: regrasp_lift_steps (--regrasp-lift-steps) must be >= 0");
  if (!(std::isfinite(regrasp_lift) && regrasp_lift >= 0))
    throw std::invalid_argument("controller: regrasp_lift (--regrasp-lift) must be a finite number >= 0");
  if (max_regrasps < 0) throw std::invalid_argument("controller: max_regrasps (--max-regrasps) must be >= 0");
  for (const auto& [on, name] : {std::pair{regrasp, "regrasp (--regrasp)"}, std::pair{commit, "commit (--commit)"}})
    if (on && mode == CorrectionMode::kPaper)
      throw std::invalid_argument(std::string("controller: ") + name +
                                  " needs correction mode hold or still (paper mode does not hold)");
  if (regrasp && !trigger.uses("after-grasp"))
    throw std::invalid_argument(
        "controller: regrasp (--regrasp) answers the after-grasp trigger's No: add after-grasp to the triggers "
        "(--triggers gripper,after-grasp)");
}

namespace {

using Clock = std::chrono::steady_clock;
double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

// No motion, the gripper at g.
Action no_motion(double g) {
  Action a;
  a.gripper() = g;
  return a;
}

double binarize(double g) { return g > 0.5 ? 1.0 : 0.0; }

int camera_index(std::vector<std::string>& cameras, const std::string& name) {
  auto it = std::find(cameras.begin(), cameras.end(), name);
  if (it != cameras.end()) return static_cast<int>(it - cameras.begin());
  cameras.push_back(name);
  return static_cast<int>(cameras.size()) - 1;
}

}  // namespace

std::vector<std::string> split_views(const std::string& camera) {
  std::vector<std::string> views = split(canonical_camera(camera), '+');
  for (const std::string& v : views)
    if (v.empty()) throw std::invalid_argument("supervisor camera '" + camera + "': an empty view");
  return views;
}

void compose_views(const Observation& obs, const std::vector<int>& views, Frame& out) {
  std::vector<const Frame*> frames;
  for (int v : views) frames.push_back(&obs.images.at(static_cast<std::size_t>(v)));
  side_by_side(frames, out);
}

namespace {

struct Classified {
  AnswerKind kind = AnswerKind::kFailed;
  Answer answer;
};

Classified classify(const SupervisorReply& reply, const LanguageConfig& language) {
  Classified c;
  if (!reply.ok) return c;
  const ParseResult p = parse_answer(reply.text, language);
  if (!p.ok) {
    c.kind = AnswerKind::kMalformed;
    return c;
  }
  c.answer = p.answer;
  c.kind = p.answer.approve            ? AnswerKind::kYes
           : p.answer.has_correction() ? AnswerKind::kNoCorrection
                                       : AnswerKind::kNoBare;
  return c;
}

}  // namespace

// A supervisor query running ahead of its keyframe (lookahead).
struct Controller::PendingQuery {
  std::future<SupervisorReply> reply;
  GripperEvent event = GripperEvent::kClose;
  int step = 0;
};

Controller::Controller(learn::PolicyBackend& policy, Supervisor* supervisor, const ControllerConfig& c)
    : policy_(policy), supervisor_(supervisor), config_(c), safety_(c.safety) {
  config_.validate();
  triggers_ = make_triggers(config_.trigger);
  policy_cameras_ = policy_.cameras();
  cameras_ = policy_cameras_;
  if (supervisor_) {
    for (const std::string& view : split_views(c.supervisor_camera))
      supervisor_views_.push_back(camera_index(cameras_, view));
    supervisor_index_ = supervisor_views_.front();
  }
  image0_index_ = (c.record || c.keep_frames > 0) ? camera_index(cameras_, "image_0") : -1;
  if (c.record) camera_index(cameras_, "image_1");
  reset("", c.seed);
}

Controller::~Controller() { finish_pending(); }

double Controller::gripper() const { return safety_.gripper(); }

const Frame& Controller::supervisor_frame(const Observation& obs) {
  if (supervisor_views_.size() == 1) return obs.images[static_cast<std::size_t>(supervisor_index_)];
  compose_views(obs, supervisor_views_, composite_);
  return composite_;
}

SupervisorQuery Controller::query(const Observation& obs, GripperEvent event, std::string_view trigger) {
  SupervisorQuery q;
  q.image = &supervisor_frame(obs);
  q.instruction = instruction_;
  q.event = event;
  q.trigger = trigger;
  q.prompt = build_prompt(instruction_, event, config_.language, config_.prompt);
  return q;
}

Action Controller::grown_correction(const Answer& answer) {
  if (retries_ == 0) streak_ = {}, last_sign_ = {};  // the first No at this gripper change
  AxisDelta d = correction_delta(answer, config_.steps);
  for (int i = 0; i < 4; ++i) {
    const AxisClause& clause = answer.axes[static_cast<std::size_t>(i)];
    const bool small = clause.present() && clause.magnitude == Magnitude::kSmall;
    const std::size_t k = static_cast<std::size_t>(i);
    streak_[k] = small && clause.sign == last_sign_[k] ? streak_[k] + 1 : 0;
    last_sign_[k] = small ? clause.sign : 0;
    if (small && streak_[k] > 0 && config_.step_growth > 1)
      d[k] = clause.sign *
             std::min(config_.steps.large_step, config_.steps.small_step * std::pow(config_.step_growth, streak_[k]));
  }
  return delta_action(d);
}

void Controller::finish_pending() {
  if (pending_) pending_->reply.wait();  // a query in flight is bounded by the backend's timeout
  pending_.reset();
}

EpisodeLog Controller::fresh_log() const {
  EpisodeLog log;
  log.cameras = cameras_;
  for (const auto& trigger : triggers_) log.by_trigger[std::string(trigger->name())];
  return log;
}

void Controller::reset(const std::string& instruction, std::uint64_t seed) {
  finish_pending();
  instruction_ = instruction;
  config_.seed = seed;
  t_ = 0;
  retries_ = 0;
  settle_left_ = 0;
  path_.clear();
  commit_.reset();
  fresh_policy_ = false;
  regrasp_close_due_ = false;
  fusion_.reset();
  for (auto& trigger : triggers_) trigger->reset();
  executed_ = Action{};
  safety_ = SafetyLayer(config_.safety);
  chunk_.clear();
  all_frames_.clear();
  log_ = fresh_log();
}

void Controller::advance_chunk() {
  if (chunk_.size() > 1) {
    std::rotate(chunk_.begin(), chunk_.begin() + 1, chunk_.end());
    chunk_.back() = chunk_[chunk_.size() - 2];
  }
}

bool Controller::policy_chunk(const Observation& obs, StepTiming& timing) {
  const ControllerConfig& c = config_;
  if (!chunk_.empty() && t_ % c.replan != 0) {
    advance_chunk();
    return true;
  }
  learn::PolicyObservation po;
  for (std::size_t i = 0; i < policy_cameras_.size(); ++i) po.images.push_back(obs.images[i].rgb.data());
  if (!obs.images.empty()) {
    po.width = obs.images[0].width;
    po.height = obs.images[0].height;
  }
  po.pose = obs.pose;
  po.state = obs.state;
  po.gripper = safety_.gripper();
  po.instruction = instruction_;
  try {
    std::vector<Action> next = policy_.predict(po, c.seed * 1000003ull + static_cast<std::uint64_t>(t_));
    if (next.empty()) throw std::runtime_error("policy returned an empty chunk");
    // Every backend's answer is bounded before the fusion's chunk history (H chunks of H rows)
    // takes it: a remote one by its spec's action.max_rows, any other one here.
    if (next.size() > static_cast<std::size_t>(policy::kMaxChunkRows))
      throw std::runtime_error("policy returned a chunk of " + std::to_string(next.size()) + " rows (at most " +
                               std::to_string(policy::kMaxChunkRows) + ")");
    chunk_ = std::move(next);
  } catch (const learn::PolicyUnavailable& e) {
    ++log_.policy_failures;
    log_.policy_error = e.what();
    timing.policy_failed = true;
    advance_chunk();  // fail-open: the rows left of the last chunk (none: hold below)
    return c.on_policy_failure != FailurePolicy::kFailSafe;
  }
  return true;
}

Action Controller::fuse(bool have_chunk) {
  Action proposed;
  proposed.gripper() = safety_.gripper();
  if (have_chunk) {
    if (!fusion_) fusion_.emplace(config_.fusion, static_cast<int>(chunk_.size()));
    if (static_cast<int>(chunk_.size()) != fusion_->history().horizon())
      throw std::runtime_error("policy changed its chunk length mid-episode (" +
                               std::to_string(fusion_->history().horizon()) + " rows, then " +
                               std::to_string(chunk_.size()) + ")");
    proposed = fusion_->step(chunk_);
  }
  if (std::isfinite(proposed.gripper())) proposed.gripper() = binarize(proposed.gripper());
  return proposed;
}

Action Controller::next_path_step(double g_exec) {
  const PathStep s = path_.front();
  path_.pop_front();
  return no_motion(s.gripper.value_or(g_exec)) + s.delta;
}

bool Controller::settle(double g_exec, Action& proposed) {
  if (!path_.empty()) {
    proposed = next_path_step(g_exec);
    return true;
  }
  if (settle_left_ > 0) {
    --settle_left_;
    proposed = no_motion(g_exec);
    return true;
  }
  if (!commit_) return false;
  proposed = commit_change();
  return true;
}

Action Controller::commit_change() {
  const Action a = no_motion(*commit_);  // in place: where the correction took the hand
  commit_.reset();
  retries_ = 0;  // the change is done
  ++log_.commits;
  return a;
}

bool Controller::regrasp_due(const Question& question) const {
  return config_.regrasp && triggers_[question.trigger]->name() == "after-grasp" &&
         log_.regrasps < config_.max_regrasps;
}

Action Controller::start_regrasp(const Answer* correction, double g_exec) {
  const ControllerConfig& c = config_;
  const PathStep open{Action{}, 0.0};
  PathStep lift{Action{}, 0.0};
  lift.delta[kDz] = c.regrasp_lift;
  path_.clear();
  path_.insert(path_.end(), static_cast<std::size_t>(c.regrasp_open_steps), open);
  path_.insert(path_.end(), static_cast<std::size_t>(c.regrasp_lift_steps), lift);
  if (correction) {
    PathStep across{grown_correction(*correction), 0.0};
    across.delta[kDz] = 0;  // the lift backed off: across in x, y and yaw
    path_.insert(path_.end(), static_cast<std::size_t>(c.correction_steps), across);
  }
  settle_left_ = c.settle_steps;
  commit_.reset();
  fresh_policy_ = true;
  regrasp_close_due_ = true;
  ++log_.regrasps;
  return next_path_step(g_exec);  // this step opens
}

void Controller::resume_policy() {
  if (!fresh_policy_ || !path_.empty() || settle_left_ > 0) return;
  fresh_policy_ = false;
  finish_pending();
  chunk_.clear();   // the policy is asked at this step, whatever `replan`
  fusion_.reset();  // a fresh chunk history: the chunks that proposed the failed close are gone
}

void Controller::lookahead(const Observation& obs, bool have_chunk, bool keyframe, bool settling, double g_exec) {
  const ControllerConfig& c = config_;
  if (supervisor_ && have_chunk && c.lookahead > 0 && !keyframe && !settling && !pending_) {
    const int reach = std::min<int>(c.lookahead, static_cast<int>(chunk_.size()) - 1);
    for (int k = 1; k <= reach; ++k) {
      const double g = chunk_[static_cast<std::size_t>(k)].gripper();
      if (!std::isfinite(g) || binarize(g) == g_exec) continue;
      const GripperEvent event = binarize(g) > g_exec ? GripperEvent::kClose : GripperEvent::kOpen;
      SupervisorQuery q = query(obs, event);
      auto image = std::make_shared<Frame>(*q.image);  // the query outlives this step's observation
      pending_ = std::make_unique<PendingQuery>();
      pending_->event = event;
      pending_->step = t_;
      Supervisor* supervisor = supervisor_;
      pending_->reply = std::async(std::launch::async, [supervisor, q, image]() mutable {
        q.image = image.get();
        return supervisor->ask(q);
      });
      break;
    }
  } else if (pending_ && !keyframe && t_ - pending_->step > c.lookahead + 2) {
    finish_pending();  // the policy changed its mind
  }
}

double Controller::ask_supervisor(const Question& question, const Observation& obs, double g_exec, Action& proposed,
                                  bool& stop) {
  const ControllerConfig& c = config_;
  const GripperEvent event = question.event;
  TriggerCounts& counts = log_.by_trigger[std::string(triggers_[question.trigger]->name())];
  SupervisorCall call;
  call.step = t_;
  call.trigger = std::string(triggers_[question.trigger]->name());
  call.event = event;
  Classified answer;
  auto w0 = Clock::now();
  if (pending_ && pending_->event == event) {
    const SupervisorReply reply = pending_->reply.get();
    pending_.reset();
    answer = classify(reply, c.language);
    if (answer.kind == AnswerKind::kYes) {  // an early No is asked again on the current image
      call.early = true;
      call.text = reply.text;
      ++log_.early_used;
    }
  } else {
    finish_pending();
  }
  if (!call.early) {
    const SupervisorReply reply = supervisor_->ask(query(obs, event, call.trigger));
    answer = classify(reply, c.language);
    call.text = reply.ok ? reply.text : reply.error;
  }
  const double wait = seconds(w0, Clock::now());
  call.wait_s = wait;
  call.kind = answer.kind;
  ++counts.calls;
  switch (answer.kind) {
    case AnswerKind::kYes:
      retries_ = 0;
      break;
    case AnswerKind::kNoCorrection:
    case AnswerKind::kNoBare:
      answer_no(question, answer.kind, answer.answer, g_exec, proposed, counts);
      break;
    case AnswerKind::kMalformed:
    case AnswerKind::kFailed:
      ++log_.supervisor_failures;
      if (c.on_failure == FailurePolicy::kFailSafe) stop = true;  // held by the caller
      break;
  }
  log_.calls.push_back(std::move(call));
  return wait;
}

void Controller::answer_no(const Question& question, AnswerKind kind, const Answer& answer, double g_exec,
                           Action& proposed, TriggerCounts& counts) {
  const ControllerConfig& c = config_;
  ++counts.nos;
  const bool corrected = c.correction && kind == AnswerKind::kNoCorrection;
  auto count_correction = [&] {
    ++log_.corrections;
    ++counts.corrections;
  };
  if (regrasp_due(question)) {
    proposed = start_regrasp(corrected ? &answer : nullptr, g_exec);
    if (corrected) count_correction();
    return;
  }
  // A gripper change is held (hold / still) up to max_retries Nos in a row; the other
  // triggers' questions hold no change, so their Nos move the hand as a held No does.
  const bool held = c.mode != CorrectionMode::kPaper && (!question.keyframe || retries_ < c.max_retries);
  if (held && c.mode == CorrectionMode::kStill) proposed = no_motion(g_exec);  // the policy's motion waits
  // Up and down around a move with the fingers open about an object (at a close, or asked
  // whether to close), never while holding one.
  const bool lifted = c.lift > 0 && question.event == GripperEvent::kClose && g_exec < 0.5;
  if (corrected && held && (lifted || c.correction_steps > 1)) {
    // (up,) across, (down,): this step is the path's first
    const auto n = static_cast<std::size_t>(c.correction_steps);
    PathStep up, down;
    up.delta[kDz] = c.lift;
    down.delta[kDz] = -c.lift;
    path_.clear();
    if (lifted) path_.insert(path_.end(), n, up);
    path_.insert(path_.end(), n, PathStep{grown_correction(answer), std::nullopt});
    if (lifted) path_.insert(path_.end(), n, down);
    proposed = next_path_step(g_exec);
    count_correction();
  } else if (corrected) {
    proposed = proposed + grown_correction(answer);
    count_correction();
  }
  if (held) {
    proposed.gripper() = g_exec;
    if (question.keyframe) ++retries_;
    if (corrected) settle_left_ = c.settle_steps;
    // commit: the change itself once the correction is carried out, not asked about again
    if (corrected && question.keyframe && c.commit) commit_ = question.event == GripperEvent::kClose ? 1.0 : 0.0;
  } else {
    retries_ = 0;
  }
}

std::optional<Controller::Question> Controller::triggers(const Observation& obs, const Action& proposed,
                                                         bool have_chunk, bool settling, double g_exec) {
  TriggerInput in;
  in.step = t_;
  in.gripper = g_exec;
  in.proposed = proposed;
  // While settling the step is the controller's, not the policy's: a gripper its path commands (a
  // regrasp's open, a committed change) is no proposal, and the paper's trigger asks nothing of it.
  if (settling) in.proposed.gripper() = g_exec;
  in.proposal = have_chunk;
  in.settling = settling;
  in.can_ask = supervisor_ && have_chunk && !settling;
  in.pose = obs.pose;
  in.closure = obs.state[6];
  in.executed = executed_;
  if (have_chunk) in.agreement = fusion_->agreement();
  // The paper's trigger first: a keyframe is one whether or not a supervisor is there to ask (it
  // is counted, and disturbed). fpc's triggers ask only when nobody else does: no keyframe, no
  // lookahead query in flight.
  std::optional<Question> question;
  if (const auto event = triggers_.front()->update(in)) question = Question{0, *event, true};
  lookahead(obs, have_chunk, question.has_value(), settling, g_exec);
  in.can_ask = in.can_ask && !question && !pending_;
  for (std::size_t i = 1; i < triggers_.size(); ++i) {
    const auto event = triggers_[i]->update(in);  // each updates at every step, asking or not
    if (event && in.can_ask) {
      question = Question{i, *event, false};
      in.can_ask = false;  // one question a step
    }
  }
  return question;
}

Action Controller::safe(const Action& proposed, const StepContext& ctx) {
  executed_ = safety_.apply(proposed, t_, ctx.commanded, ctx.workspace);
  return executed_;
}

StepResult Controller::step(Observation& obs, StepContext& ctx) {
  const ControllerConfig& c = config_;
  if (obs.images.size() < cameras_.size())
    throw std::invalid_argument("controller: the observation has " + std::to_string(obs.images.size()) +
                                " images, the controller needs " + std::to_string(cameras_.size()));
  StepResult result;
  StepTiming& timing = result.timing;
  resume_policy();
  auto t1 = Clock::now();
  bool stop = !policy_chunk(obs, timing);
  auto t2 = Clock::now();
  timing.policy_s = seconds(t1, t2);

  const bool have_chunk = !chunk_.empty() && !stop;
  const double g_exec = safety_.gripper();
  Action proposed = fuse(have_chunk);
  const bool settling = have_chunk && settle(g_exec, proposed);

  const std::optional<Question> question = triggers(obs, proposed, have_chunk, settling, g_exec);
  const bool keyframe = question && question->keyframe;
  timing.keyframe = keyframe;
  double supervisor_wait = 0, disturb_s = 0;

  if (keyframe) {
    ++log_.keyframes;
    auto d0 = Clock::now();
    if (retries_ == 0 && ctx.disturb && ctx.disturb(obs, ctx)) {  // once per gripper change, not on its retries
      ++log_.disturbances;
      finish_pending();  // an early answer saw the undisturbed pose
    }
    disturb_s = seconds(d0, Clock::now());
  } else if (!settling) {
    retries_ = 0;  // no gripper change is held
  }
  // regrasp_close_unasked: the regrasp's own close goes ahead; the after-grasp question judges it.
  bool unasked = false;
  if (keyframe && question->event == GripperEvent::kClose && regrasp_close_due_) {
    regrasp_close_due_ = false;
    unasked = c.regrasp_close_unasked;
    log_.unasked_closes += unasked;
    if (unasked) finish_pending();  // a lookahead query for this close is not needed
  }
  if (question && supervisor_ && !unasked) {
    timing.asked = true;
    supervisor_wait = ask_supervisor(*question, obs, g_exec, proposed, stop);
  }

  result.action = safe(stop ? no_motion(g_exec) : proposed, ctx);  // a stop holds: the gripper as it is
  result.stop = stop;
  auto t3 = Clock::now();
  timing.supervisor_s = supervisor_wait;
  timing.env_s = disturb_s;
  timing.runtime_s = std::max(0.0, seconds(t2, t3) - supervisor_wait - disturb_s);
  if (c.record) log_.recorded.push_back({obs, result.action});
  if (image0_index_ >= 0 && c.keep_frames > 0)
    all_frames_.push_back(obs.images[static_cast<std::size_t>(image0_index_)]);
  log_.timing.push_back(timing);
  log_.steps = ++t_;
  if (stop) log_.stopped = true;
  log_.safety = safety_.events();
  return result;
}

EpisodeLog Controller::finish() {
  finish_pending();
  EpisodeLog out = std::move(log_);
  out.safety = safety_.events();
  if (config_.keep_frames > 0 && !all_frames_.empty()) {
    const int n = std::min<int>(config_.keep_frames, static_cast<int>(all_frames_.size()));
    for (int i = 0; i < n; ++i) {
      const std::size_t k = n == 1 ? 0 : static_cast<std::size_t>(i) * (all_frames_.size() - 1) / (n - 1);
      out.frames.push_back(all_frames_[k]);
    }
  }
  all_frames_.clear();
  log_ = fresh_log();
  return out;
}

EpisodeLog run_episode(Env& env, learn::PolicyBackend& policy, Supervisor* supervisor, const ControllerConfig& c) {
  Controller controller(policy, supervisor, c);
  controller.reset(env.instruction(), c.seed);
  const std::vector<std::string>& cameras = controller.cameras();
  Observation obs;
  StepContext ctx;
  ctx.workspace = env.workspace();
  ctx.disturb = [&](Observation& o, StepContext& x) {
    if (!env.disturb()) return false;
    env.observe(cameras, o);  // the supervisor sees the displaced hand
    x.commanded = env.commanded_position();
    return true;
  };
  const int max_steps = env.max_steps();
  std::vector<double> env_s;
  for (int t = 0; t < max_steps; ++t) {
    auto t0 = Clock::now();
    env.observe(cameras, obs);
    ctx.commanded = env.commanded_position();
    double observe_s = seconds(t0, Clock::now());
    StepResult r = controller.step(obs, ctx);
    auto t3 = Clock::now();
    env.step(r.action);
    env_s.push_back(observe_s + r.timing.env_s + seconds(t3, Clock::now()));
    if (r.stop || env.done()) break;
  }
  EpisodeLog log = controller.finish();
  for (std::size_t i = 0; i < log.timing.size() && i < env_s.size(); ++i) log.timing[i].env_s = env_s[i];
  env.end_episode(log.stopped);
  log.outcome = env.outcome();
  return log;
}

}  // namespace fpc::runtime
