#include "runtime/rollout_failures.h"

#include <array>
#include <cmath>
#include <filesystem>
#include <map>
#include <stdexcept>

#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "data/failure_dataset.h"
#include "data/failure_writer.h"
#include "data/jpeg.h"
#include "data/preview.h"
#include "runtime/policy_loader.h"
#include "runtime/sim_env.h"
#include "runtime/supervisor_eval.h"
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
  Answer answer;             // the label: Yes, or No with the oracle's correction
  std::string image;         // JPEG
  std::string trigger;       // which trigger asked (gripper: the paper's keyframe)
  bool dropped = false;      // pose labels: a Large correction, not recorded
  bool wrong_block = false;  // a close over a block other than the named one
};

struct RolloutOut {
  sim::TaskInstance task;
  std::vector<Keyframe> keyframes;
  bool success = false;
};

// The labeller in the supervisor's seat: physics decides Yes or No, the oracle the correction; the
// rollout goes on with that answer, or with the steering supervisor's. Pose labels record the
// pose rule in x, y and z instead.
class LabellingSupervisor final : public Supervisor {
 public:
  LabellingSupervisor(const SimEnv& env, const LanguageConfig& language, sim::FailureLabel label,
                      RolloutFailureOptions::Large large, Supervisor* steer, std::vector<Keyframe>& out)
      : env_(env), language_(language), label_(label), large_(large), steer_(steer), out_(out) {}
  SupervisorReply ask(const SupervisorQuery& q) override {
    Keyframe k;
    k.step = env_.steps();
    k.event = q.event;
    k.trigger = q.trigger;
    sim::Scene probe(env_.scene());
    k.correction = sim::oracle_correction(env_.scene(), env_.task(), q.event);
    k.wrong_block = q.event == GripperEvent::kClose && env_.task().family != sim::TaskFamily::kDrawer &&
                    sim::nearest_block(env_.scene()) != env_.task().target_block;
    if (!sim::gripper_change_succeeds(probe, env_.task(), q.event == GripperEvent::kClose)) {
      k.answer = classify_delta(k.correction, language_);
      k.answer.approve = false;
    }
    if (q.image) k.image = encode_jpeg(q.image->rgb.data(), q.image->width, q.image->height, 90);
    SupervisorReply reply = steer_ ? steer_->ask(q) : SupervisorReply{true, render_answer(k.answer, language_), {}};
    if (label_ == sim::FailureLabel::kPose && q.trigger == "after-grasp") {
      // Whether a grasp holds is physics' to say (the pose rule would call an off-centre grasp
      // that holds a failure): the probe's Yes or No, a No's correction in x, y and z as below.
      if (!k.answer.approve) {
        AxisDelta translation = k.correction;
        translation[static_cast<int>(Axis::kRz)] = 0;
        k.answer = classify_delta(translation, language_);
        k.answer.approve = false;
      }
    } else if (label_ == sim::FailureLabel::kPose) {
      AxisDelta translation = k.correction;
      translation[static_cast<int>(Axis::kRz)] = 0;
      k.answer = classify_delta(translation, language_);
      bool large = false;
      for (const AxisClause& c : k.answer.axes) large = large || c.magnitude == Magnitude::kLarge;
      k.dropped = large && (large_ == RolloutFailureOptions::Large::kDrop ||
                            (large_ == RolloutFailureOptions::Large::kWrongBlock && !k.wrong_block));
    }
    out_.push_back(std::move(k));
    return reply;
  }

 private:
  const SimEnv& env_;
  LanguageConfig language_;
  sim::FailureLabel label_;
  RolloutFailureOptions::Large large_;
  Supervisor* steer_;  // null: steered by the physics label
  std::vector<Keyframe>& out_;
};

}  // namespace

RolloutFailureOptions::Large parse_large_corrections(const std::string& name) {
  if (name == "drop") return RolloutFailureOptions::Large::kDrop;
  if (name == "wrong-block") return RolloutFailureOptions::Large::kWrongBlock;
  if (name == "keep") return RolloutFailureOptions::Large::kKeep;
  throw std::invalid_argument("--large '" + name + "': expected drop, wrong-block or keep");
}

std::string to_string(RolloutFailureOptions::Large large) {
  switch (large) {
    case RolloutFailureOptions::Large::kDrop:
      return "drop";
    case RolloutFailureOptions::Large::kWrongBlock:
      return "wrong-block";
    case RolloutFailureOptions::Large::kKeep:
      return "keep";
  }
  return "?";
}

nlohmann::json generate_rollout_failures(const RolloutFailureOptions& o) {
  if (o.families.empty() || o.episodes < 1) throw std::invalid_argument("sim failures --policy: no episodes");
  if (o.out.empty()) throw std::invalid_argument("sim failures --policy: --out is required");
  for (const std::string& view : split_views(o.controller.supervisor_camera))
    if (view != "image_0" && view != "image_1")
      throw std::invalid_argument("sim failures --policy: --camera '" + o.controller.supervisor_camera +
                                  "': expected image_0 or wrist, or views joined by + (wrist+image_0)");
  if (o.policy.empty() || o.policy == "expert")
    throw std::invalid_argument("sim failures --policy: a model directory or TorchScript file");
  o.controller.validate();       // the triggers and regrasp, named by their options
  load_policy(o.policy, 1, {});  // a clear error, once, before the workers start
  if (!o.steer_supervisor.empty()) {
    make_embedded_supervisor(o.steer_supervisor, 1);
    const std::string trained = supervisor_model_camera(o.steer_supervisor);
    if (!trained.empty() && trained != o.controller.supervisor_camera)
      throw std::invalid_argument("sim failures --steer: '" + o.steer_supervisor + "' was trained on " + trained +
                                  " images, the rollouts show it " + o.controller.supervisor_camera +
                                  " (--camera); it would steer at chance");
  }
  const std::vector<sim::EpisodeJob> jobs = sim::episode_jobs(o.families, o.episodes, o.seed);
  const int n = static_cast<int>(jobs.size());
  struct Worker {
    std::unique_ptr<sim::SimWorker> sim;
    std::unique_ptr<learn::PolicyBackend> policy;
    std::unique_ptr<Supervisor> steer;
  };
  fs::create_directories(o.out);
  fs::remove(fs::path(o.out) / kFailureJsonl);
  FailureWriter writer(o.out, OutputFormat::kShareGpt, o.controller.prompt, o.controller.language, o.corrections);
  Progress progress("sim failures (policy rollouts)", "episodes", n);
  std::int64_t keyframes = 0, rollouts_succeeded = 0, dropped = 0, wrong_block = 0, wrong_block_no = 0;
  std::map<std::string, std::array<std::int64_t, 2>> by_trigger;  // records: Yes, No
  const std::string camera = o.controller.supervisor_camera == "image_1" ? "wrist" : o.controller.supervisor_camera;
  ordered_parallel(
      n, o.jobs,
      [&] {
        auto w = std::make_unique<Worker>();
        w->sim = sim::make_sim_worker(o.image_size);
        w->policy = load_policy(o.policy, 1, {});
        if (!o.steer_supervisor.empty()) w->steer = make_embedded_supervisor(o.steer_supervisor, 1);
        return w;
      },
      [&](std::unique_ptr<Worker>& w, int k) {
        const sim::EpisodeJob& job = jobs[static_cast<std::size_t>(k)];
        SimEnv env(w->sim->scene, w->sim->renderer, job.family, job.seed, o.variant);
        RolloutOut out;
        out.task = env.task();
        LabellingSupervisor labeller(env, o.controller.language, o.label, o.large, w->steer.get(), out.keyframes);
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
          if (l.wrong_block && l.trigger == "gripper") ++wrong_block;  // the paper's closes
          if (l.dropped) {
            ++dropped;
            continue;
          }
          if (l.wrong_block && l.trigger == "gripper" && !l.answer.approve) ++wrong_block_no;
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
          if (l.trigger != "gripper") r.trigger = l.trigger;  // the paper's keyframes as before
          writer.add(r);
          ++keyframes;
          ++by_trigger[l.trigger][l.answer.approve ? 0 : 1];
        }
        rollouts_succeeded += e.success;
        progress.update(k + 1);
      });
  progress.finish();
  nlohmann::ordered_json stats;
  stats["inputs"] = {{{"kind", "policy rollouts"},
                      {"policy", o.policy},
                      {"steered_by", o.steer_supervisor.empty() ? "label" : o.steer_supervisor},
                      {"episodes", n},
                      {"seed", o.seed},
                      {"variant", o.variant}}};
  nlohmann::ordered_json families = nlohmann::ordered_json::array();
  for (sim::TaskFamily f : o.families) families.push_back(sim::to_string(f));
  stats["families"] = families;
  stats["camera"] = canonical_camera(o.controller.supervisor_camera);
  stats["examples"] = o.controller.prompt.examples;
  stats["label"] = sim::to_string(o.label);
  stats["keyframes"] = keyframes;
  if (o.label == sim::FailureLabel::kPose) stats["large"] = to_string(o.large);
  stats["dropped_large"] = dropped;
  stats["wrong_block_keyframes"] = wrong_block;      // closes over another block, kept or not
  stats["wrong_block_no_records"] = wrong_block_no;  // of them, recorded with a No
  stats["rollouts_succeeded"] = rollouts_succeeded;
  const TriggerConfig& tc = o.controller.trigger;
  stats["triggers"] = tc.names;
  stats["regrasp"] = o.controller.regrasp;
  nlohmann::ordered_json per_trigger = nlohmann::ordered_json::object();
  for (const auto& [name, yes_no] : by_trigger) per_trigger[name] = {{"yes", yes_no[0]}, {"no", yes_no[1]}};
  stats["records_by_trigger"] = per_trigger;
  stats.update(writer.answer_stats());
  writer.finish(stats);
  write_failure_preview(o.out);
  return nlohmann::json::parse(stats.dump());
}

}  // namespace fpc::runtime
