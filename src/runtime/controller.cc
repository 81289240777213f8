#include "runtime/controller.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <memory>
#include <optional>
#include <stdexcept>

#include "fusion/fusion_stream.h"
#include "supervisor/answer.h"

namespace fpc::runtime {

CorrectionMode parse_correction_mode(const std::string& name) {
  if (name == "paper") return CorrectionMode::kPaper;
  if (name == "hold") return CorrectionMode::kHold;
  throw std::invalid_argument("correction mode '" + name + "': expected paper or hold");
}

FailurePolicy parse_failure_policy(const std::string& name) {
  if (name == "fail-open") return FailurePolicy::kFailOpen;
  if (name == "fail-safe") return FailurePolicy::kFailSafe;
  throw std::invalid_argument("supervisor failure policy '" + name + "': expected fail-open or fail-safe");
}

std::string to_string(CorrectionMode mode) { return mode == CorrectionMode::kPaper ? "paper" : "hold"; }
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
  if (replan < 1) throw std::invalid_argument("controller: replan must be >= 1");
  if (max_retries < 0) throw std::invalid_argument("controller: max_retries must be >= 0");
  if (lookahead < 0) throw std::invalid_argument("controller: lookahead must be >= 0");
}

namespace {

using Clock = std::chrono::steady_clock;
double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }
double binarize(double g) { return g > 0.5 ? 1.0 : 0.0; }

int camera_index(std::vector<std::string>& cameras, const std::string& name) {
  auto it = std::find(cameras.begin(), cameras.end(), name);
  if (it != cameras.end()) return static_cast<int>(it - cameras.begin());
  cameras.push_back(name);
  return static_cast<int>(cameras.size()) - 1;
}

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

// A supervisor query running ahead of its keyframe (lookahead).
struct PendingQuery {
  std::future<SupervisorReply> reply;
  GripperEvent event = GripperEvent::kClose;
  int step = 0;
};

}  // namespace

EpisodeLog run_episode(Env& env, learn::PolicyBackend& policy, Supervisor* supervisor, const ControllerConfig& c) {
  c.validate();
  EpisodeLog log;
  const std::vector<std::string> policy_cameras = policy.cameras();
  std::vector<std::string> cameras = policy_cameras;
  const int supervisor_index = supervisor ? camera_index(cameras, c.supervisor_camera) : -1;
  const int image0_index = (c.record || c.keep_frames > 0) ? camera_index(cameras, "image_0") : -1;
  if (c.record) camera_index(cameras, "image_1");
  log.cameras = cameras;

  std::optional<FusionStream> fusion;
  SafetyLayer safety(c.safety);
  std::vector<Action> chunk;
  std::vector<Frame> all_frames;
  std::optional<PendingQuery> pending;
  int retries = 0;
  Observation obs;

  auto make_query = [&](GripperEvent event) {
    SupervisorQuery q;
    q.image = &obs.images[static_cast<std::size_t>(supervisor_index)];
    q.instruction = env.instruction();
    q.event = event;
    q.prompt = build_prompt(env.instruction(), event, c.language, c.prompt);
    return q;
  };
  auto finish_pending = [&] {
    if (pending) pending->reply.wait();  // a query in flight is bounded by the backend's timeout
    pending.reset();
  };

  const int max_steps = env.max_steps();
  for (int t = 0; t < max_steps; ++t) {
    StepTiming timing;
    auto t0 = Clock::now();
    env.observe(cameras, obs);
    auto t1 = Clock::now();
    timing.env_s += seconds(t0, t1);

    // The VLA's chunk: every `replan` steps; in between the last chunk advances one row.
    if (chunk.empty() || t % c.replan == 0) {
      learn::PolicyObservation po;
      for (std::size_t i = 0; i < policy_cameras.size(); ++i) po.images.push_back(obs.images[i].rgb.data());
      if (!obs.images.empty()) {
        po.width = obs.images[0].width;
        po.height = obs.images[0].height;
      }
      po.pose = obs.pose;
      po.gripper = safety.gripper();
      po.instruction = env.instruction();
      chunk = policy.predict(po, c.seed * 1000003ull + static_cast<std::uint64_t>(t));
      if (chunk.empty()) throw std::runtime_error("policy returned an empty chunk");
    } else if (chunk.size() > 1) {
      std::rotate(chunk.begin(), chunk.begin() + 1, chunk.end());
      chunk.back() = chunk[chunk.size() - 2];
    }
    auto t2 = Clock::now();
    timing.policy_s = seconds(t1, t2);

    if (!fusion) fusion.emplace(c.fusion, static_cast<int>(chunk.size()));
    if (static_cast<int>(chunk.size()) != fusion->history().horizon())
      throw std::runtime_error("policy changed its chunk length mid-episode");
    Action proposed = fusion->step(chunk);
    const double g_exec = safety.gripper();
    if (std::isfinite(proposed.gripper())) proposed.gripper() = binarize(proposed.gripper());
    const bool keyframe =
        std::isfinite(proposed.gripper()) && is_keyframe(g_exec, proposed.gripper(), c.trigger.delta_g);
    timing.keyframe = keyframe;
    double supervisor_wait = 0;

    // Lookahead: the newest chunk already changes the gripper a few steps ahead: ask now.
    if (supervisor && c.lookahead > 0 && !keyframe && !pending) {
      const int reach = std::min<int>(c.lookahead, static_cast<int>(chunk.size()) - 1);
      for (int k = 1; k <= reach; ++k) {
        const double g = chunk[static_cast<std::size_t>(k)].gripper();
        if (!std::isfinite(g) || binarize(g) == g_exec) continue;
        const GripperEvent event = binarize(g) > g_exec ? GripperEvent::kClose : GripperEvent::kOpen;
        auto image = std::make_shared<Frame>(obs.images[static_cast<std::size_t>(supervisor_index)]);
        SupervisorQuery q = make_query(event);
        pending.emplace();
        pending->event = event;
        pending->step = t;
        pending->reply = std::async(std::launch::async, [supervisor, q, image]() mutable {
          q.image = image.get();
          return supervisor->ask(q);
        });
        break;
      }
    } else if (pending && !keyframe && t - pending->step > c.lookahead + 2) {
      finish_pending();  // the policy changed its mind
    }

    bool stop = false;
    if (keyframe) {
      ++log.keyframes;
      const GripperEvent event = keyframe_event(g_exec, proposed.gripper());
      auto d0 = Clock::now();
      if (retries == 0 && env.disturb()) {  // once per gripper change, not on its retries
        ++log.disturbances;
        env.observe(cameras, obs);  // the supervisor sees the displaced hand
        finish_pending();           // an early answer saw the undisturbed pose
      }
      timing.env_s += seconds(d0, Clock::now());
      if (supervisor) {
        SupervisorCall call;
        call.step = t;
        call.event = event;
        Classified answer;
        auto w0 = Clock::now();
        if (pending && pending->event == event) {
          const SupervisorReply reply = pending->reply.get();
          pending.reset();
          answer = classify(reply, c.language);
          if (answer.kind == AnswerKind::kYes) {  // an early No is asked again on the current image
            call.early = true;
            call.text = reply.text;
            ++log.early_used;
          }
        } else {
          finish_pending();
        }
        if (!call.early) {
          const SupervisorReply reply = supervisor->ask(make_query(event));
          answer = classify(reply, c.language);
          call.text = reply.ok ? reply.text : reply.error;
        }
        supervisor_wait = seconds(w0, Clock::now());
        call.wait_s = supervisor_wait;
        call.kind = answer.kind;
        switch (answer.kind) {
          case AnswerKind::kYes:
            retries = 0;
            break;
          case AnswerKind::kNoCorrection:
          case AnswerKind::kNoBare:
            if (c.correction && answer.kind == AnswerKind::kNoCorrection) {
              proposed = apply_correction(proposed, answer.answer, c.steps);
              ++log.corrections;
            }
            if (c.mode == CorrectionMode::kHold && retries < c.max_retries) {
              proposed.gripper() = g_exec;
              ++retries;
            } else {
              retries = 0;
            }
            break;
          case AnswerKind::kMalformed:
          case AnswerKind::kFailed:
            ++log.supervisor_failures;
            if (c.on_failure == FailurePolicy::kFailSafe) {
              proposed = Action{};
              proposed.gripper() = g_exec;
              stop = true;
            }
            break;
        }
        log.calls.push_back(std::move(call));
      }
    } else {
      retries = 0;
    }

    const Action executed = safety.apply(proposed, t, env.commanded_position(), env.workspace());
    auto t3 = Clock::now();
    timing.supervisor_s = supervisor_wait;
    timing.runtime_s = std::max(0.0, seconds(t2, t3) - supervisor_wait - (timing.env_s - seconds(t0, t1)));
    if (c.record) log.recorded.push_back({obs, executed});
    if (image0_index >= 0 && c.keep_frames > 0)
      all_frames.push_back(obs.images[static_cast<std::size_t>(image0_index)]);
    env.step(executed);
    timing.env_s += seconds(t3, Clock::now());
    log.timing.push_back(timing);
    log.steps = t + 1;
    if (stop) {
      log.stopped = true;
      break;
    }
    if (env.done()) break;
  }
  finish_pending();
  log.outcome = env.outcome();
  log.safety = safety.events();
  if (c.keep_frames > 0 && !all_frames.empty()) {
    const int n = std::min<int>(c.keep_frames, static_cast<int>(all_frames.size()));
    for (int i = 0; i < n; ++i) {
      const std::size_t k = n == 1 ? 0 : static_cast<std::size_t>(i) * (all_frames.size() - 1) / (n - 1);
      log.frames.push_back(all_frames[k]);
    }
  }
  return log;
}

}  // namespace fpc::runtime
