// The runtime's own overhead per control step (goal <= 50 us): the controller with a policy that
// returns a fixed 16 x 7 chunk, an environment without physics or cameras, and (for the keyframe
// variant) a supervisor that answers instantly, so what is timed is the loop itself: chunk
// history, dual-stream fusion, trigger, prompt, answer parsing, correction, safety, bookkeeping.
#include <benchmark/benchmark.h>

#include "runtime/controller.h"

namespace {

using namespace fpc;
using namespace fpc::runtime;

class FixedPolicy final : public learn::PolicyBackend {
 public:
  explicit FixedPolicy(bool toggling) : toggling_(toggling) {
    for (int k = 0; k < 16; ++k) {
      chunk_[k][0] = 0.01 * (k % 3);
      chunk_[k][1] = -0.005;
      chunk_[k][2] = 0.002 * k;
      chunk_[k][5] = 0.01;
    }
  }
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    std::vector<Action> c(chunk_.begin(), chunk_.end());
    // Every 8th call the gripper flips: a keyframe.
    if (toggling_ && (calls_++ / 8) % 2)
      for (auto& a : c) a.gripper() = 1;
    return c;
  }
  int horizon() const override { return 16; }
  std::vector<std::string> cameras() const override { return {}; }

 private:
  bool toggling_;
  int calls_ = 0;
  std::array<Action, 16> chunk_{};
};

class NullEnv final : public Env {
 public:
  explicit NullEnv(int steps) : steps_(steps) {}
  const std::string& instruction() const override { return instruction_; }
  int max_steps() const override { return steps_; }
  void observe(const std::vector<std::string>& cameras, Observation& out) override {
    out.images.resize(cameras.size());
    for (auto& f : out.images) f = {1, 1, {0, 0, 0}};
  }
  void step(const Action&) override {}
  Outcome outcome() const override { return {}; }
  std::array<double, 3> commanded_position() const override { return {0.5, 0, 0.2}; }

 private:
  int steps_;
  std::string instruction_ = "put the red block on the white plate";
};

class InstantSupervisor final : public Supervisor {
 public:
  SupervisorReply ask(const SupervisorQuery&) override { return {true, "No. Move left. Small. Move down. Large.", ""}; }
};

void BM_RuntimeStep(benchmark::State& state) {
  const bool keyframes = state.range(0) != 0;
  const int steps = 1000;
  ControllerConfig c;
  c.safety.debounce_steps = 0;
  InstantSupervisor supervisor;
  int keyframe_steps = 0;
  for (auto _ : state) {
    NullEnv env(steps);
    FixedPolicy policy(keyframes);
    EpisodeLog log = run_episode(env, policy, keyframes ? &supervisor : nullptr, c);
    keyframe_steps = log.keyframes;
    benchmark::DoNotOptimize(log.steps);
  }
  state.SetItemsProcessed(state.iterations() * steps);
  state.counters["s_per_step"] = benchmark::Counter(static_cast<double>(state.iterations()) * steps,
                                                    benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.SetLabel(keyframes ? std::to_string(keyframe_steps) + " keyframes per 1000 steps" : "no keyframes");
}
BENCHMARK(BM_RuntimeStep)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
