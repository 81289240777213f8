// The supervisor's language: parse per answer (goal <= 2 microseconds), render per delta, prompt.
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include "supervisor/answer.h"
#include "supervisor/prompt.h"

namespace {

const std::vector<std::string> kAnswers = {
    "Yes.",
    "No. Move up. Large. Move left. Small.",
    "No. Move down. Large. Rotate clockwise. Small.",
    "no.move forward..large\nMove RIGHT small. rotate counter-clockwise. Small.",
    "No, the gripper is too high. Move down. Small.",
};

void BM_ParseAnswer(benchmark::State& state) {
  const fpc::LanguageConfig config;
  const std::string& text = kAnswers[state.range(0)];
  for (auto _ : state) {
    fpc::ParseResult r = fpc::parse_answer(text, config);
    benchmark::DoNotOptimize(r);
  }
  state.SetLabel(text.substr(0, 40));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ParseAnswer)->DenseRange(0, 4);

void BM_RenderAnswer(benchmark::State& state) {
  const fpc::LanguageConfig config;
  const fpc::AxisDelta delta = {0.2, -0.05, 0.3, -0.02};
  for (auto _ : state) {
    std::string s = fpc::render_delta(delta, config);
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RenderAnswer);

void BM_BuildPrompt(benchmark::State& state) {
  const fpc::LanguageConfig config;
  for (auto _ : state) {
    std::string s = fpc::build_prompt("put the spoon on the towel", fpc::GripperEvent::kClose, config);
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_BuildPrompt);

}  // namespace

BENCHMARK_MAIN();
