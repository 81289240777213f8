// The MuJoCo suite: physics steps/s (goal >= 10,000), one control step (0.1 s, 50 physics steps)
// plus a 128x128 render, per frame (goal >= 150 frames/s), and render alone.
#include <benchmark/benchmark.h>

#include "sim/renderer.h"
#include "sim/tasks.h"

namespace {

using namespace fpc::sim;

void BM_PhysicsStep(benchmark::State& state) {
  Scene scene(world());
  setup_task(scene, static_cast<TaskFamily>(state.range(0)), 1);
  for (auto _ : state) mj_step(scene.model(), scene.data());
  state.SetItemsProcessed(state.iterations());
  state.SetLabel(to_string(static_cast<TaskFamily>(state.range(0))));
}
BENCHMARK(BM_PhysicsStep)->DenseRange(0, 3);

void BM_ControlStepAndRender(benchmark::State& state) {
  const World& w = world();
  Scene scene(w);
  setup_task(scene, TaskFamily::kPickPlace, 1);
  Renderer renderer(w, 128, 128);
  Image image;
  fpc::Action hold;
  for (auto _ : state) {
    scene.step(hold);
    renderer.render(scene, w.camera_image0, image);
    benchmark::DoNotOptimize(image.rgb.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ControlStepAndRender)->Unit(benchmark::kMillisecond);

void BM_Render128(benchmark::State& state) {
  const World& w = world();
  Scene scene(w);
  setup_task(scene, TaskFamily::kPickPlace, 1);
  Renderer renderer(w, 128, 128);
  Image image;
  for (auto _ : state) renderer.render(scene, w.camera_image0, image);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Render128)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
