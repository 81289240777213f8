// The MuJoCo tabletop suite as a runtime environment, and the two backends that need its
// privileged state: the oracle supervisor (the ideal correction, an upper bound) and the scripted
// expert as a policy (for tests and sanity checks).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>

#include "learn/learn_api.h"
#include "runtime/env.h"
#include "runtime/supervisor_client.h"
#include "sim/expert.h"
#include "sim/perturbation.h"
#include "sim/renderer.h"
#include "sim/tasks.h"
#include "sim/taxonomy.h"
#include "supervisor/language.h"

namespace fpc::runtime {

class SimEnv final : public Env {
 public:
  // Sets up the task (family, seed) in `scene`; `perturb` disturbs the hand at keyframes.
  SimEnv(sim::Scene& scene, sim::Renderer& renderer, sim::TaskFamily family, std::uint64_t seed, bool variant = false,
         sim::PerturbConfig perturb = {0, 0});
  const std::string& instruction() const override { return task_.instruction; }
  int max_steps() const override { return task_.max_steps; }
  void observe(const std::vector<std::string>& cameras, Observation& out) override;
  void step(const Action& action) override;
  bool done() const override { return metrics_.success; }
  Outcome outcome() const override { return {metrics_.grasped, metrics_.success, reading_}; }
  // Classifies the episode (the failure taxonomy): outcome() carries the reading from then on.
  void end_episode(bool stopped) override;
  Workspace workspace() const override;
  std::array<double, 3> commanded_position() const override;
  bool disturb() override;

  const sim::Scene& scene() const { return scene_; }
  const sim::TaskInstance& task() const { return task_; }
  const sim::TaskMetrics& metrics() const { return metrics_; }
  const sim::FailureObserver& failure_observer() const { return observer_; }
  int steps() const { return t_; }  // steps taken so far

 private:
  sim::Scene& scene_;
  sim::Renderer& renderer_;
  sim::TaskInstance task_;
  sim::TaskMetrics metrics_;
  sim::FailureObserver observer_;  // every step, for the failure taxonomy
  std::optional<sim::FailureReading> reading_;
  sim::Perturber perturber_;
  int t_ = 0;
  sim::Image image_;
};

// The oracle: the privileged ideal correction rendered as answer text (it goes through the
// parser like any other backend's).
std::unique_ptr<Supervisor> make_oracle_supervisor(const SimEnv& env, const LanguageConfig& language);

// The scripted expert as a policy: its action repeated over the chunk (constant velocity).
std::unique_ptr<learn::PolicyBackend> make_expert_policy(const SimEnv& env, int horizon, double noise,
                                                         std::uint64_t seed);

}  // namespace fpc::runtime
