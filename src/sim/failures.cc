#include "sim/failures.h"

#include <cmath>
#include <cstdlib>
#include <random>

#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "core/side_by_side.h"
#include "core/strings.h"
#include "data/failure_dataset.h"
#include "data/failure_writer.h"
#include "data/jpeg.h"
#include "data/preview.h"

namespace fpc::sim {

namespace {

// An action that keeps the gripper at g and moves the hand by (dx, dy, dz).
Action hold(double g, double dz = 0, double dx = 0, double dy = 0) {
  Action a;
  a[kDx] = dx;
  a[kDy] = dy;
  a[kDz] = dz;
  a.gripper() = g;
  return a;
}

struct Labelled {
  int step;
  GripperEvent event;
  AxisDelta correction;
  bool success, perturbed, wrong_block = false;
  std::string image;
};

// Moves the hand of `probe` by (dx, dy) over the table: up by `lift`, across, and down again, so
// that it passes above the blocks instead of pushing through them.
void move_across(Scene& probe, double dx, double dy, double lift = 0.06) {
  const double g = probe.gripper_command();
  probe.offset_target(0, 0, lift);
  for (int k = 0; k < 3; ++k) probe.step(hold(g));
  probe.offset_target(dx, dy, 0);
  for (int k = 0; k < 4; ++k) probe.step(hold(g));
  probe.offset_target(0, 0, -lift);
  for (int k = 0; k < 3; ++k) probe.step(hold(g));
}

struct EpisodeLabels {
  TaskInstance task;
  std::vector<Labelled> frames;
};

}  // namespace

bool gripper_change_succeeds(Scene& probe, const TaskInstance& task, bool close) {
  const World& w = probe.world();
  if (close) {
    const double drawer_before = probe.drawer_opening();
    for (int i = 0; i < 5; ++i) probe.step(hold(1.0));
    if (task.family == TaskFamily::kDrawer) {
      const TaskGeometry g = task_geometry(probe, task);
      for (int i = 0; i < 4; ++i) probe.step(hold(1.0, 0, 0.02 * g.pull_dir[0], 0.02 * g.pull_dir[1]));
      return probe.fingers_hold(w.handle_geom) && probe.drawer_opening() - drawer_before > 0.03;
    }
    for (int i = 0; i < 3; ++i) probe.step(hold(1.0, 0.025));
    const int b = task.target_block;
    return probe.fingers_hold(w.block_geom[b]) && probe.body_pos(w.block_body[b])[2] - task.target_rest_z >= 0.03;
  }
  for (int i = 0; i < 4; ++i) probe.step(hold(0.0));
  for (int i = 0; i < 3; ++i) probe.step(hold(0.0, 0.03));
  probe.settle(0.5);
  return task_done(probe, task);
}

namespace {

// The cameras' images side by side, left to right.
void render_views(Renderer& renderer, const Scene& scene, const std::vector<int>& cameras, Image& out) {
  if (cameras.size() == 1) return renderer.render(scene, cameras.front(), out);
  std::vector<Image> views(cameras.size());
  std::vector<const Image*> pointers;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    renderer.render(scene, cameras[i], views[i]);
    pointers.push_back(&views[i]);
  }
  side_by_side(pointers, out);
}

}  // namespace

nlohmann::json generate_sim_failures(const FailureOptions& o) {
  if (o.families.empty() || o.episodes < 1) throw std::invalid_argument("sim failures: no episodes");
  // One camera, or views side by side ("wrist+image_0").
  std::vector<int> cameras;
  const World& w = world();
  for (const std::string& view : split(canonical_camera(o.camera), '+')) {
    if (view != "image_0" && view != "image_1")
      throw std::invalid_argument("sim failures: --camera '" + o.camera +
                                  "': expected image_0 or wrist, or views joined by + (wrist+image_0)");
    cameras.push_back(view == "image_0" ? w.camera_image0 : w.camera_wrist);
  }
  if (!(o.perturb_fraction >= 0 && o.perturb_fraction <= 1))
    throw std::invalid_argument("sim failures: --perturb-fraction must be in [0, 1]");
  if (!(o.wrong_block_fraction >= 0 && o.wrong_block_fraction <= 1))
    throw std::invalid_argument("sim failures: --wrong-block must be in [0, 1]");
  const std::vector<EpisodeJob> jobs = episode_jobs(o.families, o.episodes, o.seed);
  const int n = static_cast<int>(jobs.size());
  const LanguageConfig language{};  // the records' answers, and the pose rule's thresholds

  auto run = [&](const EpisodeJob& job, Scene& scene, Renderer& renderer) {
    EpisodeLabels out;
    out.task = setup_task(scene, job.family, job.seed, o.variant);
    Expert expert(out.task, ExpertConfig{}, job.seed);
    Perturber perturber(o.perturb, job.seed + 1);
    std::mt19937_64 rng(job.seed * 31 + 7);
    std::uniform_real_distribution<double> u(0, 1);
    // The wrong-block records draw from their own stream, so the other records do not change.
    std::mt19937_64 wrong_rng(job.seed * 131 + 17);
    Image image;
    TaskMetrics metrics;
    int keyframe = 0;
    const bool by_pose = o.label == FailureLabel::kPose;
    // Labels `l` by the hand in `probe` against the nominal `scene`: its correction is the way back
    // to the nominal pose; success is the pose rule's verdict on it, or the gripper change's outcome.
    auto label = [&](Labelled& l, Scene& probe) {
      const Pose nominal = scene.hand(), at = probe.hand();
      l.correction = {nominal.x - at.x, nominal.y - at.y, nominal.z - at.z,
                      std::remainder(nominal.yaw - at.yaw, 2 * M_PI)};
      l.success = by_pose ? classify_delta(l.correction, language).approve
                          : gripper_change_succeeds(probe, out.task, l.event == GripperEvent::kClose);
    };
    const double phase = u(rng);
    for (int t = 0; t < out.task.max_steps; ++t) {
      const Action a = expert.act(scene);
      if (std::abs(a.gripper() - scene.gripper_command()) > 0.5) {
        // Which keyframes are displaced: spread evenly at the requested fraction, with a per-seed phase.
        const bool perturb =
            std::floor((keyframe + 1) * o.perturb_fraction + phase) > std::floor(keyframe * o.perturb_fraction + phase);
        ++keyframe;
        Labelled l;
        l.step = t;
        l.event = a.gripper() > scene.gripper_command() ? GripperEvent::kClose : GripperEvent::kOpen;
        l.perturbed = perturb;
        // Physics labels: a displaced keyframe should show a failure, so offsets are redrawn (up to
        // max_tries) until the gripper change fails; if none does, the last one is labelled by its
        // outcome. Pose labels: one offset, labelled by the displacement itself.
        for (int attempt = 0; attempt < (perturb && !by_pose ? o.max_tries : 1); ++attempt) {
          Scene probe(scene);
          std::array<double, 3> offset{0, 0, 0};
          if (perturb) perturber.draw(offset);
          probe.offset_target(offset[0], offset[1], offset[2]);
          for (int k = 0; k < 2; ++k) probe.step(hold(probe.gripper_command()));
          render_views(renderer, probe, cameras, image);
          label(l, probe);
          if (!perturb || !l.success) break;
        }
        l.image = encode_jpeg(image.rgb.data(), image.width, image.height, 90);
        const GripperEvent event = l.event;
        out.frames.push_back(std::move(l));
        std::vector<int> others;  // the blocks that are not the named one
        if (o.wrong_block_fraction > 0 && event == GripperEvent::kClose && out.task.target_block >= 0) {
          others = out.task.distractor_blocks;
          if (out.task.goal_block >= 0) others.push_back(out.task.goal_block);
        }
        if (!others.empty() && u(wrong_rng) < o.wrong_block_fraction) {
          const int other = others[std::uniform_int_distribution<std::size_t>(0, others.size() - 1)(wrong_rng)];
          const auto to = scene.body_pos(w.block_body[other]),
                     from = scene.body_pos(w.block_body[out.task.target_block]);
          Scene probe(scene);
          move_across(probe, to[0] - from[0], to[1] - from[1]);
          render_views(renderer, probe, cameras, image);
          Labelled wrong;
          wrong.step = t;
          wrong.event = event;
          wrong.perturbed = wrong.wrong_block = true;
          label(wrong, probe);
          wrong.image = encode_jpeg(image.rgb.data(), image.width, image.height, 90);
          out.frames.push_back(std::move(wrong));
        }
      }
      scene.step(a);
      update_metrics(scene, out.task, t, metrics);
      if (metrics.success && expert.phase() == ExpertPhase::kDone) break;
    }
    return out;
  };
  std::filesystem::create_directories(o.out);
  std::filesystem::remove(std::filesystem::path(o.out) / kFailureJsonl);
  FailureWriter writer(o.out, OutputFormat::kShareGpt, o.prompt, language, o.corrections);
  Progress progress("sim failures", "episodes", n);
  std::int64_t keyframes = 0, perturbed = 0, perturbed_yes = 0, nominal_no = 0, wrong_block = 0, wrong_block_yes = 0;
  ordered_parallel(
      n, o.jobs, [&] { return make_sim_worker(o.image_size); },
      [&](std::unique_ptr<SimWorker>& worker, int k) { return run(jobs[k], worker->scene, worker->renderer); },
      [&](int k, EpisodeLabels&& e) {
        const std::string file = "fpc sim " + to_string(e.task.family) + " seed " + std::to_string(e.task.seed);
        for (const Labelled& l : e.frames) {
          FailureRecord r;
          r.dataset = "fpc_sim";
          r.split = "train";
          r.file = file;
          r.camera = o.camera;
          r.instruction = e.task.instruction;
          r.episode = k;
          r.step = r.keyframe = l.step;
          r.event = l.event;
          r.delta = l.correction;
          if (l.success) {
            r.answer = Answer{};
          } else {
            r.answer = classify_delta(l.correction, writer.language());
            r.answer.approve = false;
          }
          r.image = l.image;
          if (l.wrong_block) r.variant = "wrong_block";
          writer.add(r);
          if (l.wrong_block) {  // a second record of a keyframe already counted
            ++wrong_block;
            wrong_block_yes += l.success;
            continue;
          }
          ++keyframes;
          perturbed += l.perturbed;
          perturbed_yes += l.perturbed && l.success;
          nominal_no += !l.perturbed && !l.success;
        }
        progress.update(k + 1);
      });
  progress.finish();
  nlohmann::ordered_json stats;
  stats["inputs"] = {{{"kind", "sim"}, {"episodes", n}, {"seed", o.seed}, {"variant", o.variant}}};
  nlohmann::ordered_json families = nlohmann::ordered_json::array();
  for (TaskFamily f : o.families) families.push_back(to_string(f));
  stats["families"] = families;
  stats["perturb"] = {{"min", o.perturb.min}, {"max", o.perturb.max}, {"fraction", o.perturb_fraction}};
  stats["label"] = to_string(o.label);
  stats["camera"] = canonical_camera(o.camera);
  stats["examples"] = o.prompt.examples;
  stats["keyframes"] = keyframes;
  stats["perturbed_keyframes"] = perturbed;
  stats["perturbed_but_succeeded"] = perturbed_yes;
  stats["nominal_but_failed"] = nominal_no;
  if (o.wrong_block_fraction > 0) {
    stats["wrong_block_fraction"] = o.wrong_block_fraction;
    stats["wrong_block_records"] = wrong_block;
    stats["wrong_block_but_succeeded"] = wrong_block_yes;
  }
  stats.update(writer.answer_stats());
  writer.finish(stats);
  write_failure_preview(o.out);
  return nlohmann::json::parse(stats.dump());
}

}  // namespace fpc::sim
