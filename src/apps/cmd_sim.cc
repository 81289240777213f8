// fpc sim record | render | failures: the MuJoCo tabletop suite from the command line.
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "apps/commands.h"
#include "core/atomic_file.h"
#include "data/failure_dataset.h"
#include "data/png.h"
#include "runtime/rollout_failures.h"
#include "sim/failures.h"
#include "sim/recorder.h"

namespace fpc::apps {

namespace {

std::vector<sim::TaskFamily> families_of(const std::string& task) {
  if (task == "all") return sim::all_task_families();
  return {sim::parse_task_family(task)};
}

void print_summary(const nlohmann::json& s) {
  for (const auto& [task, v] : s["tasks"].items()) {
    char line[200];
    std::snprintf(line, sizeof line, "  %-11s %4d episodes  task success %5.1f%%  grasp success %5.1f%%  %.0f steps\n",
                  task.c_str(), v["episodes"].get<int>(), 100 * v["task_success"].get<double>(),
                  100 * v["grasp_success"].get<double>(), v["mean_steps"].get<double>());
    std::cout << line;
  }
}

}  // namespace

void add_sim_command(CLI::App& app) {
  CLI::App* sim_cmd = app.add_subcommand("sim", "the MuJoCo tabletop task suite");
  sim_cmd->require_subcommand(1);

  struct RecordArgs {
    sim::RecordOptions o;
    std::string task = "all", perturb = "0", label = "clean";
    bool quiet = false;
  };
  auto r = std::make_shared<RecordArgs>();
  CLI::App* record = sim_cmd->add_subcommand("record", "record expert episodes as an RLDS dataset");
  record->add_option("--task", r->task, "pick_place, stack, put_in, drawer or all")->capture_default_str();
  record->add_option("--episodes", r->o.episodes, "episodes per task family")->capture_default_str();
  record->add_option("--seed", r->o.seed, "first seed (episode i uses seed + i)")->capture_default_str();
  record->add_option("--out", r->o.out, "output dataset directory")->required();
  record->add_flag("--variant", r->o.variant, "visual variants: lighting, table colour, camera jitter, distractors");
  record->add_option("--noise", r->o.noise, "expert action noise (std, metres)")->capture_default_str();
  record->add_option("--label", r->label, "with --noise, the recorded action: clean (DART) or executed")
      ->capture_default_str();
  record->add_flag("--noise-in-contact", r->o.noise_in_contact,
                   "noise in the contact phases too (default: approach, lift, carry and retreat only)");
  record->add_option("--perturb", r->perturb, "motion disturbance MIN:MAX metres before gripper changes (0: none)")
      ->capture_default_str();
  record->add_flag("--video", r->o.video, "also an MP4 per episode (videos/) and contact_sheet.png");
  record->add_option("--jobs", r->o.jobs, "parallel episodes")->capture_default_str();
  record->add_option("--size", r->o.image_size, "camera image size (square)")->capture_default_str();
  record
      ->add_option("--format", r->o.format,
                   "rlds (the Bridge shard's layout) or lerobot (LeRobot v3.0, AV1 video, as lerobot writes it)")
      ->capture_default_str();
  record->add_flag("--quiet", r->quiet, "print nothing on success");
  record->callback([r] {
    r->o.families = families_of(r->task);
    r->o.perturb = sim::parse_perturb(r->perturb);
    if (r->label != "clean" && r->label != "executed")
      throw std::invalid_argument("--label: expected clean or executed, got '" + r->label + "'");
    r->o.label_clean = r->label == "clean";
    const auto summary = sim::record_dataset(r->o);
    if (r->quiet) return;
    std::cout << "sim record: " << summary["episodes"] << " episodes -> " << r->o.out << "\n";
    print_summary(summary);
  });

  struct RenderArgs {
    std::string task = "pick_place", out, camera = "image_0";
    std::uint64_t seed = 0;
    int size = 256;
    bool variant = false;
  };
  auto v = std::make_shared<RenderArgs>();
  CLI::App* render = sim_cmd->add_subcommand("render", "render a task's initial scene to a PNG");
  render->add_option("--task", v->task, "pick_place, stack, put_in or drawer")->capture_default_str();
  render->add_option("--seed", v->seed, "scene seed")->capture_default_str();
  render->add_option("--out", v->out, "PNG path")->required();
  render->add_option("--camera", v->camera, "image_0, wrist or side")->capture_default_str();
  render->add_option("--size", v->size, "image size (square, <= 640)")->capture_default_str();
  render->add_flag("--variant", v->variant, "visual variant");
  render->callback([v] {
    const sim::World& w = sim::world();
    sim::Scene scene(w);
    const sim::TaskInstance task = sim::setup_task(scene, sim::parse_task_family(v->task), v->seed, v->variant);
    const int camera = v->camera == "wrist" ? w.camera_wrist : v->camera == "side" ? w.camera_side : w.camera_image0;
    if (v->camera != "wrist" && v->camera != "side" && v->camera != "image_0")
      throw std::invalid_argument("--camera: expected image_0, wrist or side");
    sim::Renderer renderer(w, v->size, v->size);
    sim::Image image;
    renderer.render(scene, camera, image);
    write_file_atomic(v->out, encode_png(image.rgb.data(), image.width, image.height));
    std::cout << task.instruction << " -> " << v->out << "\n";
  });

  struct FailureArgs {
    sim::FailureOptions o;
    std::string task = "all", perturb = "0.01:0.1", policy, label = "physics", large = "drop", steer;
    std::string triggers = "gripper";
    bool regrasp = false;
    bool no_examples = false, quiet = false;
    CLI::Option* seed = nullptr;
  };
  auto f = std::make_shared<FailureArgs>();
  CLI::App* failures =
      sim_cmd->add_subcommand("failures", "annotated failure data: perturbed keyframes labelled by their outcome");
  failures->add_option("--task", f->task, "pick_place, stack, put_in, drawer or all")->capture_default_str();
  failures->add_option("--episodes", f->o.episodes, "episodes per task family")->capture_default_str();
  f->seed = failures->add_option("--seed", f->o.seed, "first seed (with --policy: 300000)");
  failures->add_option("--policy", f->policy,
                       "label the keyframes of this policy's own closed-loop rollouts (a model directory) instead "
                       "of the expert's perturbed ones");
  failures->add_option("--out", f->o.out, "output directory (the gen-data record format)")->required();
  failures->add_option("--perturb", f->perturb, "offset magnitudes MIN:MAX metres")->capture_default_str();
  failures->add_option("--perturb-fraction", f->o.perturb_fraction, "fraction of keyframes perturbed")
      ->capture_default_str();
  failures
      ->add_option("--label", f->label,
                   "physics (the gripper change carried out: Yes when it works) or pose (the paper's "
                   "generator and the oracle: No whenever the hand is off the expert's pose by more than "
                   "delta_small; with --policy: in x, y and z, Large corrections left out)")
      ->check(CLI::IsMember({"physics", "pose"}))
      ->capture_default_str();
  failures
      ->add_option("--large", f->large,
                   "with --policy and --label pose, the keyframes with a Large correction kept: drop (none), "
                   "wrong-block (closes over a block other than the named one) or keep (all); after-grasp "
                   "records (physics labels) are kept whatever their correction")
      ->check(CLI::IsMember({"drop", "wrong-block", "keep"}))
      ->capture_default_str();
  failures->add_option("--steer", f->steer,
                       "with --policy: the rollouts go on with this supervisor model's answers (its own FPC "
                       "loop's keyframes, DAgger's next iteration) instead of the labels'");
  failures
      ->add_option("--triggers", f->triggers,
                   "with --policy: the triggers that ask, as fpc eval's --triggers (gripper, the paper's keyframes; "
                   "fpc's hesitation and after-grasp add records at their questions, named in meta.trigger; "
                   "after-grasp's labelled by physics, whether the grasp holds, under --label pose too)")
      ->capture_default_str();
  failures->add_flag("--regrasp", f->regrasp,
                     "with --policy and the after-grasp trigger: a No (the grasp failed) regrasps, as fpc eval "
                     "+regrasp, so later records are the states such a loop reaches");
  failures
      ->add_option("--wrong-block", f->o.wrong_block_fraction,
                   "expert keyframes: the fraction of grasps that get one more record, the hand over another "
                   "block than the named one (labelled like the rest; the correction points back)")
      ->capture_default_str();
  failures->add_flag("--variant", f->o.variant, "visual variants");
  failures
      ->add_option("--camera", f->o.camera,
                   "the view recorded: image_0 (third person), wrist, or views side by side (wrist+image_0)")
      ->capture_default_str();
  failures->add_flag("--no-examples", f->no_examples, "prompts without example samples");
  failures->add_flag("!--no-correction", f->o.corrections,
                     "answers Yes./No. only (the paper's \"w/o correction\" data)");
  failures->add_option("--jobs", f->o.jobs, "parallel episodes")->capture_default_str();
  failures->add_flag("--quiet", f->quiet, "print nothing on success");
  failures->callback([f] {
    f->o.families = families_of(f->task);
    f->o.perturb = sim::parse_perturb(f->perturb);
    f->o.prompt.examples = !f->no_examples;
    f->o.label = f->label == "pose" ? sim::FailureLabel::kPose : sim::FailureLabel::kPhysics;
    if (f->large != "drop" && (f->policy.empty() || f->o.label != sim::FailureLabel::kPose))
      throw std::invalid_argument("--large: only with --policy and --label pose");
    if (!f->steer.empty() && f->policy.empty()) throw std::invalid_argument("--steer: only with --policy");
    if ((f->triggers != "gripper" || f->regrasp) && f->policy.empty())
      throw std::invalid_argument("--triggers, --regrasp: only with --policy (the policy's own questions)");
    if (f->o.wrong_block_fraction != 0 && !f->policy.empty())
      throw std::invalid_argument("--wrong-block: only for the expert's keyframes (without --policy)");
    if (!f->policy.empty()) {
      runtime::RolloutFailureOptions r;
      r.steer_supervisor = f->steer;
      r.label = f->o.label;
      r.large = runtime::parse_large_corrections(f->large);
      r.families = f->o.families;
      r.episodes = f->o.episodes;
      if (f->seed->count() > 0) r.seed = f->o.seed;
      r.policy = f->policy;
      r.controller.prompt = f->o.prompt;
      r.controller.supervisor_camera =
          fpc::canonical_camera(f->o.camera);  // what the supervisor is shown (wrist: image_1)
      r.out = f->o.out;
      r.jobs = f->o.jobs;
      r.image_size = f->o.image_size;
      r.variant = f->o.variant;
      r.corrections = f->o.corrections;
      r.controller.trigger.names = parse_trigger_names(f->triggers);
      r.controller.regrasp = f->regrasp;
      const auto s = runtime::generate_rollout_failures(r);
      if (f->quiet) return;
      std::cout << "sim failures: " << s["retained_frames"] << " records (" << s["answers_yes"] << " Yes, "
                << s["answers_no"] << " No) from " << s["inputs"][0]["episodes"] << " rollouts of " << r.policy << " ("
                << s["rollouts_succeeded"] << " succeeded) -> " << f->o.out << "/fpc_failure.jsonl\n";
      return;
    }
    const auto s = sim::generate_sim_failures(f->o);
    if (f->quiet) return;
    std::cout << "sim failures: " << s["retained_frames"] << " records (" << s["answers_yes"] << " Yes, "
              << s["answers_no"] << " No) -> " << f->o.out << "/fpc_failure.jsonl\n";
  });
}

}  // namespace fpc::apps
