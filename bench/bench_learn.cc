// The embedded VLA: one chunk (batch 1, 16 x 7, 10 DDIM steps) per inference (goal <= 15 ms on
// 2 cores), and training steps/s at batch 32. The network is freshly initialised: the compute
// does not depend on the weights. Threads: FPC_THREADS or all cores (the runtime uses one:
// batch-1 inference is dispatch-bound, FPC_THREADS=1 measures what it gets).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <thread>

#include "learn/policy_model.h"

namespace {

using fpc::learn::PolicyConfig;
using fpc::learn::PolicyNet;

int threads() {
  const char* t = std::getenv("FPC_THREADS");
  return t ? std::atoi(t) : static_cast<int>(std::thread::hardware_concurrency());
}

// The shipped policy's shape: what `fpc train policy` builds with its default options.
PolicyConfig shipped_config() {
  PolicyConfig c = fpc::learn::policy_config(fpc::learn::TrainPolicyOptions{});
  c.vocab = 64;
  c.state_mean.assign(fpc::learn::kStateDim, 0.0);
  c.state_std.assign(fpc::learn::kStateDim, 1.0);
  return c;
}

void BM_PolicyChunkInference(benchmark::State& state) {
  torch::set_num_threads(threads());
  PolicyConfig c = shipped_config();
  c.sample_steps = static_cast<int>(state.range(0));
  PolicyNet net(c);
  net->eval();
  c10::InferenceMode inference;
  auto image = torch::rand({1, static_cast<int64_t>(c.cameras.size()), 3, c.image_size, c.image_size});
  auto words = torch::randint(3, 64, {1, c.max_words}, torch::kInt64);
  auto proprio = torch::randn({1, fpc::learn::kStateDim});
  auto gen = at::detail::createCPUGenerator(1);
  for (auto _ : state) benchmark::DoNotOptimize(net->sample(image, words, proprio, gen));
  state.SetLabel(std::to_string(c.sample_steps) + " DDIM steps, " + std::to_string(threads()) + " threads");
}
BENCHMARK(BM_PolicyChunkInference)->Arg(10)->Arg(5)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_PolicyTrainStep(benchmark::State& state) {
  torch::set_num_threads(threads());
  PolicyConfig c = shipped_config();
  c.patch = static_cast<int>(state.range(1));
  if (state.range(2) == 2) c.cameras = {"image_0", "image_1"};
  PolicyNet net(c);
  torch::optim::AdamW opt(net->parameters(), torch::optim::AdamWOptions(3e-4));
  const int B = static_cast<int>(state.range(0));
  auto image = torch::rand({B, static_cast<int64_t>(c.cameras.size()), 3, c.image_size, c.image_size});
  auto words = torch::randint(3, 64, {B, c.max_words}, torch::kInt64);
  auto proprio = torch::randn({B, fpc::learn::kStateDim});
  auto chunks = torch::rand({B, c.horizon, 7}) * 2 - 1;
  auto gen = at::detail::createCPUGenerator(1);
  for (auto _ : state) {
    auto loss = net->loss(image, words, proprio, chunks, gen);
    opt.zero_grad();
    loss.backward();
    opt.step();
  }
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("batch " + std::to_string(B) + ", patch " + std::to_string(c.patch) + ", " +
                 std::to_string(c.cameras.size()) + " camera(s)");
}
BENCHMARK(BM_PolicyTrainStep)
    ->Args({32, 24, 1})
    ->Args({32, 24, 2})
    ->Args({32, 12, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
