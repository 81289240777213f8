// The FPC-VLA closed loop (paper Fig. 2, Algorithm 2), one episode step by step:
//   observation -> VLA chunk -> chunk history -> dual-stream fusion -> triggers (the paper's:
//   a gripper change; fpc's opt-in others) -> supervisor (prompt, answer, parser) -> correction
//   -> safety limits -> environment.
// The Controller is step-wise (reset / step(observation) -> action), so that whoever owns the
// environment drives it: run_episode (fpc's MuJoCo suite), `fpc serve` (one controller per
// connection, a remote harness owns the robot) and the Python module.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fusion/fusion_config.h"
#include "fusion/fusion_stream.h"
#include "learn/learn_api.h"
#include "runtime/env.h"
#include "runtime/safety.h"
#include "runtime/supervisor_client.h"
#include "supervisor/correction.h"
#include "supervisor/language.h"
#include "supervisor/trigger.h"

namespace fpc::runtime {

enum class CorrectionMode {
  kPaper,  // Algorithm 2: a' = a + [dx, dy, dz, 0, 0, drz, 0]; the gripper change executes
  kHold,   // on No: keep the gripper, move by the correction, ask again next step (at most M times)
  kStill,  // as kHold, but the hand moves by the correction alone: the policy's motion waits
};
enum class FailurePolicy {
  kFailOpen,  // the supervisor failed: execute the fused action (counted)
  kFailSafe,  // the supervisor failed: hold and stop the episode
};
CorrectionMode parse_correction_mode(const std::string& name);  // paper | hold | still
FailurePolicy parse_failure_policy(const std::string& name);    // fail-open | fail-safe
std::string to_string(CorrectionMode mode);
std::string to_string(FailurePolicy policy);

// A supervisor camera's views: "image_1+image_0" -> {image_1, image_0} ("wrist" is image_1).
std::vector<std::string> split_views(const std::string& camera);
// The views' images (indices into obs.images) side by side, left to right; they share a height.
void compose_views(const Observation& obs, const std::vector<int>& views, Frame& out);

struct ControllerConfig {
  FusionConfig fusion;
  int replan = 1;          // query the policy every `replan` steps (1: every step)
  bool correction = true;  // false: the "w/o correction" ablation (answers' clauses dropped)
  CorrectionMode mode = CorrectionMode::kHold;
  int max_retries = 3;  // hold mode: Nos in a row before the change goes ahead anyway
  // Hold mode: each further No in a row that names an axis's Small step in the same direction
  // multiplies that axis's step by this factor (capped at the Large step); a new direction
  // starts again at the Small step. 1: the fixed step of Algorithm 2.
  double step_growth = 1.0;
  // Hold / still mode: after a No whose correction moved the hand, this many steps of no motion,
  // the gripper kept and the supervisor not asked, before the next step asks again: a controller
  // that reaches a target over several steps (LIBERO's OSC) ends the correction's motion first.
  // 0: ask again at once (Algorithm 2).
  int settle_steps = 0;
  // Hold / still mode: a corrected No's motion lasts correction_steps steps, the correction
  // commanded in each with the policy's motion waiting and the gripper kept; then the next step
  // asks again (after settle_steps). 1: Algorithm 2's one step (with the policy's motion in hold
  // mode). A controller that reaches a commanded delta over several steps (LIBERO's OSC) moves
  // by about what the answer asks only over several.
  int correction_steps = 1;
  // Hold / still mode, at a close: the correction's steps are preceded by as many steps up (+lift
  // in z each) and followed by as many down (-lift each), instead of a sideways move with the
  // fingers around the object (which pushes it). lift (m, as the step sizes): 0 is off.
  double lift = 0;
  // fpc's corrections that last (not the paper's; docs/paper-notes.md "Corrections that last"),
  // hold / still mode, off by default. regrasp (CycleVLA's backtrack): the after-grasp trigger's No
  // (the grasp failed), at most max_regrasps times an episode, opens the gripper in place for
  // regrasp_open_steps steps (the fingers release), backs off regrasp_lift_steps steps of
  // +regrasp_lift in z (m a step, as the step sizes) with it open and, after a corrected No, moves
  // across by the correction (x, y, yaw) for correction_steps steps; then settle_steps, nobody asked,
  // and the policy resumes with the gripper open, asked afresh (its chunk and the fusion's history
  // cleared: the chunks that proposed the failed close do not outvote its new view).
  bool regrasp = false;
  int regrasp_open_steps = 5;
  double regrasp_lift = 0.02;
  int regrasp_lift_steps = 5;
  int max_regrasps = 2;
  // regrasp_close_unasked: the policy's first close after a regrasp executes without the gripper
  // trigger's question (it is still a keyframe: counted, disturbed); the after-grasp question,
  // k steps later, judges it. Off (the default): asked as every gripper change is.
  bool regrasp_close_unasked = false;
  // commit: the gripper trigger's No with a correction holds the change while the correction is
  // carried out (its steps, then settle_steps), and then the change executes, in place, not asked
  // again. A bare No holds and asks again as without it.
  bool commit = false;
  PromptConfig prompt;
  LanguageConfig language;
  CorrectionConfig steps;  // Small / Large step sizes
  // Which triggers ask (names: gripper, the paper's and the default, plus fpc's opt-in hesitation
  // and after-grasp) and their parameters (supervisor/trigger.h). A question from hesitation or
  // after-grasp never changes the gripper (regrasp aside): a No with a correction moves the hand
  // as `mode` does for a held No (hold / still: the gripper kept; settle_steps, correction_steps
  // and lift, the latter only with the gripper open, as after a gripper change's No), and is no
  // retry: max_retries bounds how long a gripper change is held, and these hold none.
  TriggerConfig trigger;
  FailurePolicy on_failure = FailurePolicy::kFailOpen;
  // The policy failed to answer (learn::PolicyUnavailable: down, timed out past its retries):
  // fail-safe holds and stops the episode; fail-open goes on with the rows left of the last
  // chunk (holding when none are left).
  FailurePolicy on_policy_failure = FailurePolicy::kFailSafe;
  int lookahead = 0;  // > 0: query early when the newest chunk changes the gripper within this many steps
  SafetyConfig safety;
  std::string supervisor_camera = "image_1";  // the CLI's auto resolves it (runtime/supervisor_eval.h)
  std::uint64_t seed = 0;                     // diffusion noise: seed * 1000003 + step
  bool record = false;                        // keep every step's observation (RLDS recording)
  int keep_frames = 0;                        // keep up to this many image_0 frames, evenly spread (contact sheets)
  void validate() const;
};

enum class AnswerKind { kYes, kNoCorrection, kNoBare, kMalformed, kFailed };
std::string to_string(AnswerKind kind);

struct SupervisorCall {
  int step = 0;
  std::string trigger = "gripper";  // which trigger asked
  GripperEvent event = GripperEvent::kClose;
  AnswerKind kind = AnswerKind::kYes;
  std::string text;    // the answer text (or the transport error)
  bool early = false;  // asked ahead of the keyframe (lookahead) and used
  double wait_s = 0;   // time the keyframe step waited for it
};

struct StepTiming {
  bool keyframe = false;       // the paper's trigger fired (a gripper change), asked or not
  bool asked = false;          // the supervisor was asked at this step (by any trigger)
  bool policy_failed = false;  // the policy did not answer this step (on_policy_failure applied)
  double policy_s = 0, supervisor_s = 0, runtime_s = 0, env_s = 0;
  double latency_s() const { return policy_s + supervisor_s + runtime_s; }  // what a robot waits for
};

struct RecordedStep {
  Observation observation;  // image_0 (and image_1 when recorded) and the state
  Action action;            // executed
};

// One trigger's share of an episode's supervisor calls.
struct TriggerCounts {
  int calls = 0;
  int nos = 0;          // answers No (with or without a correction)
  int corrections = 0;  // corrections carried out
};

struct EpisodeLog {
  int steps = 0;
  Outcome outcome;
  bool stopped = false;  // fail-safe ended it
  int keyframes = 0, disturbances = 0, corrections = 0, supervisor_failures = 0, early_used = 0;
  int policy_failures = 0;
  int regrasps = 0, commits = 0;  // fpc's corrections that last carried out (ControllerConfig::regrasp, commit)
  int unasked_closes = 0;         // regrasp_close_unasked: closes after a regrasp that executed unasked
  std::string policy_error;       // the last policy failure's message
  std::vector<SupervisorCall> calls;
  std::map<std::string, TriggerCounts> by_trigger;  // every configured trigger, zeros included
  std::vector<StepTiming> timing;
  SafetyEvents safety;
  std::vector<std::string> cameras;  // the order of every observation's images
  std::vector<RecordedStep> recorded;
  std::vector<Frame> frames;
};

// What the controller needs to know of the robot at one step besides the observation.
struct StepContext {
  std::array<double, 3> commanded{};  // the commanded position the next delta is added to (workspace bound)
  Workspace workspace;                // unbounded unless the caller knows the robot's
  // Optional (sim): displaces the hand at a keyframe and re-observes into the observation it
  // gets, refreshing `commanded`; returns false when no disturbance applies.
  std::function<bool(Observation&, StepContext&)> disturb;
};

struct StepResult {
  Action action;      // what to execute (after correction and safety)
  bool stop = false;  // fail-safe: hold and end the episode
  StepTiming timing;  // env_s here is the disturbance's time only
};

class Controller {
 public:
  // `supervisor` may be null (no supervisor: the fused action always executes). Both must
  // outlive the controller.
  Controller(learn::PolicyBackend& policy, Supervisor* supervisor, const ControllerConfig& config);
  ~Controller();
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  // The cameras every observation must hold, in this order: the policy's, then the
  // supervisor's, then those recording needs.
  const std::vector<std::string>& cameras() const { return cameras_; }
  const ControllerConfig& config() const { return config_; }

  // Starts an episode: clears the chunk history, the gripper state and the log. `seed` draws
  // the diffusion noise (seed * 1000003 + step).
  void reset(const std::string& instruction, std::uint64_t seed);
  // One control step: observation (images in cameras() order, pose, state) -> action.
  StepResult step(Observation& observation, StepContext& context);
  // The episode so far (steps, supervisor calls, timing, recorded steps).
  const EpisodeLog& log() const { return log_; }
  // Waits for a supervisor query still in flight and returns the log (frames subsampled).
  EpisodeLog finish();
  int steps() const { return t_; }
  double gripper() const;  // the last executed gripper command

 private:
  struct PendingQuery;
  // A trigger's question at this step: which trigger (an index into triggers_), what it asks.
  struct Question {
    std::size_t trigger = 0;
    GripperEvent event = GripperEvent::kClose;
    bool keyframe = false;  // the paper's trigger: about the gripper change proposed now
  };

  // The stages of one step, in order.
  // The VLA's chunk, every `replan` steps (in between the last chunk advances a row); false when
  // the policy failed and fail-safe stops the episode.
  bool policy_chunk(const Observation& obs, StepTiming& timing);
  void advance_chunk();
  // The fused action for this step, its gripper binarised (the executed gripper without a chunk).
  Action fuse(bool have_chunk);
  // After a corrected No: the rest of its steps ((up,) across, (down); a regrasp's open, lift,
  // across), then settle_steps of no motion, the gripper kept, nobody asked; then a committed
  // change. Replaces `proposed`; false when not settling.
  bool settle(double g_exec, Action& proposed);
  Action next_path_step(double g_exec);
  // Every trigger, updated: the question asked at this step, if any (the paper's trigger first,
  // then the lookahead, then fpc's).
  std::optional<Question> triggers(const Observation& obs, const Action& proposed, bool have_chunk, bool settling,
                                   double g_exec);
  // Lookahead: the newest chunk already changes the gripper a few steps ahead: ask now, in the
  // background; or drop a query the policy no longer needs.
  void lookahead(const Observation& obs, bool have_chunk, bool keyframe, bool settling, double g_exec);
  // Asks the supervisor the question and applies the answer to `proposed` (correction mode,
  // retries); returns the seconds waited. fail-safe on a failed answer sets `stop`.
  double ask_supervisor(const Question& question, const Observation& obs, double g_exec, Action& proposed, bool& stop);
  // A No (with a correction or bare): the correction as the mode carries it out, the change held
  // (hold / still), or a regrasp.
  void answer_no(const Question& question, AnswerKind kind, const Answer& answer, double g_exec, Action& proposed,
                 TriggerCounts& counts);
  // regrasp: this No starts one (the after-grasp trigger's, max_regrasps not reached).
  bool regrasp_due(const Question& question) const;
  // regrasp: the recovery's path (open, lift, then across when `correction`); returns its first step.
  Action start_regrasp(const Answer* correction, double g_exec);
  // commit: the step that executes the held change, its correction carried out.
  Action commit_change();
  // regrasp: once its path and settle steps are done, the policy is asked afresh.
  void resume_policy();
  // The safety layer's action for this step (what executes).
  Action safe(const Action& proposed, const StepContext& ctx);

  SupervisorQuery query(const Observation& obs, GripperEvent event, std::string_view trigger = "gripper");
  void finish_pending();
  // The image the supervisor sees: its camera's, or its views side by side.
  const Frame& supervisor_frame(const Observation& obs);
  // The answer's correction [dx, dy, dz, 0, 0, drz, 0], its Small steps grown (step_growth).
  Action grown_correction(const Answer& answer);
  EpisodeLog fresh_log() const;

  learn::PolicyBackend& policy_;
  Supervisor* supervisor_;
  ControllerConfig config_;
  std::vector<std::string> policy_cameras_, cameras_;
  int supervisor_index_ = -1, image0_index_ = -1;
  // A supervisor camera "A+B" (several views side by side in one image): the views' indices, and
  // the image composed for the query.
  std::vector<int> supervisor_views_;
  Frame composite_;
  std::string instruction_;
  int t_ = 0, retries_ = 0, settle_left_ = 0;
  // One step of a correction's path: a delta on no motion, the executed gripper kept or (a
  // regrasp's) commanded.
  struct PathStep {
    Action delta;
    std::optional<double> gripper;  // none: the executed gripper kept
  };
  std::deque<PathStep> path_;       // the rest of a correction's (up,) across, (down) steps, in order
  std::optional<double> commit_;    // commit: the held change's gripper, executed once the path and settle end
  bool fresh_policy_ = false;       // regrasp: the policy is asked afresh after its path and settle steps
  bool regrasp_close_due_ = false;  // regrasp: the policy's next close is the regrasp's
  std::array<int, 4> streak_{}, last_sign_{};  // step growth: Small steps in a row per axis, and their sign
  std::optional<FusionStream> fusion_;
  std::vector<std::unique_ptr<Trigger>> triggers_;  // the paper's first
  Action executed_;                                 // the action executed at the last step
  SafetyLayer safety_;
  std::vector<Action> chunk_;
  std::vector<Frame> all_frames_;
  std::unique_ptr<PendingQuery> pending_;
  EpisodeLog log_;
};

// Runs one episode of `env` through a Controller. `supervisor` may be null.
EpisodeLog run_episode(Env& env, learn::PolicyBackend& policy, Supervisor* supervisor, const ControllerConfig& config);

}  // namespace fpc::runtime
