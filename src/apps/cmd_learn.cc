// fpc train policy | supervisor: the embedded models (libfpc_learn.so).
#include <cstdio>
#include <iostream>
#include <memory>

#include "apps/commands.h"
#include "learn/learn_api.h"

namespace fpc::apps {

void add_learn_commands(CLI::App& app) {
  CLI::App* train = app.add_subcommand("train", "train the embedded policy or supervisor (libtorch, CPU)");
  train->require_subcommand(1);

  auto p = std::make_shared<learn::TrainPolicyOptions>();
  CLI::App* policy =
      train->add_subcommand("policy", "train the diffusion VLA on RLDS, HDF5 (LIBERO) or LeRobot episodes");
  policy->add_option("--data", p->data, "RLDS dataset directories")->expected(1, -1);
  policy->add_option("--hdf5", p->hdf5, "HDF5 files (robomimic / LIBERO layout; spec default libero)")->expected(1, -1);
  policy->add_option("--lerobot", p->lerobot, "LeRobot dataset directories (spec default lerobot)")->expected(1, -1);
  policy->add_option("--out", p->out, "model directory")->required();
  policy->add_option("--steps", p->steps, "optimisation steps")->capture_default_str();
  policy->add_option("--batch", p->batch, "batch size")->capture_default_str();
  policy->add_option("--seed", p->seed, "seed")->capture_default_str();
  policy->add_option("--threads", p->threads, "torch threads (0: all cores)")->capture_default_str();
  policy->add_option("--lr", p->lr, "learning rate")->capture_default_str();
  policy
      ->add_option("--step-parts", p->step_parts,
                   "threads that split each step's batch, one intra-op thread each (0: one per thread, "
                   ">= 8 samples each; 1: intra-op threads only)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  policy->add_option("--spec", p->spec, "dataset spec (default: from the dataset name)");
  policy
      ->add_option("--cameras", p->cameras,
                   "cameras the policy sees (image_0 third person, image_1 wrist; HDF5 and LeRobot: through the "
                   "spec's cameras map, or the file's own key)")
      ->delimiter(',')
      ->capture_default_str();
  policy->add_flag("!--no-state", p->state, "no proprioceptive token (end-effector pose, last gripper command)");
  policy->add_flag("!--no-keypoints", p->keypoints, "no spatial-softmax / state shortcut into Z (the paper's Z alone)");
  policy->add_flag("!--no-film", p->film, "no instruction modulation (FiLM) of the conv encoder");
  policy
      ->add_option("--film-input", p->film_input,
                   "what FiLM reads: attention (learned queries over the positioned words), words (position by "
                   "position) or mean (bag of words)")
      ->capture_default_str()
      ->check(CLI::IsMember({"attention", "words", "mean"}));
  policy->add_option("--image-size", p->image_size, "network input side in pixels (camera images are resized)")
      ->capture_default_str()
      ->check(CLI::Range(16, 512));
  policy->add_option("--patch", p->patch, "vision token patch size (at 96 px, 24: 4 x 4 tokens per camera)")
      ->capture_default_str()
      ->check(CLI::Range(4, 128));
  policy->add_option("--repeats", p->repeats, "diffusion samples per cognition token and step (CogACT)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  policy->add_option("--checkpoint-every", p->checkpoint_every, "steps between checkpoints")->capture_default_str();
  policy->add_option("--aux-weight", p->aux_weight, "auxiliary chunk regression from Z (0: diffusion loss only)")
      ->capture_default_str();
  policy
      ->add_option("--target-weight", p->target_weight,
                   "weight of the target head: Z regresses the named target's grasp and place positions from the "
                   "hand (needs steps/task_geometry, which fpc sim record writes; 0: no head)")
      ->capture_default_str();
  policy->add_option("--prediction", p->prediction, "what the DiT predicts: epsilon (the paper) or sample (x0)")
      ->capture_default_str()
      ->check(CLI::IsMember({"epsilon", "sample"}));
  policy->add_flag("--resume", p->resume, "continue from the model directory's checkpoint");
  policy->callback([p] {
    learn::configure_training_allocator();
    const auto r = learn::learn_api().train_policy(*p);
    std::cout << "train policy: " << r["steps"] << " steps in " << r["wall_s"].get<double>() << " s, loss "
              << r["final_loss"] << "; held-out open-loop pose RMSE " << r["held_out_pose_rmse"]
              << ", gripper accuracy " << r["held_out_gripper_accuracy"] << " -> " << p->out << "\n";
  });

  auto s = std::make_shared<learn::TrainSupervisorOptions>();
  CLI::App* sup = train->add_subcommand("supervisor", "train the supervisor on gen-data / sim failures records");
  sup->add_option("--data", s->data, "VQA directories")->required()->expected(1, -1);
  sup->add_option("--out", s->out, "model directory")->required();
  sup->add_option("--steps", s->steps, "optimisation steps")->capture_default_str();
  sup->add_option("--batch", s->batch, "batch size")->capture_default_str();
  sup->add_option("--seed", s->seed, "seed")->capture_default_str();
  sup->add_option("--threads", s->threads, "torch threads (0: all cores)")->capture_default_str();
  sup->add_option("--lr", s->lr, "learning rate")->capture_default_str();
  sup->add_option("--word-input", s->word_input,
                  "the instruction's words: mean (a bag of words) or positions (slot by slot, so word order counts)")
      ->check(CLI::IsMember({"mean", "positions"}))
      ->capture_default_str();
  sup->add_option("--sample", s->sample, "how a batch draws records: uniform, or balanced (half Yes, half No records)")
      ->check(CLI::IsMember({"uniform", "balanced"}))
      ->capture_default_str();
  sup->add_option("--checkpoint-every", s->checkpoint_every, "steps between checkpoints")->capture_default_str();
  sup->add_flag("--resume", s->resume, "continue from the model directory's checkpoint");
  sup->callback([s] {
    const auto r = learn::learn_api().train_supervisor(*s);
    auto f3 = [](const nlohmann::json& x) {
      char b[32];
      std::snprintf(b, sizeof b, "%.3f", x.get<double>());
      return std::string(b);
    };
    std::cout << "train supervisor: " << r["records"] << " records, " << r["steps"] << " steps in "
              << r["wall_s"].get<double>() << " s, loss " << f3(r["final_loss"]) << " (mean of the last "
              << r["recent_steps"] << (r["recent_steps"] == 1 ? " step " : " steps ") << f3(r["recent_loss"])
              << "; the answers' frequencies alone give " << f3(r["frequency_loss"]) << ") -> " << s->out << "\n";
    if (r["answers"].get<int>() == 1)
      std::cerr << "train supervisor: warning: it has not learned: every record answers "
                << r["majority_answer"].get<std::string>()
                << ", so that answer is all there is to learn; a supervisor needs records of other answers (" << s->out
                << "/train_result.json says learned: false)\n";
    else if (!r["learned"].get<bool>())
      std::cerr << "train supervisor: warning: it has not learned: the mean loss of its last " << r["recent_steps"]
                << (r["recent_steps"] == 1 ? " step, " : " steps, ") << f3(r["recent_loss"])
                << ", is not below half of the " << f3(r["frequency_loss"])
                << " that knowing only how often each answer comes gives, so it reads the images and the "
                   "instruction no better than that (it may answer Yes always). Train again with another --seed, "
                   "more --steps or a lower --lr ("
                << s->out << "/train_result.json says learned: false)\n";
  });
}

}  // namespace fpc::apps
