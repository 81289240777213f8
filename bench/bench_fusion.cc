// Fusion per control step with N = H = 16 (goal <= 1 microsecond): push the new chunk into the
// history, gather a_t^(k), fuse. Random chunks, one stream per method; and at the chunk-length
// bounds of remote policies (H = 256, 4096).
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "fusion/fusion_stream.h"

namespace {

std::vector<std::vector<fpc::Action>> random_chunks(int count, int horizon) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<std::vector<fpc::Action>> chunks(count, std::vector<fpc::Action>(horizon));
  for (auto& chunk : chunks)
    for (auto& a : chunk) {
      for (int i = 0; i < fpc::kPoseDim; ++i) a[i] = noise(rng);
      a.gripper() = noise(rng) > 0 ? 1.0 : 0.0;
    }
  return chunks;
}

void BM_FusionStep(benchmark::State& state) {
  fpc::FusionConfig config;
  config.method = static_cast<fpc::FusionMethod>(state.range(0));
  config.history = 0;  // N = H: the longest history, the cost's upper bound (the default N is 4)
  const int horizon = static_cast<int>(state.range(1));
  const auto chunks = random_chunks(64, horizon);
  fpc::FusionStream stream(config, horizon);
  for (int i = 0; i < horizon; ++i) stream.step(chunks[i & 63]);  // full history
  std::size_t t = 0;
  for (auto _ : state) {
    fpc::Action a = stream.step(chunks[t++ & 63]);
    benchmark::DoNotOptimize(a);
  }
  state.SetLabel(std::string(fpc::to_string(config.method)));
  state.SetItemsProcessed(state.iterations());
}

void MethodsAtH16(benchmark::internal::Benchmark* b) {
  for (int m = 0; m <= static_cast<int>(fpc::FusionMethod::kAdaptive); ++m) b->Args({m, 16});
}

BENCHMARK(BM_FusionStep)->Apply(MethodsAtH16)->ArgNames({"method", "H"});
BENCHMARK(BM_FusionStep)->Args({0, 1})->Args({0, 4})->Args({0, 64})->ArgNames({"method", "H"});
// A remote policy's chunk may have up to its spec's max_rows (256 by default) and never more than
// kMaxChunkRows (4096) rows: what one step of fusion costs at those bounds (N = H).
BENCHMARK(BM_FusionStep)->Args({0, 256})->Args({0, 4096})->ArgNames({"method", "H"});

}  // namespace

BENCHMARK_MAIN();
