// The closed loop on real MuJoCo physics: safety limits, supervisor backends (embedded, oracle,
// openai over a real socket to `fpc serve-supervisor`'s server), supervisor failures under
// fail-open and fail-safe, malformed answers, and fpc eval's outputs.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "core/atomic_file.h"
#include "data/failure_dataset.h"
#include "runtime/controller.h"
#include "runtime/eval.h"
#include "runtime/eval_rows.h"
#include "runtime/safety.h"
#include "runtime/sim_env.h"
#include "runtime/supervisor_client.h"
#include "runtime/supervisor_eval.h"
#include "sim/episode.h"
#include "sim/failures.h"
#include "supervisor/answer.h"
#include "supervisor/language_json.h"

namespace fpc::runtime {
namespace {

namespace fs = std::filesystem;

const std::string kSupervisor = std::string(FPC_SOURCE_DIR) + "/models/supervisor";
const std::string kPolicy = std::string(FPC_SOURCE_DIR) + "/models/policy";

fs::path work() {
  static const fs::path d = [] {
    fs::path p = fs::temp_directory_path() / ("fpc_runtime_test_" + std::to_string(::getpid()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
  }();
  return d;
}

sim::SimWorker& worker() {
  static std::unique_ptr<sim::SimWorker> w = sim::make_sim_worker(128);
  return *w;
}

ControllerConfig expert_config() {
  ControllerConfig c;
  c.fusion.method = FusionMethod::kLatest;  // the expert's chunk is not a plan
  return c;
}

TEST(Safety, NonFiniteHoldsClampsBoundsAndDebounces) {
  SafetyConfig sc;
  sc.debounce_steps = 3;
  SafetyLayer s(sc);
  Workspace ws;
  ws.lo = {0, 0, 0};
  ws.hi = {1, 1, 0.5};
  Action a;
  a[0] = std::numeric_limits<double>::quiet_NaN();
  a.gripper() = 1;
  Action out = s.apply(a, 0, {0.5, 0.5, 0.2}, ws);
  EXPECT_EQ(out, Action{});
  EXPECT_EQ(s.events().non_finite, 1);
  a = Action{};
  a[0] = 0.5;
  a[2] = 0.4;  // clamped to 0.1, then bounded by z <= 0.5 from 0.45
  a[5] = -2;
  out = s.apply(a, 1, {0.5, 0.5, 0.45}, ws);
  EXPECT_DOUBLE_EQ(out[0], 0.1);
  EXPECT_NEAR(out[2], 0.05, 1e-12);
  EXPECT_DOUBLE_EQ(out[5], -0.5);
  EXPECT_EQ(s.events().clamped, 1);
  EXPECT_EQ(s.events().workspace, 1);
  a = Action{};
  a.gripper() = 1;
  EXPECT_EQ(s.apply(a, 2, {0.5, 0.5, 0.2}, ws).gripper(), 1.0);
  a.gripper() = 0;
  EXPECT_EQ(s.apply(a, 3, {0.5, 0.5, 0.2}, ws).gripper(), 1.0) << "debounced";
  EXPECT_EQ(s.events().debounced, 1);
  EXPECT_EQ(s.apply(a, 5, {0.5, 0.5, 0.2}, ws).gripper(), 0.0);
}

TEST(Safety, AWorkspaceFarFromTheArmOrAnInvalidContextNeverMovesItBeyondTheLimits) {
  SafetyLayer s(SafetyConfig{});
  Workspace far;
  far.lo = {5, 5, 5};
  far.hi = {6, 6, 6};
  Action a;
  Action out = s.apply(a, 0, {0, 0, 0}, far);  // led back at most 0.1 m an axis, not 5 m at once
  EXPECT_DOUBLE_EQ(out[0], 0.1);
  EXPECT_DOUBLE_EQ(out[2], 0.1);
  Workspace inverted;
  inverted.lo = {1, 1, 1};
  inverted.hi = {-1, -1, -1};
  a[0] = 0.05;
  EXPECT_EQ(s.apply(a, 1, {0, 0, 0}, inverted), Action{});
  EXPECT_EQ(s.apply(a, 2, {std::numeric_limits<double>::infinity(), 0, 0}, Workspace{}), Action{});
  EXPECT_EQ(s.apply(a, 3, {std::nan(""), 0, 0}, Workspace{}), Action{});
  EXPECT_EQ(s.events().invalid_context, 3);
  out = s.apply(a, 4, {1e300, 1e300, 1e300}, Workspace{});
  EXPECT_DOUBLE_EQ(out[0], -0.1);  // far outside the default box: led back one step at a time
  out = s.apply(a, 5, {std::numeric_limits<double>::max(), 0, 0}, Workspace{});
  EXPECT_TRUE(std::isfinite(out[0]));
  EXPECT_LE(std::abs(out[0]), 0.1);
  SafetyConfig bad;
  bad.max_translation = std::numeric_limits<double>::infinity();
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

// The safety layer's guarantee as a property: 100,000 steps of random and adversarial chunks
// (NaN, inf, 1e300, DBL_MAX, far, exactly at the limit), supervisor answers (corrections, garbage,
// failures), observations, commanded positions and workspaces (NaN, inverted, far from the arm,
// infinite, a single point) through Controller::step, under random limits: every action is
// finite, every step within the limits, the gripper 0 or 1, and a commanded position inside a
// valid workspace stays inside it.
class AdversarialPolicy final : public learn::PolicyBackend {
 public:
  explicit AdversarialPolicy(std::mt19937_64& rng) : rng_(rng) {}
  std::vector<Action> predict(const learn::PolicyObservation& o, std::uint64_t) override {
    EXPECT_EQ(o.images.size(), 1u);
    if (rng_() % 50 == 0) throw learn::PolicyUnavailable("policy ws://test: down");
    std::vector<Action> chunk(8);
    for (auto& a : chunk)
      for (int d = 0; d < kActionDim; ++d) a[d] = value();
    return chunk;
  }
  double value() {
    constexpr double inf = std::numeric_limits<double>::infinity();
    static const double kPool[] = {std::nan(""),
                                   inf,
                                   -inf,
                                   1e300,
                                   -1e300,
                                   std::numeric_limits<double>::max(),
                                   -std::numeric_limits<double>::max(),
                                   std::numeric_limits<double>::denorm_min(),
                                   0.0,
                                   -0.0,
                                   0.1,
                                   -0.1,
                                   0.5,
                                   1.0,
                                   5.0};
    if (rng_() % 3) return std::uniform_real_distribution<double>(-0.3, 0.3)(rng_);
    return kPool[rng_() % std::size(kPool)];
  }
  int horizon() const override { return 8; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }

 private:
  std::mt19937_64& rng_;
};

class AdversarialSupervisor final : public Supervisor {
 public:
  explicit AdversarialSupervisor(std::mt19937_64& rng) : rng_(rng) {}
  SupervisorReply ask(const SupervisorQuery&) override {
    static const char* kTexts[] = {"Yes.",
                                   "No.",
                                   "No. Move left. Large. Move up. Large. Rotate clockwise. Large.",
                                   "No. Move forward. Large. Move backward. Small.",
                                   "No. Move down. Small.",
                                   "Maybe.",
                                   ""};
    if (rng_() % 8 == 0) return {false, "", "timed out"};
    return {true, kTexts[rng_() % std::size(kTexts)], ""};
  }

 private:
  std::mt19937_64& rng_;
};

TEST(Safety, NoInputEverGivesANonFiniteActionOrAStepBeyondTheLimits) {
  std::mt19937_64 rng(20261217);
  AdversarialPolicy policy(rng);
  AdversarialSupervisor supervisor(rng);
  constexpr double inf = std::numeric_limits<double>::infinity();
  auto coordinate = [&]() {
    static const double kPool[] = {std::nan(""), inf, -inf, 1e300, -1e300, std::numeric_limits<double>::max(), 5.0};
    if (rng() % 4) return std::uniform_real_distribution<double>(-1.0, 1.0)(rng);
    return kPool[rng() % std::size(kPool)];
  };
  auto workspace = [&]() {
    Workspace w;
    switch (rng() % 7) {
      case 0:
        break;  // the default (+-1e9)
      case 1:
        w.lo = {-inf, -inf, -inf}, w.hi = {inf, inf, inf};
        break;
      case 2:
        w.lo = {1, 1, 1}, w.hi = {-1, -1, -1};  // inverted
        break;
      case 3:
        w.lo = {5, 5, 5}, w.hi = {6, 6, 6};  // far from the arm
        break;
      case 4:
        w.lo = {0.2, 0.2, 0.2}, w.hi = {0.2, 0.2, 0.2};  // one point
        break;
      case 5:
        w.lo = {std::nan(""), -1, -1}, w.hi = {1, 1, 1};
        break;
      default:
        for (int d = 0; d < 3; ++d) {
          const double a = coordinate(), b = coordinate();
          w.lo[d] = std::min(a, b), w.hi[d] = std::max(a, b);
        }
    }
    return w;
  };
  int steps = 0, held = 0, inside_checked = 0;
  while (steps < 100000) {
    ControllerConfig c;
    c.safety.max_translation = std::uniform_real_distribution<double>(0.001, 0.5)(rng);
    c.safety.max_rotation = std::uniform_real_distribution<double>(0.01, 1.0)(rng);
    c.safety.debounce_steps = static_cast<int>(rng() % 4);
    c.mode = rng() % 2 ? CorrectionMode::kHold : CorrectionMode::kPaper;
    c.replan = 1 + static_cast<int>(rng() % 3);
    c.fusion.method = static_cast<FusionMethod>(rng() % 3);
    c.on_failure = rng() % 2 ? FailurePolicy::kFailOpen : FailurePolicy::kFailSafe;
    c.on_policy_failure = rng() % 2 ? FailurePolicy::kFailOpen : FailurePolicy::kFailSafe;
    c.supervisor_camera = "image_0";
    Controller controller(policy, rng() % 4 ? &supervisor : nullptr, c);
    controller.reset("pick up the red block", rng());
    for (int t = 0; t < 50 && steps < 100000; ++t, ++steps) {
      Observation obs;
      Frame f;
      f.width = f.height = 4;
      f.rgb.assign(48, static_cast<std::uint8_t>(rng()));
      obs.images.push_back(f);
      for (double& x : obs.state) x = coordinate();
      obs.pose = {obs.state[0], obs.state[1], obs.state[2], obs.state[5]};
      StepContext ctx;
      ctx.commanded = {coordinate(), coordinate(), coordinate()};
      ctx.workspace = workspace();
      const StepResult r = controller.step(obs, ctx);
      const Action& a = r.action;
      for (int d = 0; d < kActionDim; ++d) ASSERT_TRUE(std::isfinite(a[d])) << "step " << steps << " dim " << d;
      for (int d = 0; d < 3; ++d) ASSERT_LE(std::abs(a[d]), c.safety.max_translation) << "step " << steps;
      for (int d = 3; d < 6; ++d) ASSERT_LE(std::abs(a[d]), c.safety.max_rotation) << "step " << steps;
      ASSERT_TRUE(a.gripper() == 0.0 || a.gripper() == 1.0);
      held += a == Action{} || (a[0] == 0 && a[1] == 0 && a[2] == 0);
      bool inside = finite_position(ctx.commanded) && valid_workspace(ctx.workspace);
      for (int d = 0; d < 3 && inside; ++d)
        inside = ctx.commanded[d] >= ctx.workspace.lo[d] && ctx.commanded[d] <= ctx.workspace.hi[d];
      if (inside) {
        ++inside_checked;
        for (int d = 0; d < 3; ++d) {
          const double to = ctx.commanded[d] + a[d], tol = 1e-12 * std::max(1.0, std::abs(ctx.commanded[d]));
          ASSERT_GE(to, ctx.workspace.lo[d] - tol) << "step " << steps;
          ASSERT_LE(to, ctx.workspace.hi[d] + tol) << "step " << steps;
        }
      }
      if (r.stop) break;
    }
    controller.finish();
  }
  EXPECT_EQ(steps, 100000);
  EXPECT_GT(inside_checked, 10000);
  EXPECT_LT(held, steps);  // not a property that holds by never moving
}

// A policy that emits NaN chunks.
class NanPolicy final : public learn::PolicyBackend {
 public:
  std::vector<Action> predict(const learn::PolicyObservation& obs, std::uint64_t) override {
    EXPECT_EQ(obs.images.size(), 1u);
    std::vector<Action> chunk(8);
    for (auto& a : chunk) a[0] = a.gripper() = std::numeric_limits<double>::quiet_NaN();
    return chunk;
  }
  int horizon() const override { return 8; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }
};

TEST(Runtime, NanPolicyIsHeldBySafety) {
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 3);
  const sim::Pose before = worker().scene.hand_target();
  NanPolicy policy;
  ControllerConfig c;
  EpisodeLog log = run_episode(env, policy, nullptr, c);
  EXPECT_EQ(log.steps, env.max_steps());
  EXPECT_EQ(log.safety.non_finite, log.steps);
  const sim::Pose after = worker().scene.hand_target();
  EXPECT_DOUBLE_EQ(before.x, after.x);
  EXPECT_DOUBLE_EQ(before.z, after.z);
  EXPECT_FALSE(log.outcome.success);
}

// A policy whose chunk rows say which call and row they are (dx = 1 mm x call + 0.1 mm x row)
// and that is unreachable from call `down_from` on.
class FlakyPolicy final : public learn::PolicyBackend {
 public:
  explicit FlakyPolicy(int down_from) : down_from_(down_from) {}
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    if (calls_ >= down_from_) throw learn::PolicyUnavailable("policy ws://test: connection refused");
    std::vector<Action> chunk(4);
    for (int k = 0; k < 4; ++k) chunk[k][0] = 0.001 * calls_ + 0.0001 * k;
    ++calls_;
    return chunk;
  }
  int horizon() const override { return 4; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }

 private:
  int down_from_, calls_ = 0;
};

// A policy of the observation alone: down towards the table, closing below z = 0.2.
class PosePolicy final : public learn::PolicyBackend {
 public:
  std::vector<Action> predict(const learn::PolicyObservation& o, std::uint64_t) override {
    std::vector<Action> chunk(6);
    for (int k = 0; k < 6; ++k) {
      chunk[k][0] = 0.01 * std::sin(10 * o.pose[0]) + 0.001 * k;
      chunk[k][2] = -0.01;
      chunk[k].gripper() = o.pose[2] < 0.2 + 0.01 * k ? 1.0 : 0.0;
    }
    return chunk;
  }
  int horizon() const override { return 6; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }
};

// Resets the controller and steps it with the environment, at most n steps or until it stops.
std::vector<StepResult> run_steps(Controller& controller, SimEnv& env, std::uint64_t seed, int n) {
  controller.reset(env.instruction(), seed);
  Observation obs;
  StepContext ctx;
  std::vector<StepResult> steps;
  for (int t = 0; t < n; ++t) {
    env.observe(controller.cameras(), obs);
    ctx.commanded = env.commanded_position();
    steps.push_back(controller.step(obs, ctx));
    env.step(steps.back().action);
    if (steps.back().stop) break;
  }
  return steps;
}

TEST(Controller, StepwiseResetStartsAFreshEpisode) {
  // One controller reset between two episodes acts as a fresh one: chunk history, gripper
  // state, step count and log start over.
  auto run = [](Controller& c, std::uint64_t seed) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kDrawer, seed);
    c.reset(env.instruction(), seed);
    Observation obs;
    StepContext ctx;
    ctx.workspace = env.workspace();
    std::vector<Action> out;
    for (int t = 0; t < 40; ++t) {
      env.observe(c.cameras(), obs);
      ctx.commanded = env.commanded_position();
      const StepResult r = c.step(obs, ctx);
      out.push_back(r.action);
      env.step(r.action);
    }
    return out;
  };
  PosePolicy policy;
  Controller reused(policy, nullptr, ControllerConfig{});
  const std::vector<Action> first = run(reused, 5);
  const std::vector<Action> second = run(reused, 6);
  Controller fresh(policy, nullptr, ControllerConfig{});
  const std::vector<Action> reference = run(fresh, 6);
  EXPECT_EQ(reused.log().steps, 40);
  EXPECT_EQ(first.back().gripper(), 1.0) << "the first episode ended closed";
  EXPECT_EQ(second.front().gripper(), 0.0);
  for (int t = 0; t < 40; ++t)
    for (int i = 0; i < 7; ++i) EXPECT_DOUBLE_EQ(second[t][i], reference[t][i]) << "step " << t << " dim " << i;
}

TEST(Controller, PolicyFailuresFailSafeHoldsFailOpenUsesTheLastChunk) {
  for (FailurePolicy p : {FailurePolicy::kFailSafe, FailurePolicy::kFailOpen}) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
    FlakyPolicy policy(5);  // calls 0..4 answer, then the server is gone
    ControllerConfig c;
    c.fusion.method = FusionMethod::kLatest;
    c.on_policy_failure = p;
    Controller controller(policy, nullptr, c);
    const std::vector<StepResult> steps = run_steps(controller, env, 4, 12);
    EXPECT_NEAR(steps[4].action[0], 0.004, 1e-12);  // call 4, row 0
    if (p == FailurePolicy::kFailSafe) {
      ASSERT_EQ(steps.size(), 6u);
      EXPECT_TRUE(steps[5].stop);
      EXPECT_EQ(steps[5].action[0], 0.0) << "hold";
      EXPECT_TRUE(controller.log().stopped);
    } else {
      ASSERT_EQ(steps.size(), 12u);
      EXPECT_NEAR(steps[5].action[0], 0.0041, 1e-12);  // the rows left of call 4's chunk
      EXPECT_NEAR(steps[6].action[0], 0.0042, 1e-12);
      EXPECT_NEAR(steps[7].action[0], 0.0043, 1e-12);
      EXPECT_NEAR(steps[8].action[0], 0.0043, 1e-12);  // the last row repeats
      EXPECT_FALSE(controller.log().stopped);
    }
    EXPECT_GE(controller.log().policy_failures, 1);
    EXPECT_NE(controller.log().policy_error.find("connection refused"), std::string::npos);
    EXPECT_TRUE(controller.log().timing[5].policy_failed);
  }
}

TEST(Runtime, OracleCorrectsDisturbedGrasps) {
  // Expert policy, motion disturbance at every keyframe: without a supervisor the displaced
  // grasps fail more often than with the oracle's corrections (hold mode).
  int with = 0, without = 0, calls = 0, corrections = 0;
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    for (bool supervised : {false, true}) {
      SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, seed, false, {0.03, 0.06});
      auto policy = make_expert_policy(env, 16, 0.0, seed);
      auto oracle = make_oracle_supervisor(env, LanguageConfig{});
      ControllerConfig c = expert_config();
      c.steps.small_step = 0.03;
      c.max_retries = 4;
      EpisodeLog log = run_episode(env, *policy, supervised ? oracle.get() : nullptr, c);
      EXPECT_GE(log.disturbances, 1);
      (supervised ? with : without) += log.outcome.grasped;
      if (supervised) {
        calls += static_cast<int>(log.calls.size());
        corrections += log.corrections;
      }
    }
  }
  EXPECT_GT(calls, 6);
  EXPECT_GT(corrections, 0);
  EXPECT_GT(with, without) << "grasped with the oracle " << with << "/6, without " << without << "/6";
}

TEST(Runtime, EmbeddedSupervisorAnswersParse) {
  ASSERT_TRUE(fs::exists(kSupervisor + "/model.pt")) << "the shipped supervisor";
  auto supervisor = make_embedded_supervisor(kSupervisor, 1);
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kStack, 11);
  auto policy = make_expert_policy(env, 16, 0.0, 11);
  EpisodeLog log = run_episode(env, *policy, supervisor.get(), expert_config());
  ASSERT_GE(log.calls.size(), 2u);
  for (const auto& call : log.calls) {
    EXPECT_NE(call.kind, AnswerKind::kMalformed) << call.text;
    EXPECT_NE(call.kind, AnswerKind::kFailed) << call.text;
  }
  EXPECT_EQ(log.supervisor_failures, 0);
}

TEST(Runtime, ShippedPolicyRunsAnEpisode) {
  ASSERT_TRUE(fs::exists(kPolicy + "/model.pt")) << "the shipped policy";
  auto policy = learn::learn_api().load_policy(kPolicy, 1);
  auto supervisor = make_embedded_supervisor(kSupervisor, 1);
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 100001);
  ControllerConfig c;
  c.lookahead = 4;
  EpisodeLog log = run_episode(env, *policy, supervisor.get(), c);
  EXPECT_GT(log.steps, 5);
  EXPECT_EQ(log.safety.non_finite, 0);
  for (const auto& t : log.timing) EXPECT_GT(t.policy_s, 0);
}

// Answers that do not parse are counted and handled like failures.
class ScriptedSupervisor final : public Supervisor {
 public:
  explicit ScriptedSupervisor(std::string text) : text_(std::move(text)) {}
  SupervisorReply ask(const SupervisorQuery& q) override {
    EXPECT_NE(q.image, nullptr);
    EXPECT_NE(q.prompt.find(q.instruction), std::string::npos);
    return {true, text_, ""};
  }

 private:
  std::string text_;
};

// A policy that holds still and asks to close the gripper at every step.
class ClosePolicy final : public learn::PolicyBackend {
 public:
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    std::vector<Action> chunk(4);
    for (auto& a : chunk) a.gripper() = 1.0;
    return chunk;
  }
  int horizon() const override { return 4; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }
};

// Answers from a list, one per call.
class SequenceSupervisor final : public Supervisor {
 public:
  explicit SequenceSupervisor(std::vector<std::string> texts) : texts_(std::move(texts)) {}
  SupervisorReply ask(const SupervisorQuery&) override {
    return {true, texts_.at(std::min(calls_++, texts_.size() - 1)), ""};
  }

 private:
  std::vector<std::string> texts_;
  std::size_t calls_ = 0;
};

// A controller config that executes the newest chunk's row (latest fusion) and shows the
// supervisor the third-person camera.
ControllerConfig latest_on_image0() {
  ControllerConfig c;
  c.fusion.method = FusionMethod::kLatest;
  c.supervisor_camera = "image_0";
  return c;
}

TEST(Controller, StepGrowthGrowsRepeatedSmallStepsAndStartsAgainOnANewDirection) {
  // Four Nos at one gripper change (hold mode, 3 retries): left, left, left + up, right. Each
  // further Small step in the same direction is step_growth times the last, up to the Large
  // step; a new direction (up, then right) starts at the Small step; 1 keeps the fixed step.
  const LanguageConfig lang;
  auto no = [&](int axis, int sign) {
    Answer a;
    a.approve = false;
    a.axes[static_cast<std::size_t>(axis)] = {sign, Magnitude::kSmall};
    return a;
  };
  Answer left_up = no(1, +1);
  left_up.axes[2] = {+1, Magnitude::kSmall};
  const std::vector<std::string> texts = {render_answer(no(1, +1), lang), render_answer(no(1, +1), lang),
                                          render_answer(left_up, lang), render_answer(no(1, -1), lang)};
  for (double growth : {1.0, 2.0, 30.0}) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
    ClosePolicy policy;
    SequenceSupervisor supervisor(texts);
    ControllerConfig c = latest_on_image0();
    c.step_growth = growth;
    Controller controller(policy, &supervisor, c);
    std::vector<Action> out;
    for (const StepResult& r : run_steps(controller, env, 4, 5)) out.push_back(r.action);
    const double s = c.steps.small_step, large = c.steps.large_step;
    const double y_sign = correction_delta(no(1, +1), c.steps)[1] / s;  // +1 or -1, the language's "left"
    EXPECT_NEAR(out[0][kDy], y_sign * s, 1e-12) << growth;
    EXPECT_NEAR(out[1][kDy], y_sign * std::min(large, s * growth), 1e-12) << growth;
    EXPECT_NEAR(out[2][kDy], y_sign * std::min(large, s * growth * growth), 1e-12) << growth;
    EXPECT_NEAR(std::abs(out[2][kDz]), s, 1e-12) << "a new axis starts at the Small step";
    EXPECT_NEAR(out[3][kDy], -y_sign * s, 1e-12) << "a new direction starts again";
    for (int t = 0; t < 3; ++t) EXPECT_EQ(out[t].gripper(), 0.0) << "held, step " << t;
    EXPECT_EQ(out[3].gripper(), 1.0) << "the fourth No: the change goes ahead";
    EXPECT_EQ(controller.log().corrections, 4);
  }
  ControllerConfig bad;
  bad.step_growth = 0.5;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

// Moves forward (+x) and asks to close the gripper at every step.
class ForwardClosePolicy final : public learn::PolicyBackend {
 public:
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    std::vector<Action> chunk(4);
    for (auto& a : chunk) a[kDx] = 0.02, a.gripper() = 1.0;
    return chunk;
  }
  int horizon() const override { return 4; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }
};

// "No. Move left. Small." as an answer.
Answer small_left_no() {
  Answer left;
  left.approve = false;
  left.axes[kDy] = {+1, Magnitude::kSmall};
  return left;
}

TEST(Controller, CorrectionModesPaperHoldAndStill) {
  // The same No at every step while the policy moves forward and asks to close: paper adds the
  // correction and closes; hold keeps the gripper open and moves by the policy's motion plus the
  // correction; still keeps it open and moves by the correction alone, the policy's motion
  // waiting. After max_retries Nos in a row both let the change go ahead, with the policy's motion.
  const LanguageConfig lang;
  const Answer left = small_left_no();
  for (CorrectionMode mode : {CorrectionMode::kPaper, CorrectionMode::kHold, CorrectionMode::kStill}) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
    ForwardClosePolicy policy;
    SequenceSupervisor supervisor({render_answer(left, lang)});
    ControllerConfig c = latest_on_image0();
    c.mode = mode;
    Controller controller(policy, &supervisor, c);
    EXPECT_EQ(parse_correction_mode(to_string(mode)), mode);
    const std::vector<StepResult> steps = run_steps(controller, env, 4, 5);
    const double dy = correction_delta(left, c.steps)[kDy];
    ASSERT_NE(dy, 0.0);
    const Action& first = steps[0].action;
    EXPECT_NEAR(first[kDy], dy, 1e-12) << to_string(mode);
    EXPECT_NEAR(first[kDx], mode == CorrectionMode::kStill ? 0.0 : 0.02, 1e-12) << to_string(mode);
    EXPECT_EQ(first.gripper(), mode == CorrectionMode::kPaper ? 1.0 : 0.0) << to_string(mode);
    if (mode != CorrectionMode::kPaper) {
      const Action& fourth = steps[3].action;  // the 4th No in a row: the change goes ahead
      EXPECT_EQ(fourth.gripper(), 1.0) << to_string(mode);
      EXPECT_NEAR(fourth[kDx], 0.02, 1e-12) << to_string(mode);
      EXPECT_NEAR(fourth[kDy], dy, 1e-12) << to_string(mode);
    }
  }
  EXPECT_THROW(parse_correction_mode("stil"), std::invalid_argument);
}

TEST(Controller, SettleStepsHoldStillAfterACorrectedNoBeforeAskingAgain) {
  // still mode, settle 2, the same No at every call: a correction step, two steps of no motion
  // with the gripper open and no call, then the next call; the fourth No lets the close go ahead.
  const LanguageConfig lang;
  const Answer left = small_left_no();
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  ForwardClosePolicy policy;
  SequenceSupervisor supervisor({render_answer(left, lang)});
  ControllerConfig c = latest_on_image0();
  c.mode = CorrectionMode::kStill;
  c.settle_steps = 2;
  Controller controller(policy, &supervisor, c);
  const std::vector<StepResult> steps = run_steps(controller, env, 4, 11);
  const double dy = correction_delta(left, c.steps)[kDy];
  for (int t = 0; t < 9; ++t) {
    const Action& a = steps[static_cast<std::size_t>(t)].action;
    EXPECT_EQ(a.gripper(), 0.0) << "held, step " << t;
    EXPECT_NEAR(a[kDx], 0.0, 1e-12) << "step " << t;
    EXPECT_NEAR(a[kDy], t % 3 == 0 ? dy : 0.0, 1e-12) << "a correction, then two still steps: step " << t;
  }
  EXPECT_EQ(steps[9].action.gripper(), 1.0) << "the fourth No: the change goes ahead";
  ASSERT_EQ(controller.log().calls.size(), 4u);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(controller.log().calls[static_cast<std::size_t>(k)].step, 3 * k);
  ControllerConfig bad;
  bad.settle_steps = -1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

// Closes at its first call, opens at every later one.
class CloseThenOpenPolicy final : public learn::PolicyBackend {
 public:
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    std::vector<Action> chunk(4);
    for (auto& a : chunk) a[kDx] = 0.02, a.gripper() = calls_ == 0 ? 1.0 : 0.0;
    ++calls_;
    return chunk;
  }
  int horizon() const override { return 4; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }

 private:
  int calls_ = 0;
};

TEST(Controller, CorrectionStepsAndLiftMoveUpAcrossAndDownAtACloseThenAsksAgain) {
  // hold mode, correction_steps 2, lift 0.02, settle 1, the same No at every call: up, up,
  // across, across, down, down (the policy's motion waiting, the gripper open), one still step,
  // then the next call; the fourth No lets the close go ahead with the policy's motion.
  const LanguageConfig lang;
  const Answer left = small_left_no();
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  ForwardClosePolicy policy;
  SequenceSupervisor supervisor({render_answer(left, lang)});
  ControllerConfig c = latest_on_image0();
  c.correction_steps = 2;
  c.lift = 0.02;
  c.settle_steps = 1;
  Controller controller(policy, &supervisor, c);
  const std::vector<StepResult> steps = run_steps(controller, env, 4, 23);
  const double dy = correction_delta(left, c.steps)[kDy];
  ASSERT_NE(dy, 0.0);
  for (int t = 0; t < 21; ++t) {
    const Action& a = steps[static_cast<std::size_t>(t)].action;
    const int phase = t % 7;  // 0-1 up, 2-3 across, 4-5 down, 6 settle
    EXPECT_EQ(a.gripper(), 0.0) << "held, step " << t;
    EXPECT_NEAR(a[kDx], 0.0, 1e-12) << "the policy's motion waits: step " << t;
    EXPECT_NEAR(a[kDy], phase == 2 || phase == 3 ? dy : 0.0, 1e-12) << "step " << t;
    EXPECT_NEAR(a[kDz], phase < 2 ? 0.02 : phase == 4 || phase == 5 ? -0.02 : 0.0, 1e-12) << "step " << t;
  }
  const Action& fourth = steps[21].action;
  EXPECT_EQ(fourth.gripper(), 1.0) << "the fourth No: the change goes ahead";
  EXPECT_NEAR(fourth[kDx], 0.02, 1e-12);
  EXPECT_NEAR(fourth[kDz], 0.0, 1e-12);
  ASSERT_EQ(controller.log().calls.size(), 4u);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(controller.log().calls[static_cast<std::size_t>(k)].step, 7 * k);
  EXPECT_EQ(controller.log().corrections, 4);

  // At an open there is no lift: the correction's 2 steps, the policy's motion waiting and the
  // gripper kept closed, then asked again (no settle steps here).
  c.settle_steps = 0;
  CloseThenOpenPolicy opener;
  SequenceSupervisor open_no({"Yes.", render_answer(left, lang)});
  Controller at_open(opener, &open_no, c);
  const std::vector<StepResult> o = run_steps(at_open, env, 4, 4);
  EXPECT_EQ(o[0].action.gripper(), 1.0) << "the close, approved";
  for (int t = 1; t <= 2; ++t) {
    const Action& a = o[static_cast<std::size_t>(t)].action;
    EXPECT_EQ(a.gripper(), 1.0) << "the open, held: step " << t;
    EXPECT_NEAR(a[kDx], 0.0, 1e-12) << "step " << t;
    EXPECT_NEAR(a[kDy], dy, 1e-12) << "step " << t;
    EXPECT_NEAR(a[kDz], 0.0, 1e-12) << "step " << t;
  }
  ASSERT_EQ(at_open.log().calls.size(), 3u);
  EXPECT_EQ(at_open.log().calls[2].step, 3) << "asked again after the correction's steps";

  ControllerConfig bad;
  bad.lift = -0.01;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad.lift = 0.02;
  bad.correction_steps = 0;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad.correction_steps = 2;
  bad.mode = CorrectionMode::kPaper;
  EXPECT_THROW(bad.validate(), std::invalid_argument) << "paper mode does not hold";
}

// An episode's executed actions (recorded) under a config, with the disturbance run_episode applies.
EpisodeLog run_recorded(SimEnv& env, learn::PolicyBackend& policy, Supervisor* supervisor, ControllerConfig c) {
  c.record = true;
  return run_episode(env, policy, supervisor, c);
}

TEST(Controller, ThePapersTriggerIsTheDefaultKeyframesCallsAndActionsBitForBit) {
  // Real episodes of fpc's suite (the shipped policy and supervisor; the expert with the oracle
  // under disturbance): triggers = {gripper} named, and with fpc's two added triggers set so they
  // never ask, give the default's keyframes, calls and executed actions, bit for bit.
  ASSERT_TRUE(fs::exists(kPolicy + "/model.pt")) << "the shipped policy";
  auto shipped = learn::learn_api().load_policy(kPolicy, 1);
  auto embedded = make_embedded_supervisor(kSupervisor, 1);
  for (const bool expert : {false, true}) {
    const std::uint64_t seed = expert ? 0 : 200001;
    ControllerConfig base = expert ? expert_config() : ControllerConfig{};
    base.supervisor_camera = "image_1";
    base.seed = seed;
    ControllerConfig named = base, added = base;
    named.trigger.names = {"gripper"};
    added.trigger.names = {"gripper", "hesitation", "after-grasp"};
    added.trigger.hesitation.motion = 0;  // nothing is ever that still
    added.trigger.after_grasp.steps = 100000;
    std::vector<EpisodeLog> logs;
    for (const ControllerConfig* c : {&base, &named, &added}) {
      SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, seed, false,
                 expert ? sim::PerturbConfig{0.03, 0.06} : sim::PerturbConfig{0, 0});
      auto policy = expert ? make_expert_policy(env, 16, 0.0, seed) : nullptr;
      auto oracle = make_oracle_supervisor(env, LanguageConfig{});
      logs.push_back(run_recorded(env, expert ? *policy : *shipped, expert ? oracle.get() : embedded.get(), *c));
    }
    const EpisodeLog& want = logs[0];
    ASSERT_GE(want.keyframes, 2) << "an episode with gripper changes";
    ASSERT_GE(want.calls.size(), 2u);
    EXPECT_EQ(want.by_trigger.size(), 1u);
    EXPECT_EQ(want.by_trigger.at("gripper").calls, static_cast<int>(want.calls.size()));
    EXPECT_EQ(want.by_trigger.at("gripper").corrections, want.corrections);
    for (std::size_t k = 1; k < logs.size(); ++k) {
      const EpisodeLog& got = logs[k];
      EXPECT_EQ(got.steps, want.steps) << k;
      EXPECT_EQ(got.keyframes, want.keyframes) << k;
      EXPECT_EQ(got.disturbances, want.disturbances) << k;
      EXPECT_EQ(got.corrections, want.corrections) << k;
      ASSERT_EQ(got.calls.size(), want.calls.size()) << k;
      for (std::size_t i = 0; i < want.calls.size(); ++i) {
        EXPECT_EQ(got.calls[i].step, want.calls[i].step) << k;
        EXPECT_EQ(got.calls[i].trigger, "gripper") << k;
        EXPECT_EQ(got.calls[i].event, want.calls[i].event) << k;
        EXPECT_EQ(got.calls[i].text, want.calls[i].text) << k;
      }
      ASSERT_EQ(got.recorded.size(), want.recorded.size()) << k;
      for (std::size_t t = 0; t < want.recorded.size(); ++t)
        for (int i = 0; i < kActionDim; ++i)
          ASSERT_EQ(got.recorded[t].action[i], want.recorded[t].action[i]) << "config " << k << " step " << t;
    }
    EXPECT_EQ(logs[2].by_trigger.at("hesitation").calls, 0);
    EXPECT_EQ(logs[2].by_trigger.at("after-grasp").calls, 0);
  }
}

// Moves forward 1 cm a step for its first `moving` calls, then stands still; the gripper open,
// closed from call `close_at` on (-1: never). One call a step (replan 1).
class StoppingPolicy final : public learn::PolicyBackend {
 public:
  explicit StoppingPolicy(int moving, int close_at = -1) : moving_(moving), close_at_(close_at) {}
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    std::vector<Action> chunk(4);
    for (auto& a : chunk) {
      a[kDx] = calls_ < moving_ ? 0.01 : 0.0;
      a.gripper() = close_at_ >= 0 && calls_ >= close_at_ ? 1.0 : 0.0;
    }
    ++calls_;
    return chunk;
  }
  int horizon() const override { return 4; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }

 private:
  int moving_, close_at_, calls_ = 0;
};

ControllerConfig with_hesitation() {
  ControllerConfig c = latest_on_image0();
  c.trigger.names = {"gripper", "hesitation"};
  c.trigger.hesitation.steps = 4;
  c.trigger.hesitation.motion = 0.005;
  c.trigger.hesitation.cooldown = 6;
  return c;
}

TEST(Controller, HesitationAsksWhenThePolicyStopsWithTheGripperOpenOncePerCooldown) {
  // The hand moves at steps 0-4 and stands still from step 5, the gripper open: the window of the
  // 4 steps before t is first still at t = 9; then every 6 steps (the cooldown). Each asks the
  // close question; a No moves the hand by its correction (hold mode) and never closes.
  const LanguageConfig lang;
  const Answer left = small_left_no();
  for (const std::string& answer : {std::string("Yes."), render_answer(left, lang)}) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
    StoppingPolicy policy(5);
    SequenceSupervisor supervisor({answer});
    const ControllerConfig c = with_hesitation();
    Controller controller(policy, &supervisor, c);
    const std::vector<StepResult> steps = run_steps(controller, env, 4, 24);
    const EpisodeLog& log = controller.log();
    ASSERT_EQ(log.calls.size(), 3u) << answer;
    for (std::size_t k = 0; k < 3; ++k) {
      const SupervisorCall& call = log.calls[k];
      EXPECT_EQ(call.step, 9 + 6 * static_cast<int>(k)) << answer;
      EXPECT_EQ(call.trigger, "hesitation");
      EXPECT_EQ(call.event, GripperEvent::kClose);
      EXPECT_TRUE(log.timing[static_cast<std::size_t>(call.step)].asked);
      EXPECT_FALSE(log.timing[static_cast<std::size_t>(call.step)].keyframe);
    }
    for (const StepResult& r : steps) EXPECT_EQ(r.action.gripper(), 0.0) << "hesitation never closes the gripper";
    const bool no = answer != "Yes.";
    const double dy = correction_delta(left, c.steps)[kDy];
    EXPECT_NEAR(steps[9].action[kDy], no ? dy : 0.0, 1e-12) << answer;
    EXPECT_NEAR(steps[10].action[kDy], 0.0, 1e-12) << "one step, as Algorithm 2's";
    EXPECT_EQ(log.keyframes, 0);
    EXPECT_EQ(log.by_trigger.at("gripper").calls, 0);
    const TriggerCounts& h = log.by_trigger.at("hesitation");
    EXPECT_EQ(h.calls, 3);
    EXPECT_EQ(h.nos, no ? 3 : 0);
    EXPECT_EQ(h.corrections, no ? 3 : 0);
    EXPECT_EQ(log.corrections, no ? 3 : 0);
  }
}

TEST(Controller, HesitationNeverAsksAtAGripperChange) {
  // Still from step 6: the window is first still at t = 10, where the policy closes: the paper's
  // trigger asks (close); hesitation asks next once the gripper has been closed for 4 steps (open).
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  StoppingPolicy policy(6, 10);
  SequenceSupervisor supervisor({"Yes."});
  Controller controller(policy, &supervisor, with_hesitation());
  const std::vector<StepResult> steps = run_steps(controller, env, 4, 16);
  const EpisodeLog& log = controller.log();
  ASSERT_EQ(log.calls.size(), 2u);
  EXPECT_EQ(log.calls[0].step, 10);
  EXPECT_EQ(log.calls[0].trigger, "gripper");
  EXPECT_EQ(log.calls[0].event, GripperEvent::kClose);
  EXPECT_EQ(log.calls[1].step, 14);
  EXPECT_EQ(log.calls[1].trigger, "hesitation");
  EXPECT_EQ(log.calls[1].event, GripperEvent::kOpen);
  EXPECT_EQ(steps[10].action.gripper(), 1.0);
  EXPECT_EQ(steps[15].action.gripper(), 1.0) << "its Yes opens nothing";
  EXPECT_EQ(log.keyframes, 1);
  EXPECT_EQ(log.by_trigger.at("gripper").calls, 1);
  EXPECT_EQ(log.by_trigger.at("hesitation").calls, 1);
}

TEST(Controller, AfterGraspAsksTheCloseQuestionKStepsAfterACloseAndKeepsTheGripper) {
  // Moving forward, the policy closes at step 3 (approved); k = 4: the after-grasp question at
  // step 7, once. Its No moves the hand as each mode moves it for a held No (still: the policy's
  // motion waits), the gripper kept closed; no further question.
  const LanguageConfig lang;
  const Answer left = small_left_no();
  for (CorrectionMode mode : {CorrectionMode::kPaper, CorrectionMode::kHold, CorrectionMode::kStill}) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
    StoppingPolicy policy(100, 3);
    SequenceSupervisor supervisor({"Yes.", render_answer(left, lang)});
    ControllerConfig c = latest_on_image0();
    c.mode = mode;
    c.trigger.names = {"gripper", "after-grasp"};
    c.trigger.after_grasp.steps = 4;
    Controller controller(policy, &supervisor, c);
    const std::vector<StepResult> steps = run_steps(controller, env, 4, 16);
    const EpisodeLog& log = controller.log();
    ASSERT_EQ(log.calls.size(), 2u) << to_string(mode);
    EXPECT_EQ(log.calls[0].step, 3);
    EXPECT_EQ(log.calls[0].trigger, "gripper");
    EXPECT_EQ(log.calls[1].step, 7);
    EXPECT_EQ(log.calls[1].trigger, "after-grasp");
    EXPECT_EQ(log.calls[1].event, GripperEvent::kClose);
    EXPECT_EQ(log.calls[1].kind, AnswerKind::kNoCorrection);
    for (int t = 3; t < 16; ++t) EXPECT_EQ(steps[static_cast<std::size_t>(t)].action.gripper(), 1.0) << t;
    const Action& a = steps[7].action;
    EXPECT_NEAR(a[kDy], correction_delta(left, c.steps)[kDy], 1e-12) << to_string(mode);
    EXPECT_NEAR(a[kDx], mode == CorrectionMode::kStill ? 0.0 : 0.01, 1e-9) << to_string(mode);
    EXPECT_EQ(log.keyframes, 1);
    EXPECT_EQ(log.corrections, 1);
    const TriggerCounts& g = log.by_trigger.at("gripper");
    const TriggerCounts& after = log.by_trigger.at("after-grasp");
    EXPECT_EQ(g.calls, 1);
    EXPECT_EQ(g.nos, 0);
    EXPECT_EQ(after.calls, 1);
    EXPECT_EQ(after.nos, 1);
    EXPECT_EQ(after.corrections, 1);
  }
  ControllerConfig bad;
  bad.trigger.names = {"gripper", "after-grasp"};
  bad.trigger.after_grasp.steps = 0;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad.trigger.after_grasp.steps = 1;
  bad.trigger.names = {"after-grasp"};
  EXPECT_THROW(bad.validate(), std::invalid_argument) << "the paper's trigger stays";
}

// One chunk of 4 rows a call, every row dx = 1 mm x (the step + 1), so that an action says which
// call it came from; the gripper closed from step `close_at` on. Remembers the steps it was called
// at (with the controller's seed 0 the noise seed is the step).
class StepStampedClosePolicy final : public learn::PolicyBackend {
 public:
  explicit StepStampedClosePolicy(int close_at) : close_at_(close_at) {}
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t seed) override {
    const int t = static_cast<int>(seed);
    called.push_back(t);
    std::vector<Action> chunk(4);
    for (int k = 0; k < 4; ++k) {
      chunk[static_cast<std::size_t>(k)][kDx] = 0.001 * (t + 1);
      chunk[static_cast<std::size_t>(k)].gripper() = t + k >= close_at_ ? 1.0 : 0.0;
    }
    return chunk;
  }
  int horizon() const override { return 4; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }
  std::vector<int> called;

 private:
  int close_at_;
};

// Regrasp on: mean fusion, the policy asked once every 100 steps (only a cleared chunk asks it
// sooner), after-grasp 4 steps after a close; 2 steps open, 2 of +2 cm lift, 2 across, 1 settle.
ControllerConfig regrasp_config() {
  ControllerConfig c = latest_on_image0();
  c.fusion.method = FusionMethod::kMean;
  c.replan = 100;
  c.trigger.names = {"gripper", "after-grasp"};
  c.trigger.after_grasp.steps = 4;
  c.regrasp = true;
  c.regrasp_open_steps = 2;
  c.regrasp_lift = 0.02;
  c.regrasp_lift_steps = 2;
  c.correction_steps = 2;
  c.settle_steps = 1;
  c.max_regrasps = 2;
  return c;
}

TEST(Controller, RegraspOpensLiftsMovesAcrossThenThePolicyResumesAfreshAtMostMaxRegraspsTimes) {
  // The policy closes at step 3 (approved); after-grasp asks at 7 and says No (left and up): the
  // gripper opens in place (7, 8), lifts 2 cm a step open (9, 10), moves across by the correction
  // without its z (11, 12), settles (13); at 14 the policy is asked afresh (a cleared chunk, so
  // before its replan) and the fusion has only that chunk: its row, its close, asked (Yes). The
  // after-grasp trigger asks again 4 steps after that close (18): a second regrasp, the policy
  // again at 25; the third No (29) finds max_regrasps spent and moves the hand as today, the
  // gripper kept closed. The recovery's opens are no keyframe.
  const LanguageConfig lang;
  Answer left_up = small_left_no();
  left_up.axes[kDz] = {+1, Magnitude::kSmall};
  const std::string no = render_answer(left_up, lang);
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  StepStampedClosePolicy policy(3);
  SequenceSupervisor supervisor({"Yes.", no, "Yes.", no, "Yes.", no, "Yes."});
  const ControllerConfig c = regrasp_config();
  Controller controller(policy, &supervisor, c);
  const std::vector<StepResult> steps = run_steps(controller, env, 0, 34);
  const EpisodeLog& log = controller.log();
  const AxisDelta d = correction_delta(left_up, c.steps);
  ASSERT_NE(d[kDy], 0.0);
  ASSERT_NE(d[kDz], 0.0);
  auto at = [&](int t) -> const Action& { return steps[static_cast<std::size_t>(t)].action; };

  ASSERT_EQ(log.calls.size(), 6u);
  const std::vector<int> call_steps = {3, 7, 14, 18, 25, 29};
  for (std::size_t k = 0; k < 6; ++k) {
    EXPECT_EQ(log.calls[k].step, call_steps[k]) << k;
    EXPECT_EQ(log.calls[k].trigger, k % 2 ? "after-grasp" : "gripper") << k;
    EXPECT_EQ(log.calls[k].event, GripperEvent::kClose) << k;
  }
  EXPECT_EQ(policy.called, (std::vector<int>{0, 14, 25})) << "asked afresh after each regrasp only";
  for (int base : {7, 18}) {
    for (int t = base; t < base + 7; ++t) {
      const Action& a = at(t);
      const int phase = t - base;  // 0-1 open, 2-3 lift, 4-5 across, 6 settle
      EXPECT_EQ(a.gripper(), 0.0) << "open, step " << t;
      EXPECT_NEAR(a[kDx], 0.0, 1e-12) << "step " << t;
      EXPECT_NEAR(a[kDy], phase == 4 || phase == 5 ? d[kDy] : 0.0, 1e-12) << "step " << t;
      EXPECT_NEAR(a[kDz], phase == 2 || phase == 3 ? 0.02 : 0.0, 1e-12) << "the across move has no z: step " << t;
      EXPECT_FALSE(log.timing[static_cast<std::size_t>(t)].keyframe) << "the recovery's open is no keyframe: " << t;
      EXPECT_EQ(log.timing[static_cast<std::size_t>(t)].asked, t == base) << "nobody asked while settling: " << t;
    }
  }
  // The policy's action again, from its new chunk alone (the mean of an uncleared history would
  // mix in the step-0 chunk's 1 mm).
  EXPECT_NEAR(at(14)[kDx], 0.015, 1e-12);
  EXPECT_EQ(at(14).gripper(), 1.0) << "its close, approved";
  EXPECT_NEAR(at(25)[kDx], 0.026, 1e-12);
  EXPECT_EQ(at(25).gripper(), 1.0);
  // max_regrasps spent: the No moves the hand by the whole correction, the gripper kept closed.
  for (int t = 29; t <= 30; ++t) {
    EXPECT_EQ(at(t).gripper(), 1.0) << t;
    EXPECT_NEAR(at(t)[kDy], d[kDy], 1e-12) << t;
    EXPECT_NEAR(at(t)[kDz], d[kDz], 1e-12) << t;
  }
  for (int t = 31; t < 34; ++t) EXPECT_EQ(at(t).gripper(), 1.0) << t;
  EXPECT_EQ(log.keyframes, 3) << "the closes at 3, 14 and 25";
  EXPECT_EQ(log.regrasps, 2);
  EXPECT_EQ(log.commits, 0);
  EXPECT_EQ(log.corrections, 3);
  const TriggerCounts& after = log.by_trigger.at("after-grasp");
  EXPECT_EQ(after.calls, 3);
  EXPECT_EQ(after.nos, 3);
  EXPECT_EQ(after.corrections, 3);

  // A bare No: open, lift, settle, no across and no correction counted; the policy at 12.
  StepStampedClosePolicy bare_policy(3);
  SequenceSupervisor bare_no({"Yes.", "No.", "Yes."});
  Controller bare(bare_policy, &bare_no, c);
  const std::vector<StepResult> b = run_steps(bare, env, 0, 14);
  for (int t = 7; t < 12; ++t) {
    EXPECT_EQ(b[static_cast<std::size_t>(t)].action.gripper(), 0.0) << t;
    EXPECT_NEAR(b[static_cast<std::size_t>(t)].action[kDy], 0.0, 1e-12) << t;
    EXPECT_NEAR(b[static_cast<std::size_t>(t)].action[kDz], t == 9 || t == 10 ? 0.02 : 0.0, 1e-12) << t;
  }
  EXPECT_EQ(bare_policy.called, (std::vector<int>{0, 12}));
  EXPECT_NEAR(b[12].action[kDx], 0.013, 1e-12);
  EXPECT_EQ(b[12].action.gripper(), 1.0);
  EXPECT_EQ(bare.log().regrasps, 1);
  EXPECT_EQ(bare.log().corrections, 0);

  // Regrasp off: the after-grasp No keeps the gripper closed (as before regrasp existed).
  ControllerConfig off = c;
  off.regrasp = false;
  StepStampedClosePolicy off_policy(3);
  SequenceSupervisor off_no({"Yes.", no});
  Controller without(off_policy, &off_no, off);
  const std::vector<StepResult> w = run_steps(without, env, 0, 14);
  for (std::size_t t = 3; t < w.size(); ++t) EXPECT_EQ(w[t].action.gripper(), 1.0) << t;
  EXPECT_EQ(without.log().regrasps, 0);
  EXPECT_EQ(off_policy.called, (std::vector<int>{0}));

  ControllerConfig bad = c;
  bad.mode = CorrectionMode::kPaper;
  bad.correction_steps = 1;
  bad.settle_steps = 0;
  try {
    bad.validate();
    ADD_FAILURE() << "paper mode does not hold";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("regrasp"), std::string::npos) << e.what();
  }
  bad = c;
  bad.trigger.names = {"gripper"};
  EXPECT_THROW(bad.validate(), std::invalid_argument) << "regrasp answers the after-grasp trigger";
  bad = c;
  bad.regrasp_open_steps = 0;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = c;
  bad.regrasp_lift_steps = -1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = c;
  bad.regrasp_lift = std::nan("");
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = c;
  bad.max_regrasps = -1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(Controller, RegraspCloseUnaskedGoesAheadAndTheAfterGraspQuestionJudgesIt) {
  // As above with regrasp_close_unasked: each regrasp's close (the policy's at 14 and 25) executes
  // without the gripper trigger's question, still a keyframe; after-grasp asks 4 steps after each
  // (18: No, a second regrasp; 29: Yes). Four calls where asking every close makes six.
  const LanguageConfig lang;
  const std::string no = render_answer(small_left_no(), lang);
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  StepStampedClosePolicy policy(3);
  SequenceSupervisor supervisor({"Yes.", no, no, "Yes."});
  ControllerConfig c = regrasp_config();
  c.regrasp_close_unasked = true;
  Controller controller(policy, &supervisor, c);
  const std::vector<StepResult> steps = run_steps(controller, env, 0, 34);
  const EpisodeLog& log = controller.log();
  ASSERT_EQ(log.calls.size(), 4u);
  const std::vector<int> call_steps = {3, 7, 18, 29};
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(log.calls[k].step, call_steps[k]) << k;
    EXPECT_EQ(log.calls[k].trigger, k == 0 ? "gripper" : "after-grasp") << k;
  }
  for (int t : {14, 25}) {
    EXPECT_TRUE(log.timing[static_cast<std::size_t>(t)].keyframe) << t;
    EXPECT_FALSE(log.timing[static_cast<std::size_t>(t)].asked) << t;
    EXPECT_EQ(steps[static_cast<std::size_t>(t)].action.gripper(), 1.0) << "the close goes ahead: " << t;
  }
  EXPECT_EQ(log.keyframes, 3);
  EXPECT_EQ(log.regrasps, 2);
  EXPECT_EQ(log.unasked_closes, 2);
}

TEST(Controller, RegraspsOpenWaitsOutTheDebounceWithoutAKeyframe) {
  // after-grasp 1 step after the close: the safety layer's debounce (2 steps) holds the
  // recovery's open one step; the gripper trigger sees no proposal in the path's open (no
  // keyframe, nobody asked), and the gripper opens as soon as the debounce lets it.
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  StepStampedClosePolicy policy(3);
  SequenceSupervisor supervisor({"Yes.", "No.", "Yes."});
  ControllerConfig c = regrasp_config();
  c.trigger.after_grasp.steps = 1;
  Controller controller(policy, &supervisor, c);
  const std::vector<StepResult> steps = run_steps(controller, env, 0, 9);
  const EpisodeLog& log = controller.log();
  ASSERT_GE(log.calls.size(), 2u);
  EXPECT_EQ(log.calls[1].step, 4);
  EXPECT_EQ(log.calls[1].trigger, "after-grasp");
  EXPECT_EQ(steps[4].action.gripper(), 1.0) << "debounced: the close stands 2 steps";
  EXPECT_EQ(steps[5].action.gripper(), 0.0) << "then the path's open";
  for (int t = 5; t < 9; ++t) EXPECT_FALSE(log.timing[static_cast<std::size_t>(t)].asked) << t;
  EXPECT_EQ(log.keyframes, 1);
  EXPECT_EQ(log.safety.debounced, 1);
}

TEST(Controller, CommitExecutesTheHeldChangeOnceItsCorrectionIsCarriedOut) {
  // hold mode, correction_steps 2, settle 1, commit: a corrected No at an open keeps the gripper
  // closed while the hand moves across (1, 2) and settles (3), then the open executes in place (4)
  // without a second question; the policy's motion from 5, no further call.
  const LanguageConfig lang;
  const Answer left = small_left_no();
  const double dy = correction_delta(left, ControllerConfig{}.steps)[kDy];
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  ControllerConfig c = latest_on_image0();
  c.correction_steps = 2;
  c.settle_steps = 1;
  c.commit = true;
  {
    CloseThenOpenPolicy policy;
    SequenceSupervisor supervisor({"Yes.", render_answer(left, lang)});
    Controller controller(policy, &supervisor, c);
    const std::vector<StepResult> s = run_steps(controller, env, 4, 8);
    const EpisodeLog& log = controller.log();
    EXPECT_EQ(s[0].action.gripper(), 1.0) << "the close, approved";
    for (int t = 1; t <= 3; ++t) {
      EXPECT_EQ(s[static_cast<std::size_t>(t)].action.gripper(), 1.0) << "held: step " << t;
      EXPECT_NEAR(s[static_cast<std::size_t>(t)].action[kDx], 0.0, 1e-12) << t;
      EXPECT_NEAR(s[static_cast<std::size_t>(t)].action[kDy], t < 3 ? dy : 0.0, 1e-12) << t;
    }
    EXPECT_EQ(s[4].action.gripper(), 0.0) << "committed";
    EXPECT_NEAR(s[4].action[kDx], 0.0, 1e-12) << "in place";
    EXPECT_NEAR(s[4].action[kDy], 0.0, 1e-12);
    EXPECT_FALSE(log.timing[4].keyframe) << "the controller's change is no question";
    EXPECT_FALSE(log.timing[4].asked);
    for (int t = 5; t < 8; ++t) {
      EXPECT_EQ(s[static_cast<std::size_t>(t)].action.gripper(), 0.0) << t;
      EXPECT_NEAR(s[static_cast<std::size_t>(t)].action[kDx], 0.02, 1e-12) << "the policy's motion: " << t;
    }
    ASSERT_EQ(log.calls.size(), 2u);
    EXPECT_EQ(log.calls[1].step, 1);
    EXPECT_EQ(log.keyframes, 2);
    EXPECT_EQ(log.commits, 1);
    EXPECT_EQ(log.corrections, 1);
  }
  // At a close: still mode with lift (up, across, down, then the close), hold mode's one step
  // (the policy's motion with the correction, then the close).
  for (CorrectionMode mode : {CorrectionMode::kStill, CorrectionMode::kHold}) {
    ControllerConfig at_close = latest_on_image0();
    at_close.mode = mode;
    at_close.commit = true;
    if (mode == CorrectionMode::kStill) at_close.lift = 0.02;
    const int path = mode == CorrectionMode::kStill ? 3 : 1;
    ForwardClosePolicy policy;
    SequenceSupervisor supervisor({render_answer(left, lang)});
    Controller controller(policy, &supervisor, at_close);
    const std::vector<StepResult> s = run_steps(controller, env, 4, path + 3);
    for (int t = 0; t < path; ++t) EXPECT_EQ(s[static_cast<std::size_t>(t)].action.gripper(), 0.0) << t;
    if (mode == CorrectionMode::kStill) {
      EXPECT_NEAR(s[0].action[kDz], 0.02, 1e-12);
      EXPECT_NEAR(s[1].action[kDy], dy, 1e-12);
      EXPECT_NEAR(s[2].action[kDz], -0.02, 1e-12);
    } else {
      EXPECT_NEAR(s[0].action[kDx], 0.02, 1e-12);
      EXPECT_NEAR(s[0].action[kDy], dy, 1e-12);
    }
    const Action& commit = s[static_cast<std::size_t>(path)].action;
    EXPECT_EQ(commit.gripper(), 1.0) << to_string(mode);
    EXPECT_NEAR(commit[kDx], 0.0, 1e-12) << to_string(mode);
    EXPECT_NEAR(commit[kDy], 0.0, 1e-12) << to_string(mode);
    EXPECT_EQ(s[static_cast<std::size_t>(path) + 1].action.gripper(), 1.0);
    EXPECT_NEAR(s[static_cast<std::size_t>(path) + 1].action[kDx], 0.02, 1e-12) << "the policy again";
    EXPECT_EQ(controller.log().calls.size(), 1u) << to_string(mode);
    EXPECT_EQ(controller.log().commits, 1);
    EXPECT_EQ(controller.log().keyframes, 1);
  }
  // A bare No holds and asks again as without commit, action for action.
  std::vector<std::vector<Action>> runs;
  std::vector<std::vector<int>> call_steps;
  for (bool commit : {false, true}) {
    ControllerConfig b = c;
    b.commit = commit;
    CloseThenOpenPolicy policy;
    SequenceSupervisor supervisor({"Yes.", "No."});
    Controller controller(policy, &supervisor, b);
    runs.emplace_back();
    for (const StepResult& r : run_steps(controller, env, 4, 8)) runs.back().push_back(r.action);
    call_steps.emplace_back();
    for (const SupervisorCall& call : controller.log().calls) call_steps.back().push_back(call.step);
    EXPECT_EQ(controller.log().commits, 0);
  }
  EXPECT_EQ(runs[0], runs[1]);
  EXPECT_EQ(call_steps[0], call_steps[1]);
  EXPECT_EQ(call_steps[0], (std::vector<int>{0, 1, 2, 3, 4})) << "the bare Nos asked again, the 4th let it go";

  ControllerConfig bad = c;
  bad.mode = CorrectionMode::kPaper;
  bad.correction_steps = 1;
  try {
    bad.validate();
    ADD_FAILURE() << "paper mode does not hold";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("commit"), std::string::npos) << e.what();
  }
}

// Keeps the image of its first query.
class ImageKeeper final : public Supervisor {
 public:
  SupervisorReply ask(const SupervisorQuery& q) override {
    if (seen.rgb.empty()) seen = *q.image;
    return {true, "Yes.", ""};
  }
  Frame seen;
};

TEST(Controller, SupervisorViewsSideBySide) {
  // supervisor_camera "wrist+image_0": the query image is the wrist view with the third-person
  // view to its right, pixel for pixel.
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  ClosePolicy policy;
  ImageKeeper keeper;
  ControllerConfig c;
  c.fusion.method = FusionMethod::kLatest;
  c.supervisor_camera = "wrist+image_0";
  Controller controller(policy, &keeper, c);
  ASSERT_EQ(controller.cameras(), (std::vector<std::string>{"image_0", "image_1"}));
  controller.reset(env.instruction(), 4);
  Observation obs;
  StepContext ctx;
  env.observe(controller.cameras(), obs);
  ctx.commanded = env.commanded_position();
  controller.step(obs, ctx);
  const Frame &third = obs.images[0], &wrist = obs.images[1];
  ASSERT_EQ(keeper.seen.height, wrist.height);
  ASSERT_EQ(keeper.seen.width, wrist.width + third.width);
  const std::size_t W = static_cast<std::size_t>(keeper.seen.width) * 3;
  for (int y = 0; y < wrist.height; y += 7) {
    const std::size_t ww = static_cast<std::size_t>(wrist.width) * 3;
    for (std::size_t x = 0; x < ww; ++x) ASSERT_EQ(keeper.seen.rgb[y * W + x], wrist.rgb[y * ww + x]);
    for (std::size_t x = 0; x < static_cast<std::size_t>(third.width) * 3; ++x)
      ASSERT_EQ(keeper.seen.rgb[y * W + ww + x], third.rgb[y * third.width * 3 + x]);
  }
  EXPECT_EQ(split_views("wrist+image_0"), (std::vector<std::string>{"image_1", "image_0"}));
  EXPECT_THROW(split_views("image_1+"), std::invalid_argument);
}

TEST(Runtime, MalformedAnswersAreCountedFailOpenAndFailSafe) {
  ScriptedSupervisor sloppy("Perhaps nudge it a bit?");
  for (FailurePolicy p : {FailurePolicy::kFailOpen, FailurePolicy::kFailSafe}) {
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 2);
    auto policy = make_expert_policy(env, 16, 0.0, 2);
    ControllerConfig c = expert_config();
    c.on_failure = p;
    EpisodeLog log = run_episode(env, *policy, &sloppy, c);
    ASSERT_GE(log.calls.size(), 1u);
    EXPECT_EQ(log.calls[0].kind, AnswerKind::kMalformed);
    if (p == FailurePolicy::kFailOpen) {
      EXPECT_FALSE(log.stopped);
      EXPECT_TRUE(log.outcome.success) << "the fused actions executed";
      EXPECT_EQ(log.supervisor_failures, static_cast<int>(log.calls.size()));
    } else {
      EXPECT_TRUE(log.stopped);
      EXPECT_EQ(log.supervisor_failures, 1);
      EXPECT_EQ(log.steps, log.calls[0].step + 1);
    }
  }
}

// The server of `fpc serve-supervisor` on a free port, in this process.
class Server {
 public:
  Server() {
    ServeOptions o;
    o.model_dir = kSupervisor;
    o.port = 0;
    o.threads = 1;
    thread_ = std::thread([this, o] { serve_supervisor(o, [this](int p) { port_ = p; }); });
    for (int i = 0; i < 400 && port_ == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ~Server() { stop(); }
  void stop() {
    stop_server();
    if (thread_.joinable()) thread_.join();
  }
  int port() const { return port_; }

 private:
  std::atomic<int> port_{0};
  std::thread thread_;
};

// Stops the server after its first answer: the supervisor dies mid-episode.
class KillAfterFirst final : public Supervisor {
 public:
  KillAfterFirst(Supervisor& inner, Server& server) : inner_(inner), server_(server) {}
  SupervisorReply ask(const SupervisorQuery& q) override {
    SupervisorReply r = inner_.ask(q);
    if (++calls_ == 1) server_.stop();
    return r;
  }

 private:
  Supervisor& inner_;
  Server& server_;
  int calls_ = 0;
};

TEST(Runtime, OpenAiBackendAgainstServeSupervisor) {
  Server server;
  ASSERT_GT(server.port(), 0);
  OpenAiOptions o;
  o.base_url = "http://127.0.0.1:" + std::to_string(server.port()) + "/v1";
  o.timeout_s = 5;
  auto remote = make_openai_supervisor(o);
  auto local = make_embedded_supervisor(kSupervisor, 1);
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPutIn, 5);
  auto policy = make_expert_policy(env, 16, 0.0, 5);
  EpisodeLog log = run_episode(env, *policy, remote.get(), expert_config());
  ASSERT_GE(log.calls.size(), 2u);
  EXPECT_EQ(log.supervisor_failures, 0);
  // The remote answers are the embedded model's, through JPEG: they parse.
  for (const auto& call : log.calls)
    EXPECT_TRUE(call.kind == AnswerKind::kYes || call.kind == AnswerKind::kNoCorrection ||
                call.kind == AnswerKind::kNoBare)
        << call.text;
  (void)local;
}

TEST(Runtime, ServerKilledMidEpisodeFailOpenFinishesFailSafeStops) {
  for (FailurePolicy p : {FailurePolicy::kFailOpen, FailurePolicy::kFailSafe}) {
    Server server;
    ASSERT_GT(server.port(), 0);
    OpenAiOptions o;
    o.base_url = "http://127.0.0.1:" + std::to_string(server.port()) + "/v1";
    o.timeout_s = 1;
    o.retries = 1;
    auto remote = make_openai_supervisor(o);
    KillAfterFirst dying(*remote, server);
    SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 7);
    auto policy = make_expert_policy(env, 16, 0.0, 7);
    ControllerConfig c = expert_config();
    c.on_failure = p;
    const auto t0 = std::chrono::steady_clock::now();
    EpisodeLog log = run_episode(env, *policy, &dying, c);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_GE(log.calls.size(), 2u);
    EXPECT_NE(log.calls[0].kind, AnswerKind::kFailed);
    EXPECT_EQ(log.calls[1].kind, AnswerKind::kFailed) << log.calls[1].text;
    EXPECT_NE(log.calls[1].text.find("chat/completions"), std::string::npos) << log.calls[1].text;
    EXPECT_LT(s, 30.0) << "bounded by timeout x attempts per call";
    if (p == FailurePolicy::kFailOpen) {
      EXPECT_FALSE(log.stopped);
      EXPECT_TRUE(log.outcome.success) << "the episode finished on the fused actions";
    } else {
      EXPECT_TRUE(log.stopped);
      EXPECT_FALSE(log.outcome.success);
      EXPECT_EQ(log.steps, log.calls[1].step + 1);
    }
  }
}

TEST(Runtime, UnreachableServerFailsWithinTheTimeout) {
  OpenAiOptions o;
  o.base_url = "http://127.0.0.1:9/v1";  // discard port: connection refused
  o.timeout_s = 0.5;
  o.retries = 2;
  auto remote = make_openai_supervisor(o);  // without --model: the model list is asked for, and fails
  Frame f{4, 4, std::vector<std::uint8_t>(48, 100)};
  SupervisorQuery q;
  q.image = &f;
  q.prompt = "p";
  const auto t0 = std::chrono::steady_clock::now();
  const SupervisorReply r = remote->ask(q);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error.find("http://127.0.0.1:9/v1/models"), std::string::npos) << r.error;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  o.model = "fpc-supervisor";  // with a model: every attempt fails within its deadline
  const SupervisorReply named = make_openai_supervisor(o)->ask(q);
  EXPECT_FALSE(named.ok);
  EXPECT_NE(named.error.find("chat/completions"), std::string::npos) << named.error;
}

TEST(Runtime, ChatBodiesRoundTrip) {
  OpenAiOptions o;
  Frame f{8, 8, std::vector<std::uint8_t>(192, 30)};
  const auto body = nlohmann::json::parse(chat_request_body(o, f, "Is it right?"));
  EXPECT_EQ(body["temperature"], 0);
  const auto& content = body["messages"][0]["content"];
  EXPECT_EQ(content[0]["image_url"]["url"].get<std::string>().rfind("data:image/jpeg;base64,", 0), 0u);
  EXPECT_EQ(content[1]["text"], "Is it right?");
  EXPECT_EQ(chat_response_text(R"({"choices":[{"message":{"role":"assistant","content":"Yes."}}]})"), "Yes.");
  EXPECT_THROW(chat_response_text(R"({"choices":[]})"), std::runtime_error);
  EXPECT_THROW(chat_response_text("<html>"), std::runtime_error);
}

TEST(Runtime, LookaheadAsksEarly) {
  SimEnv env(worker().scene, worker().renderer, sim::TaskFamily::kPickPlace, 4);
  auto policy = make_expert_policy(env, 16, 0.0, 4);
  auto supervisor = make_embedded_supervisor(kSupervisor, 1);
  ControllerConfig c = expert_config();
  c.lookahead = 3;
  EpisodeLog log = run_episode(env, *policy, supervisor.get(), c);
  ASSERT_GE(log.calls.size(), 1u);
  EXPECT_EQ(log.supervisor_failures, 0);
  // The expert's chunk repeats its current gripper, so nothing is predicted ahead: no early call.
  EXPECT_EQ(log.early_used, 0);
}

// Wrist-camera failure records from seeds the shipped supervisor never saw.
const std::string& fresh_wrist_records() {
  static const std::string dir = [] {
    sim::FailureOptions f;
    f.families = sim::all_task_families();
    f.episodes = 6;
    f.seed = 5000;
    f.camera = "wrist";
    f.out = (work() / "fresh_wrist").string();
    sim::generate_sim_failures(f);
    return f.out;
  }();
  return dir;
}

TEST(SupervisorEval, ShippedSupervisorBeatsTheBaselinesOnFreshSimData) {
  SupervisorEvalOptions e;
  e.model = kSupervisor;
  e.data = {fresh_wrist_records()};
  e.out = (work() / "fresh_eval.json").string();
  e.concurrency = 2;
  const auto r = run_supervisor_eval(e);
  EXPECT_EQ(r["records"], 48);
  EXPECT_EQ(r["camera"]["records"], "image_1");
  EXPECT_EQ(r["camera"]["supervisor"], "image_1");
  const double sup = r["supervisor"]["yes_no_accuracy"], yes = r["always_yes"]["yes_no_accuracy"];
  EXPECT_GE(sup, 0.8);
  EXPECT_GE(sup, yes + 0.15);
  EXPECT_GT(r["supervisor"]["exact_match"].get<double>(), r["majority_answer"]["exact_match"].get<double>());
  EXPECT_EQ(r["failed_requests"], 0);
  // one answer per record, in order, beside the summary
  std::ifstream in(r["answers_file"].get<std::string>());
  int lines = 0, exact = 0;
  for (std::string line; std::getline(in, line); ++lines) exact += nlohmann::json::parse(line)["exact"].get<bool>();
  EXPECT_EQ(lines, 48);
  EXPECT_NEAR(exact / 48.0, r["supervisor"]["exact_match"].get<double>(), 1e-12);
  std::printf("shipped supervisor on fresh data: yes/no %.3f (always yes %.3f), exact %.3f\n", sup, yes,
              r["supervisor"]["exact_match"].get<double>());
}

TEST(SupervisorEval, RefusesRecordsOfAnotherCamera) {
  sim::FailureOptions f;
  f.families = {sim::TaskFamily::kDrawer};
  f.episodes = 2;
  f.out = (work() / "third_person").string();  // sim failures' default camera: image_0
  sim::generate_sim_failures(f);
  SupervisorEvalOptions e;
  e.model = kSupervisor;  // trained on the wrist camera
  e.data = {f.out};
  e.out = (work() / "third_person_eval.json").string();
  try {
    run_supervisor_eval(e);
    ADD_FAILURE() << "no refusal";
  } catch (const std::invalid_argument& err) {
    EXPECT_NE(std::string(err.what()).find("image_0"), std::string::npos) << err.what();
    EXPECT_NE(std::string(err.what()).find("image_1"), std::string::npos) << err.what();
  }
  EXPECT_FALSE(fs::exists(e.out));
  e.force = true;
  EXPECT_EQ(run_supervisor_eval(e)["records"].get<int>() > 0, true);
}

TEST(SupervisorLanguage, AnEmbeddedSupervisorAnswersInTheWordsOfItsRecords) {
  // Bridge records under a spec that calls +x "ahead": the supervisor learns the words, stores
  // them, answers in them; the loop adopts them, and refuses a language it cannot speak.
  const fs::path spec = work() / "ahead_spec.json";
  std::ofstream(spec) << R"({"name": "bridge_ahead", "action": [{"key": "steps/action", "size": 7}],
    "gripper": "open_is_one", "state": {"key": "steps/observation/state", "size": 7, "offset": 0, "pose": "euler"},
    "camera": "image_0", "instruction": "steps/language_instruction", "directions": {"+x": "ahead", "-x": "back"}})";
  GenDataOptions g;
  g.rlds_dir = std::string(FPC_SOURCE_DIR) + "/data/rlds/bridge_dataset/1.0.0";
  g.spec = spec.string();
  g.out = (work() / "ahead_records").string();
  generate_failure_dataset(g);
  const LanguageConfig data = failure_data_language(g.out);
  EXPECT_EQ(data.directions.word({Axis::kX, +1}), "ahead");
  learn::TrainSupervisorOptions t;
  t.data = {g.out};
  t.out = (work() / "ahead_supervisor").string();
  t.steps = 20;
  t.batch = 8;
  t.threads = 1;
  t.progress = false;
  learn::learn_api().train_supervisor(t);
  const LanguageConfig model = supervisor_model_language(t.out);
  EXPECT_TRUE(same_language(model, data));
  EXPECT_TRUE(same_language(resolve_supervisor_language(LanguageConfig{}, "embedded", t.out), data));
  LanguageConfig paper;
  paper.allowed = DirectionSet::paper();
  EXPECT_THROW(resolve_supervisor_language(paper, "embedded", t.out), std::invalid_argument);
  EXPECT_TRUE(same_language(resolve_supervisor_language(paper, "openai", t.out), paper));
  // its answers parse in its language
  auto sup = make_embedded_supervisor(t.out, 1);
  Frame f{96, 96, std::vector<std::uint8_t>(96 * 96 * 3, 90)};
  for (const char* event : {"close", "open"}) {
    SupervisorQuery q;
    q.image = &f;
    q.prompt = build_prompt("put the spoon in the pot", parse_gripper_event(event), model);
    const SupervisorReply r = sup->ask(q);
    ASSERT_TRUE(r.ok);
    EXPECT_TRUE(parse_answer(r.text, model).ok) << r.text;
  }
  // eval-supervisor scores it in the records' language
  SupervisorEvalOptions e;
  e.model = t.out;
  e.data = {g.out};
  e.out = (work() / "ahead_eval.json").string();
  EXPECT_EQ(run_supervisor_eval(e)["supervisor"]["unparsable"], 0);
}

TEST(EvalRows, NamesFromAShardNeverBecomePathsOutsideItsSheets) {
  const nlohmann::json header = {{"config_order", {"fpc", "no-supervisor", "fpc+oracle"}},
                                 {"options", {{"tasks", {"drawer", "pick_place"}}, {"trials", 4}}}};
  nlohmann::json row = {{"config", "fpc+oracle"}, {"task", "pick_place"}, {"trial", 3}, {"job", 7}};
  EXPECT_NO_THROW(check_episode_row(row, header, "f line 1"));
  EXPECT_EQ(sheet_file(row), "sheets/fpc+oracle_pick_place_trial3.png");
  auto error = [&](const char* field, const nlohmann::json& value) {
    nlohmann::json r = row;
    r[field] = value;
    try {
      check_episode_row(r, header, "shard/episodes.jsonl line 2");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  for (const auto& [field, value] : std::vector<std::pair<const char*, nlohmann::json>>{{"config", "../../../esc/"},
                                                                                        {"config", "fpc/../../x"},
                                                                                        {"config", 5},
                                                                                        {"task", "../drawer"},
                                                                                        {"trial", -1},
                                                                                        {"trial", 4},
                                                                                        {"trial", 1.5},
                                                                                        {"job", -3},
                                                                                        {"job", "0"}}) {
    const std::string e = error(field, value);
    EXPECT_EQ(e.rfind("shard/episodes.jsonl line 2: field '" + std::string(field) + "'", 0), 0u) << e;
  }
  EXPECT_NE(error("config", nullptr).find("'config'"), std::string::npos);
  EXPECT_THROW(check_episode_row(nlohmann::json::array(), header, "x"), std::runtime_error);
  for (const char* name : {"..", ".hidden", "a/b", "a\\b", "", "x\ny"}) EXPECT_FALSE(file_safe_name(name)) << name;
  row["config"] = "../esc";
  EXPECT_THROW(sheet_file(row), std::invalid_argument) << "sheet_file itself refuses, whoever calls it";
}

TEST(Eval, WritesTablesReportAndRlds) {
  EvalOptions o;
  o.families = {sim::TaskFamily::kPickPlace, sim::TaskFamily::kDrawer};
  o.trials = 2;
  o.configs = {"fpc", "no-supervisor"};
  o.perturb = {0.03, 0.06};
  o.supervisor = "oracle";
  o.policy = "expert";
  o.controller.fusion.method = FusionMethod::kLatest;
  o.out = (work() / "eval").string();
  o.record = true;
  o.sheets = 2;
  o.progress = false;
  const nlohmann::json r = run_eval(o);
  for (const char* f : {"results.json", "results.md", "episodes.csv", "episodes.jsonl", "report.html"})
    EXPECT_TRUE(fs::exists(fs::path(o.out) / f)) << f;
  ASSERT_TRUE(r["configs"].contains("fpc+perturb"));
  EXPECT_EQ(r["configs"]["fpc"]["episodes"], 4);
  EXPECT_DOUBLE_EQ(r["configs"]["no-supervisor"]["average"]["task"]["rate"], 1.0) << "the expert";
  EXPECT_TRUE(r["comparisons"].contains("fpc vs no-supervisor"));
  EXPECT_TRUE(r.contains("disturbance_drop"));
  // The expert closes on the named block at its grasp pose; the drawer is left out of the summary.
  const auto& close = r["configs"]["no-supervisor"]["first_close"];
  EXPECT_EQ(close["episodes"], 2);
  EXPECT_EQ(close["on_target"], 2);
  EXPECT_LT(close["median_xy_offset_m"].get<double>(), 0.003);
  EXPECT_LT(std::abs(close["median_z_offset_m"].get<double>()), 0.003);
  std::ifstream rows(fs::path(o.out) / "episodes.jsonl");
  int block_rows = 0;
  for (std::string line; std::getline(rows, line);) {
    const auto e = nlohmann::json::parse(line);
    ASSERT_FALSE(e["first_close"].is_null()) << line;
    if (e["task"] == "drawer") {
      EXPECT_FALSE(e["first_close"].contains("nearest_block"));
    } else {
      ++block_rows;
      ASSERT_TRUE(e["first_close"].contains("on_target")) << line;
      if (e["config"].get<std::string>().find("perturb") != std::string::npos) continue;  // a disturbed hand may miss
      EXPECT_TRUE(e["first_close"]["on_target"].get<bool>());
      EXPECT_NE(e["instruction"].get<std::string>().find(e["first_close"]["nearest_block"].get<std::string>()),
                std::string::npos);
    }
  }
  EXPECT_EQ(block_rows, 8);
  const std::string html = read_file((fs::path(o.out) / "report.html").string());
  EXPECT_NE(html.find("<svg"), std::string::npos);
  EXPECT_NE(html.find("Table 3"), std::string::npos);
  for (const auto& s : r["sheets"]) EXPECT_TRUE(fs::exists(fs::path(o.out) / s["file"].get<std::string>()));
  EXPECT_TRUE(fs::exists(fs::path(o.out) / "rlds" / "fpc" / "dataset_info.json"));
  EXPECT_EQ(resolve_config("no-decay+perturb+paper", o).controller.fusion.method, FusionMethod::kNoDecay);
  EXPECT_THROW(resolve_config("fpc+bogus", o), std::invalid_argument);
  const auto [lo, hi] = wilson_interval(5, 10);
  EXPECT_NEAR(lo, 0.2366, 1e-3);
  EXPECT_NEAR(hi, 0.7634, 1e-3);
}

TEST(Eval, CountsCallsNosAndCorrectionsPerTrigger) {
  // fpc (the paper's trigger) beside fpc+after-grasp, the expert with the oracle: each episode row,
  // each configuration's summary and results.md count the calls per trigger, and they add up.
  EvalOptions o;
  o.families = {sim::TaskFamily::kPickPlace};
  o.trials = 1;
  o.configs = {"fpc", "fpc+after-grasp"};
  o.supervisor = "oracle";
  o.policy = "expert";
  o.controller.fusion.method = FusionMethod::kLatest;
  o.controller.trigger.after_grasp.steps = 3;
  o.out = (work() / "eval_triggers").string();
  o.sheets = 0;
  o.progress = false;
  const nlohmann::json r = run_eval(o);
  EXPECT_EQ(r["options"]["triggers"], nlohmann::json::array({"gripper"}));
  EXPECT_EQ(r["options"]["after_grasp"]["steps"], 3);
  EXPECT_FALSE(r["options"].contains("hesitation")) << "no configuration runs it";
  EXPECT_EQ(r["configs"]["fpc"]["triggers"], nlohmann::json::array({"gripper"}));
  EXPECT_EQ(r["configs"]["fpc+after-grasp"]["triggers"], nlohmann::json::array({"gripper", "after-grasp"}));
  EXPECT_FALSE(r["configs"]["fpc"]["calls_by_trigger"].contains("after-grasp"));
  const auto& added = r["configs"]["fpc+after-grasp"]["calls_by_trigger"];
  EXPECT_GE(added["after-grasp"]["calls"].get<int>(), 1) << "the expert closes once at least";
  EXPECT_DOUBLE_EQ(
      added["gripper"]["calls_per_episode"].get<double>() + added["after-grasp"]["calls_per_episode"].get<double>(),
      r["configs"]["fpc+after-grasp"]["supervisor_calls_per_episode"].get<double>());
  std::ifstream rows(fs::path(o.out) / "episodes.jsonl");
  int n = 0;
  for (std::string line; std::getline(rows, line); ++n) {
    const auto e = nlohmann::json::parse(line);
    int calls = 0, corrections = 0;
    for (const auto& [trigger, c] : e["calls_by_trigger"].items()) {
      calls += c["calls"].get<int>();
      corrections += c["corrections"].get<int>();
      int named = 0;
      for (const auto& call : e["calls"]) named += call["trigger"] == trigger;
      EXPECT_EQ(named, c["calls"].get<int>()) << trigger;
    }
    EXPECT_EQ(calls, e["supervisor_calls"].get<int>()) << line;
    EXPECT_EQ(corrections, e["corrections"].get<int>()) << line;
  }
  EXPECT_EQ(n, 2);
  EXPECT_NE(read_file((fs::path(o.out) / "results.md").string()).find("Supervisor calls per trigger"),
            std::string::npos);
  const EvalConfig both = resolve_config("fpc+hesitation+after-grasp", o);
  EXPECT_EQ(both.controller.trigger.names, (std::vector<std::string>{"gripper", "hesitation", "after-grasp"}));
}

TEST(Eval, RegraspsAndCommitsInRowsSummariesAndResultsMd) {
  // fpc+regrasp+perturb and fpc+commit+perturb, the expert with the oracle in real MuJoCo (the
  // disturbance gives the oracle Nos): each row counts regrasps and commits, each configuration's
  // summary averages them, the header names them where a configuration carries them out, and
  // results.md's per-trigger table gets their column. +regrasp adds the after-grasp trigger.
  EvalOptions o;
  o.families = {sim::TaskFamily::kPickPlace, sim::TaskFamily::kStack};
  o.trials = 3;
  o.configs = {"fpc+regrasp+perturb", "fpc+commit+perturb"};
  o.perturb = {0.03, 0.06};
  o.supervisor = "oracle";
  o.policy = "expert";
  o.controller.fusion.method = FusionMethod::kLatest;
  o.out = (work() / "eval_lasting").string();
  o.sheets = 0;
  o.progress = false;
  const nlohmann::json r = run_eval(o);
  EXPECT_EQ(r["options"]["regrasp"],
            nlohmann::json(
                {{"open_steps", 5}, {"lift", 0.02}, {"lift_steps", 5}, {"max_regrasps", 2}, {"close_unasked", false}}));
  EXPECT_EQ(r["options"]["commit"], true);
  const auto& regrasp = r["configs"]["fpc+regrasp+perturb"];
  const auto& commit = r["configs"]["fpc+commit+perturb"];
  EXPECT_EQ(regrasp["triggers"], nlohmann::json::array({"gripper", "after-grasp"}));
  EXPECT_EQ(regrasp["regrasp"], true);
  EXPECT_FALSE(regrasp.contains("commit"));
  EXPECT_EQ(commit["commit"], true);
  EXPECT_EQ(commit["triggers"], nlohmann::json::array({"gripper"}));
  EXPECT_FALSE(r["configs"]["fpc+perturb"].contains("regrasp")) << "named only where on";
  std::map<std::string, int> regrasps, commits, after_nos, gripper_corrections;
  std::ifstream rows(fs::path(o.out) / "episodes.jsonl");
  int n = 0;
  for (std::string line; std::getline(rows, line); ++n) {
    const auto e = nlohmann::json::parse(line);
    ASSERT_TRUE(e.contains("regrasps") && e.contains("commits")) << line;
    const std::string config = e["config"];
    regrasps[config] += e["regrasps"].get<int>();
    commits[config] += e["commits"].get<int>();
    EXPECT_LE(e["regrasps"].get<int>(), 2) << "max_regrasps";
    if (e["calls_by_trigger"].contains("after-grasp"))
      after_nos[config] += e["calls_by_trigger"]["after-grasp"]["nos"].get<int>();
    gripper_corrections[config] += e["calls_by_trigger"]["gripper"]["corrections"].get<int>();
  }
  EXPECT_EQ(n, 24) << "the two configurations and the two perturb ones it adds, 6 episodes each";
  // These seeds regrasp and commit (a fixed grid: the expert, the oracle, seeded disturbances).
  EXPECT_GE(regrasps["fpc+regrasp+perturb"], 1);
  EXPECT_LE(regrasps["fpc+regrasp+perturb"], after_nos["fpc+regrasp+perturb"]);
  EXPECT_GE(commits["fpc+commit+perturb"], 1);
  EXPECT_LE(commits["fpc+commit+perturb"], gripper_corrections["fpc+commit+perturb"]);
  for (const char* other : {"fpc+perturb", "no-supervisor+perturb"}) EXPECT_EQ(regrasps[other] + commits[other], 0);
  EXPECT_EQ(commits["fpc+regrasp+perturb"], 0);
  EXPECT_EQ(regrasps["fpc+commit+perturb"], 0);
  EXPECT_DOUBLE_EQ(regrasp["regrasps_per_episode"].get<double>(), regrasps["fpc+regrasp+perturb"] / 6.0);
  EXPECT_DOUBLE_EQ(commit["commits_per_episode"].get<double>(), commits["fpc+commit+perturb"] / 6.0);
  const std::string md = read_file((fs::path(o.out) / "results.md").string());
  EXPECT_NE(md.find("| Regrasps or commits / episode |"), std::string::npos) << md;
  // The header round trip: the same run is found done.
  o.skip_done = true;
  EXPECT_TRUE(run_eval(o).value("skipped", false));
  EXPECT_THROW(resolve_config("fpc+paper+regrasp", o), std::invalid_argument);
  EXPECT_THROW(resolve_config("fpc+commit+paper", o), std::invalid_argument);
  EXPECT_EQ(resolve_config("fpc+after-grasp+regrasp", o).controller.trigger.names,
            (std::vector<std::string>{"gripper", "after-grasp"}));
}

TEST(Taxonomy, RunEpisodeClassifiesTheEpisodeAtItsEnd) {
  // The expert's success has no class; a policy the safety layer holds never closes. Both read
  // from the sim's state by the environment the loop steps (SimEnv's observer).
  SimEnv good(worker().scene, worker().renderer, sim::TaskFamily::kStack, 11);
  auto expert = make_expert_policy(good, 16, 0.0, 11);
  const EpisodeLog ok = run_episode(good, *expert, nullptr, expert_config());
  ASSERT_TRUE(ok.outcome.success);
  ASSERT_TRUE(ok.outcome.reading);
  EXPECT_FALSE(ok.outcome.reading->failure);
  EXPECT_GE(ok.outcome.reading->facts.held_steps, sim::kHoldSteps);
  SimEnv held(worker().scene, worker().renderer, sim::TaskFamily::kPutIn, 11);
  NanPolicy nan;
  const EpisodeLog bad = run_episode(held, nan, nullptr, ControllerConfig{});
  ASSERT_TRUE(bad.outcome.reading);
  ASSERT_TRUE(bad.outcome.reading->failure);
  EXPECT_EQ(sim::to_string(*bad.outcome.reading->failure), "never closed");
  EXPECT_EQ(bad.outcome.reading->facts.first_close_step, -1);
}

TEST(Eval, WhatFailedTableAndOldRowsThatMergeAsNotClassified) {
  EvalOptions o;
  o.families = {sim::TaskFamily::kPickPlace};
  o.trials = 3;
  o.configs = {"no-supervisor"};
  o.policy = "expert";
  o.controller.fusion.method = FusionMethod::kLatest;
  o.out = (work() / "eval_taxonomy").string();
  o.sheets = 0;
  o.progress = false;
  const nlohmann::json r = run_eval(o);
  EXPECT_EQ(r["configs"]["no-supervisor"]["failures"]["failed"], 0);
  const std::string md = read_file((fs::path(o.out) / "results.md").string());
  EXPECT_NE(
      md.find("| Configuration | Failed | never closed | closed on nothing | wrong object | dropped | wrong place "
              "| knocked over | out of time, nearly met | other |"),
      std::string::npos)
      << md;
  EXPECT_NE(md.find("| no-supervisor | 0/3 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 0 |"), std::string::npos) << md;
  EXPECT_NE(md.find("the failure taxonomy's observer took"), std::string::npos) << md;
  std::vector<nlohmann::json> rows;
  {
    std::ifstream f(fs::path(o.out) / "episodes.jsonl");
    for (std::string line; std::getline(f, line);) rows.push_back(nlohmann::json::parse(line));
  }
  ASSERT_EQ(rows.size(), 3u);
  for (const auto& e : rows) {
    EXPECT_TRUE(e["failure"].is_null()) << e.dump();
    EXPECT_TRUE(e["failure_facts"]["first_close_step"].is_number_integer()) << e.dump();
  }
  // A failure of the taxonomy, and two rows of a log from before it (no failure fields), one failed.
  rows[0]["success"] = false;
  rows[0]["failure"] = "wrong place";
  for (int i : {1, 2}) {
    rows[i].erase("failure");
    rows[i].erase("failure_facts");
    rows[i].erase("env_ms_per_step");
  }
  rows[1]["success"] = false;
  auto write_rows = [&](const std::vector<nlohmann::json>& v) {
    std::string text;
    for (const auto& e : v) text += e.dump() + "\n";
    write_file_atomic((fs::path(o.out) / "episodes.jsonl").string(), text);
  };
  write_rows(rows);
  const std::string merged = (work() / "eval_taxonomy_merged").string();
  const nlohmann::json m = merge_eval({o.out}, merged);
  EXPECT_EQ(m["configs"]["no-supervisor"]["failures"]["failed"], 2);
  EXPECT_EQ(m["configs"]["no-supervisor"]["failures"]["classes"]["not classified"], 1);
  const std::string mmd = read_file((fs::path(merged) / "results.md").string());
  EXPECT_NE(mmd.find("| other | not classified |"), std::string::npos) << mmd;
  EXPECT_NE(mmd.find("| no-supervisor | 2/3 | 0 | 0 | 0 | 0 | 1 (50%) | 0 | 0 | 0 | 1 (50%) |"), std::string::npos)
      << mmd;
  const std::string html = read_file((fs::path(merged) / "report.html").string());
  EXPECT_NE(html.find("What failed (failed episodes, by class)"), std::string::npos);
  // A class the taxonomy does not have is refused, naming the line and the field.
  rows[0]["failure"] = "gremlins";
  write_rows(rows);
  try {
    merge_eval({o.out}, merged);
    ADD_FAILURE() << "merged a row of an unknown class";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("line 1: field 'failure'"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace fpc::runtime
