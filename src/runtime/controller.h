// The FPC-VLA closed loop (paper Fig. 2, Algorithm 2), one episode step by step:
//   observation -> VLA chunk -> chunk history -> dual-stream fusion -> keyframe trigger ->
//   supervisor (prompt, answer, parser) -> correction -> safety limits -> environment.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "fusion/fusion_config.h"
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
};
enum class FailurePolicy {
  kFailOpen,  // the supervisor failed: execute the fused action (counted)
  kFailSafe,  // the supervisor failed: hold and stop the episode
};
CorrectionMode parse_correction_mode(const std::string& name);  // paper | hold
FailurePolicy parse_failure_policy(const std::string& name);    // fail-open | fail-safe
std::string to_string(CorrectionMode mode);
std::string to_string(FailurePolicy policy);

struct ControllerConfig {
  FusionConfig fusion;
  int replan = 1;          // query the policy every `replan` steps (1: every step)
  bool correction = true;  // false: the "w/o correction" ablation (answers' clauses dropped)
  CorrectionMode mode = CorrectionMode::kHold;
  int max_retries = 3;  // hold mode: Nos in a row before the change goes ahead anyway
  PromptConfig prompt;
  LanguageConfig language;
  CorrectionConfig steps;  // Small / Large step sizes
  TriggerConfig trigger;
  FailurePolicy on_failure = FailurePolicy::kFailOpen;
  int lookahead = 0;  // > 0: query early when the newest chunk changes the gripper within this many steps
  SafetyConfig safety;
  std::string supervisor_camera = "image_1";
  std::uint64_t seed = 0;  // diffusion noise: seed * 1000003 + step
  bool record = false;     // keep every step's observation (RLDS recording)
  int keep_frames = 0;     // keep up to this many image_0 frames, evenly spread (contact sheets)
  void validate() const;
};

enum class AnswerKind { kYes, kNoCorrection, kNoBare, kMalformed, kFailed };
std::string to_string(AnswerKind kind);

struct SupervisorCall {
  int step = 0;
  GripperEvent event = GripperEvent::kClose;
  AnswerKind kind = AnswerKind::kYes;
  std::string text;    // the answer text (or the transport error)
  bool early = false;  // asked ahead of the keyframe (lookahead) and used
  double wait_s = 0;   // time the keyframe step waited for it
};

struct StepTiming {
  bool keyframe = false;
  double policy_s = 0, supervisor_s = 0, runtime_s = 0, env_s = 0;
  double latency_s() const { return policy_s + supervisor_s + runtime_s; }  // what a robot waits for
};

struct RecordedStep {
  Observation observation;  // image_0 (and image_1 when recorded) and the state
  Action action;            // executed
};

struct EpisodeLog {
  int steps = 0;
  Outcome outcome;
  bool stopped = false;  // fail-safe ended it
  int keyframes = 0, disturbances = 0, corrections = 0, supervisor_failures = 0, early_used = 0;
  std::vector<SupervisorCall> calls;
  std::vector<StepTiming> timing;
  SafetyEvents safety;
  std::vector<std::string> cameras;  // the order of every observation's images
  std::vector<RecordedStep> recorded;
  std::vector<Frame> frames;
};

// Runs one episode. `supervisor` may be null (no supervisor: the fused action always executes).
EpisodeLog run_episode(Env& env, learn::PolicyBackend& policy, Supervisor* supervisor, const ControllerConfig& config);

}  // namespace fpc::runtime
