#include "sim/recorder.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>

#include "core/atomic_file.h"
#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "data/lerobot_writer.h"
#include "data/proto/example.pb.h"
#include "data/rlds_writer.h"
#include "sim/video.h"

namespace fpc::sim {

namespace fs = std::filesystem;

nlohmann::json sim_features(int size, bool wrist, const std::string& encoding) {
  nlohmann::json obs = {
      {"image_0", tfds_image(size, size, "Third-person camera RGB observation.", encoding)},
      {"state", tfds_tensor({7}, "float32",
                            "End-effector pose in the base frame [x, y, z, roll, pitch, yaw] and gripper closure "
                            "(0 open, 1 closed).")}};
  if (wrist) obs["image_1"] = tfds_image(size, size, "Wrist camera RGB observation.", encoding);
  const nlohmann::json steps = {
      {"observation", tfds_dict(obs)},
      {"action", tfds_tensor({7}, "float32",
                             "End-effector delta [dx, dy, dz, drx, dry, drz] in the base frame (m, rad) and "
                             "absolute gripper command g (1 = closed).")},
      {"task_geometry",
       tfds_tensor({6}, "float32",
                   "Privileged simulator state, not an observation: the named target's grasp position [x, y, z] "
                   "and its place position [x, y, z] in the base frame (drawer: the handle, and the handle pulled "
                   "out). Read by fpc train policy --target-weight.")},
      {"language_instruction", tfds_text("Language instruction.")},
      {"is_first", tfds_scalar("bool", "True on first step of the episode.")},
      {"is_last", tfds_scalar("bool", "True on last step of the episode.")},
      {"is_terminal", tfds_scalar("bool", "True on the last step if the task succeeded.")},
      {"reward", tfds_scalar("float32", "1 while the task is accomplished, else 0.")},
      {"discount", tfds_scalar("float32", "Discount, always 1.")}};
  const nlohmann::json meta = {{"task", tfds_text("Task family.")},
                               {"seed", tfds_scalar("int64", "Scene seed.")},
                               {"variant", tfds_scalar("bool", "Visual variant (lighting, table, camera jitter).")},
                               {"success", tfds_scalar("bool", "Task success.")},
                               {"grasp_success", tfds_scalar("bool", "Grasp success.")},
                               {"perturbations", tfds_scalar("int64", "Motion disturbances applied.")},
                               {"episode_id", tfds_scalar("int64", "Episode index.")},
                               {"file_path", tfds_text("Where the episode came from.")}};
  return tfds_episode(steps, meta);
}

std::string serialize_episode(const EpisodeResult& e, int index) {
  tensorflow::Example ex;
  auto& f = *ex.mutable_features()->mutable_feature();
  auto* image0 = f["steps/observation/image_0"].mutable_bytes_list();
  auto* image1 =
      e.steps.empty() || e.steps[0].image_1.empty() ? nullptr : f["steps/observation/image_1"].mutable_bytes_list();
  auto* state = f["steps/observation/state"].mutable_float_list();
  auto* action = f["steps/action"].mutable_float_list();
  auto* geometry = f["steps/task_geometry"].mutable_float_list();
  auto* instruction = f["steps/language_instruction"].mutable_bytes_list();
  auto* first = f["steps/is_first"].mutable_int64_list();
  auto* last = f["steps/is_last"].mutable_int64_list();
  auto* terminal = f["steps/is_terminal"].mutable_int64_list();
  auto* reward = f["steps/reward"].mutable_float_list();
  auto* discount = f["steps/discount"].mutable_float_list();
  for (const StepRecord& s : e.steps) {
    image0->add_value(s.image_0);
    if (image1) image1->add_value(s.image_1);
    for (double v : s.state) state->add_value(static_cast<float>(v));
    for (double v : s.action.v) action->add_value(static_cast<float>(v));
    for (double v : s.task_geometry) geometry->add_value(static_cast<float>(v));
    instruction->add_value(e.task.instruction);
    first->add_value(s.is_first);
    last->add_value(s.is_last);
    terminal->add_value(s.is_terminal);
    reward->add_value(s.reward);
    discount->add_value(1.0f);
  }
  f["episode_metadata/task"].mutable_bytes_list()->add_value(to_string(e.task.family));
  f["episode_metadata/seed"].mutable_int64_list()->add_value(static_cast<std::int64_t>(e.task.seed));
  f["episode_metadata/variant"].mutable_int64_list()->add_value(e.task.variant);
  f["episode_metadata/success"].mutable_int64_list()->add_value(e.metrics.success);
  f["episode_metadata/grasp_success"].mutable_int64_list()->add_value(e.metrics.grasped);
  f["episode_metadata/perturbations"].mutable_int64_list()->add_value(e.perturbations);
  f["episode_metadata/episode_id"].mutable_int64_list()->add_value(index);
  f["episode_metadata/file_path"].mutable_bytes_list()->add_value("fpc sim " + to_string(e.task.family) + " seed " +
                                                                  std::to_string(e.task.seed));
  // Deterministic serialization: protobuf orders map entries by key instead of by hash (whose
  // seed varies), so the same episode always gives the same bytes.
  std::string bytes;
  {
    google::protobuf::io::StringOutputStream stream(&bytes);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    ex.SerializeToCodedStream(&coded);
  }
  return bytes;
}

nlohmann::json record_dataset(const RecordOptions& o) {
  if (o.families.empty()) throw std::invalid_argument("sim record: no task families");
  if (o.episodes < 1) throw std::invalid_argument("sim record: --episodes must be >= 1");
  const std::vector<EpisodeJob> jobs = episode_jobs(o.families, o.episodes, o.seed);
  const int n = static_cast<int>(jobs.size());

  struct Done {
    std::string example;
    TaskFamily family;
    bool success, grasped;
    int steps;
    std::vector<Image> frames;
    // format lerobot: the episode's rows and images
    std::string task;
    std::vector<std::vector<float>> states, actions;
    std::vector<std::vector<std::string>> images;
  };
  const bool lerobot = o.format == "lerobot";
  if (!lerobot && o.format != "rlds")
    throw std::invalid_argument("sim record: --format '" + o.format + "' (expected rlds or lerobot)");
  std::unique_ptr<RldsWriter> rlds;
  std::unique_ptr<LeRobotWriter> lerobot_writer;
  if (lerobot) {
    LeRobotWriteOptions lo;
    lo.dir = o.out;
    lo.fps = 10;
    lo.robot_type = "fpc_sim";
    lo.state_names = {"x", "y", "z", "roll", "pitch", "yaw", "gripper"};
    lo.action_names = {"dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"};
    lo.cameras.push_back({"observation.images.image_0", o.image_size, o.image_size});
    if (o.wrist_camera) lo.cameras.push_back({"observation.images.image_1", o.image_size, o.image_size});
    lerobot_writer = std::make_unique<LeRobotWriter>(lo);
  } else {
    rlds = std::make_unique<RldsWriter>(o.out, "fpc_sim", "train", n, o.episodes_per_shard);
  }
  // Where this run writes: the LeRobot writer's DIR.partial until it is renamed to DIR at the
  // end, so the videos and the summary arrive in DIR with the dataset.
  const fs::path dir = lerobot ? fs::path(lerobot_writer->partial_dir()) : fs::path(o.out);
  Progress progress("sim record", "episodes", n);
  std::map<TaskFamily, std::array<int, 4>> per_family;  // episodes, success, grasp, steps
  std::vector<Image> sheet_frames;
  ordered_parallel(
      n, o.jobs, [&] { return make_sim_worker(o.image_size); },
      [&](std::unique_ptr<SimWorker>& worker, int k) {
        EpisodeConfig c;
        c.family = jobs[k].family;
        c.seed = jobs[k].seed;
        c.variant = o.variant;
        c.expert.noise = o.noise;
        c.label_clean = o.label_clean;
        c.expert.noise_in_contact = o.noise_in_contact;
        c.perturb = o.perturb;
        c.wrist_camera = o.wrist_camera;
        c.keep_frames = o.video;
        EpisodeResult r = run_expert_episode(c, worker->scene, &worker->renderer);
        Done d{lerobot ? std::string() : serialize_episode(r, k),
               r.task.family,
               r.metrics.success,
               r.metrics.grasped,
               static_cast<int>(r.steps.size()),
               std::move(r.frames),
               {},
               {},
               {},
               {}};
        if (lerobot) {
          d.task = r.task.instruction;
          d.images.resize(o.wrist_camera ? 2 : 1);
          for (const StepRecord& s : r.steps) {
            d.states.emplace_back(s.state.begin(), s.state.end());
            d.actions.emplace_back(s.action.v.begin(), s.action.v.end());
            d.images[0].push_back(s.image_0);
            if (o.wrist_camera) d.images[1].push_back(s.image_1);
          }
        }
        return d;
      },
      [&](int k, Done&& d) {
        if (lerobot)
          lerobot_writer->add_episode(d.task, d.states, d.actions, d.images);
        else
          rlds->write(d.example);
        auto& pf = per_family[d.family];
        pf[0]++;
        pf[1] += d.success;
        pf[2] += d.grasped;
        pf[3] += d.steps;
        if (o.video) {
          char name[64];
          std::snprintf(name, sizeof name, "videos/ep%06d_%s.mp4", k, to_string(d.family).c_str());
          write_mp4((dir / name).string(), d.frames, 10);
          if (!d.frames.empty()) sheet_frames.push_back(d.frames[d.frames.size() / 2]);
        }
        progress.update(k + 1);
      });
  progress.finish();

  nlohmann::json summary = {{"episodes", n},
                            {"seed", o.seed},
                            {"variant", o.variant},
                            {"noise", o.noise},
                            {"label", o.label_clean ? "clean" : "executed"},
                            {"noise_phases", o.noise_in_contact ? "all" : "transit"},
                            {"perturb", {{"min", o.perturb.min}, {"max", o.perturb.max}}},
                            {"format", o.format}};
  for (const auto& [f, v] : per_family)
    summary["tasks"][to_string(f)] = {{"episodes", v[0]},
                                      {"task_success", static_cast<double>(v[1]) / v[0]},
                                      {"grasp_success", static_cast<double>(v[2]) / v[0]},
                                      {"mean_steps", static_cast<double>(v[3]) / v[0]}};
  write_file_atomic((dir / "fpc_sim_summary.json").string(), summary.dump(2) + "\n");
  if (o.video && !sheet_frames.empty()) write_contact_sheet((dir / "contact_sheet.png").string(), sheet_frames, 8);
  if (lerobot)
    lerobot_writer->finish();
  else
    rlds->finish(sim_features(o.image_size, o.wrist_camera),
                 "fpc MuJoCo tabletop suite, scripted expert demonstrations.");
  return summary;
}

}  // namespace fpc::sim
