#include "runtime/rollout_failures.h"

#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "data/failure_dataset.h"
#include "data/failure_writer.h"
#include "data/jpeg.h"
#include "data/preview.h"
#include "runtime/policy_loader.h"
#include "runtime/sim_env.h"
#include "sim/episode.h"
#include "sim/failures.h"
#include "sim/oracle.h"

namespace fpc::runtime {

namespace fs = std::filesystem;

namespace {

struct Keyframe {
  int step = 0;
  GripperEvent event = GripperEvent::kClose;
  AxisDelta correction{};
  Answer answer;         // the label: Yes, or No with the oracle's correction
  std::string image;     // JPEG
  bool dropped = false;  // pose labels: a Large correction, not recorded
};

struct RolloutOut {
  sim::TaskInstance task;
  std::vector<Keyframe> keyframes;
  bool success = false;
};

// The labeller in the supervisor's seat: physics decides Yes or No, the oracle the correction; the
// rollout goes on with that answer. Pose labels record the pose rule in x, y and z instead.
class LabellingSupervisor final : public Supervisor {
 public:
  LabellingSupervisor(const SimEnv& env, const LanguageConfig& language, sim::FailureLabel label,
                      std::vector<Keyframe>& out)
      : env_(env), language_(language), label_(label), out_(out) {}
  SupervisorReply ask(const SupervisorQuery& q) override {
    Keyframe k;
    k.step = env_.steps();
    k.event = q.event;
    sim::Scene probe(env_.scene());
    k.correction = sim::oracle_correction(env_.scene(), env_.task(), q.event);
    if (!sim::gripper_change_succeeds(probe, env_.task(), q.event == GripperEvent::kClose)) {
      k.answer = classify_delta(k.correction, language_);
      k.answer.approve = false;
    }
    if (q.image) k.image = encode_jpeg(q.image->rgb.data(), q.image->width, q.image->height, 90);
    SupervisorReply reply{true, render_answer(k.answer, language_), {}};  // steered by physics
    if (label_ == sim::FailureLabel::kPose) {
      AxisDelta translation = k.correction;
      translation[static_cast<int>(Axis::kRz)] = 0;
      k.answer = classify_delta(translation, language_);
      for (const AxisClause& c : k.answer.axes) k.dropped = k.dropped || c.magnitude == Magnitude::kLarge;
    }
    out_.push_back(std::move(k));
    return reply;
  }

 private:
  const SimEnv& env_;
  LanguageConfig language_;
  sim::FailureLabel label_;
  std::vector<Keyframe>& out_;
};

}  // namespace

nlohmann::json generate_rollout_failures(const RolloutFailureOptions& o) {
  if (o.families.empty() || o.episodes < 1) throw std::invalid_argument("sim failures --policy: no episodes");
  if (o.out.empty()) throw std::invalid_argument("sim failures --policy: --out is required");
  if (o.controller.supervisor_camera != "image_0" && o.controller.supervisor_camera != "image_1")
    throw std::invalid_argument("sim failures --policy: --camera must be image_0 or wrist");
  if (o.policy.empty() || o.policy == "expert")
    throw std::invalid_argument("sim failures --policy: a model directory or TorchScript file");
  load_policy(o.policy, 1, {});  // a clear error, once, before the workers start
  const std::vector<sim::EpisodeJob> jobs = sim::episode_jobs(o.families, o.episodes, o.seed);
  const int n = static_cast<int>(jobs.size());
  struct Worker {
    std::unique_ptr<sim::SimWorker> sim;
    std::unique_ptr<learn::PolicyBackend> policy;
  };
  fs::create_directories(o.out);
  fs::remove(fs::path(o.out) / kFailureJsonl);
  FailureWriter writer(o.out, OutputFormat::kShareGpt, o.controller.prompt, o.controller.language, o.corrections);
  Progress progress("sim failures (policy rollouts)", "episodes", n);
  std::int64_t keyframes = 0, rollouts_succeeded = 0, dropped = 0;
  const std::string camera = o.controller.supervisor_camera == "image_1" ? "wrist" : o.controller.supervisor_camera;
  ordered_parallel(
      n, o.jobs,
      [&] {
        auto w = std::make_unique<Worker>();
        w->sim = sim::make_sim_worker(o.image_size);
        w->policy = load_policy(o.policy, 1, {});
        return w;
      },
      [&](std::unique_ptr<Worker>& w, int k) {
        const sim::EpisodeJob& job = jobs[static_cast<std::size_t>(k)];
        SimEnv env(w->sim->scene, w->sim->renderer, job.family, job.seed, o.variant);
        RolloutOut out;
        out.task = env.task();
        LabellingSupervisor labeller(env, o.controller.language, o.label, out.keyframes);
        ControllerConfig cc = o.controller;
        cc.seed = job.seed;
        const EpisodeLog log = run_episode(env, *w->policy, &labeller, cc);
        out.success = log.outcome.success;
        return out;
      },
      [&](int k, RolloutOut&& e) {
        const std::string file =
            "fpc rollout " + sim::to_string(e.task.family) + " seed " + std::to_string(e.task.seed);
        for (const Keyframe& l : e.keyframes) {
          if (l.dropped) {
            ++dropped;
            continue;
          }
          FailureRecord r;
          r.dataset = "fpc_rollout";
          r.split = "train";
          r.file = file;
          r.camera = camera;
          r.instruction = e.task.instruction;
          r.episode = k;
          r.step = r.keyframe = l.step;
          r.event = l.event;
          r.delta = l.correction;
          r.answer = l.answer;
          r.image = l.image;
          writer.add(r);
          ++keyframes;
        }
        rollouts_succeeded += e.success;
        progress.update(k + 1);
      });
  progress.finish();
  nlohmann::ordered_json stats;
  stats["inputs"] = {
      {{"kind", "policy rollouts"}, {"policy", o.policy}, {"episodes", n}, {"seed", o.seed}, {"variant", o.variant}}};
  nlohmann::ordered_json families = nlohmann::ordered_json::array();
  for (sim::TaskFamily f : o.families) families.push_back(sim::to_string(f));
  stats["families"] = families;
  stats["camera"] = canonical_camera(o.controller.supervisor_camera);
  stats["examples"] = o.controller.prompt.examples;
  stats["label"] = sim::to_string(o.label);
  stats["keyframes"] = keyframes;
  stats["dropped_large"] = dropped;
  stats["rollouts_succeeded"] = rollouts_succeeded;
  stats.update(writer.answer_stats());
  writer.finish(stats);
  write_failure_preview(o.out);
  return nlohmann::json::parse(stats.dump());
}

}  // namespace fpc::runtime
