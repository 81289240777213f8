#include "sim/episode.h"

#include "data/jpeg.h"

namespace fpc::sim {

std::vector<EpisodeJob> episode_jobs(const std::vector<TaskFamily>& families, int episodes, std::uint64_t seed) {
  std::vector<EpisodeJob> jobs;
  for (TaskFamily f : families)
    for (int i = 0; i < episodes; ++i) jobs.push_back({f, seed + static_cast<std::uint64_t>(i)});
  return jobs;
}

std::unique_ptr<SimWorker> make_sim_worker(int image_size) {
  const World& w = world();
  return std::unique_ptr<SimWorker>(new SimWorker{Scene(w), Renderer(w, image_size, image_size)});
}

EpisodeResult run_expert_episode(const EpisodeConfig& c, Scene& scene, Renderer* renderer) {
  EpisodeResult r;
  r.task = setup_task(scene, c.family, c.seed, c.variant);
  Expert expert(r.task, c.expert, c.seed);
  Perturber perturber(c.perturb, c.seed);
  const World& w = scene.world();
  Image image;
  int stop_at = r.task.max_steps;
  for (int t = 0; t < stop_at; ++t) {
    StepRecord s;
    if (renderer) {
      renderer->render(scene, w.camera_image0, image);
      s.image_0 = encode_jpeg(image.rgb.data(), image.width, image.height, c.jpeg_quality);
      if (c.keep_frames) r.frames.push_back(image);
      if (c.wrist_camera) {
        Image wrist;
        renderer->render(scene, w.camera_wrist, wrist);
        s.image_1 = encode_jpeg(wrist.rgb.data(), wrist.width, wrist.height, c.jpeg_quality);
      }
    }
    s.state = scene.state();
    const TaskGeometry geometry = task_geometry(scene, r.task);
    s.task_geometry = {geometry.grasp.x, geometry.grasp.y, geometry.grasp.z,
                       geometry.place.x, geometry.place.y, geometry.place.z};
    const Action executed = expert.act(scene);
    s.action = c.label_clean ? expert.clean_action() : executed;
    // Motion disturbance on the step before a gripper change: the change then happens off-pose.
    std::array<double, 3> offset;
    if (std::abs(executed.gripper() - scene.gripper_command()) > 0.5 && perturber.draw(offset)) {
      scene.offset_target(offset[0], offset[1], offset[2]);
      ++r.perturbations;
    }
    scene.step(executed);
    update_metrics(scene, r.task, t, r.metrics);
    s.reward = task_done(scene, r.task) ? 1.0f : 0.0f;
    s.is_first = t == 0;
    // The demonstration ends once the task is done and the expert has let go and backed off.
    if (r.metrics.success && expert.phase() == ExpertPhase::kDone && stop_at == r.task.max_steps)
      stop_at = std::min(stop_at, t + 1 + c.hold_steps);
    r.steps.push_back(std::move(s));
  }
  if (!r.steps.empty()) {
    r.steps.back().is_last = true;
    r.steps.back().is_terminal = r.metrics.success;
  }
  return r;
}

}  // namespace fpc::sim
