// The MuJoCo tabletop suite: determinism, expert success, grasp stability, perturbation bounds,
// recording read back through fpc's RLDS reader and by an independent Python parser, the
// annotated failure data, and the failure taxonomy's classes reached in physics.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "data/example.h"
#include "data/failure_dataset.h"
#include "data/jpeg.h"
#include "data/rlds.h"
#include "data/tfrecord.h"
#include "sim/episode.h"
#include "sim/failures.h"
#include "sim/oracle.h"
#include "sim/recorder.h"
#include "sim/taxonomy.h"

namespace fpc::sim {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("fpc_sim_test_" + std::to_string(::getpid())) / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

TEST(Sim, SameSeedGivesIdenticalTrajectoriesAndImages) {
  const World& w = world();
  Scene a(w), b(w);
  Renderer renderer(w, 64, 64);
  EpisodeConfig c;
  c.family = TaskFamily::kStack;
  c.seed = 7;
  c.variant = true;
  c.expert.noise = 0.003;
  c.perturb = parse_perturb("0.01:0.1");
  const EpisodeResult r1 = run_expert_episode(c, a, &renderer);
  const EpisodeResult r2 = run_expert_episode(c, b, &renderer);
  ASSERT_EQ(r1.steps.size(), r2.steps.size());
  for (std::size_t t = 0; t < r1.steps.size(); ++t) {
    EXPECT_EQ(r1.steps[t].state, r2.steps[t].state) << t;
    EXPECT_EQ(r1.steps[t].action, r2.steps[t].action) << t;
    EXPECT_EQ(r1.steps[t].image_0, r2.steps[t].image_0) << t;
  }
  EXPECT_EQ(r1.task.instruction, r2.task.instruction);
  c.seed = 8;
  const EpisodeResult r3 = run_expert_episode(c, b, &renderer);
  EXPECT_NE(r3.steps[0].state, r1.steps[0].state);
}

TEST(Sim, DartRecordingLabelsTheCleanExpertActionWhileTheNoisyOneExecutes) {
  const World& w = world();
  Scene a(w), b(w);
  EpisodeConfig c;
  c.family = TaskFamily::kPickPlace;
  c.seed = 3;
  c.expert.noise = 0.01;
  c.expert.noise_in_contact = true;
  c.label_clean = true;
  const EpisodeResult clean = run_expert_episode(c, a, nullptr);
  c.label_clean = false;
  const EpisodeResult executed = run_expert_episode(c, b, nullptr);
  // The same noisy motion either way; only the recorded label differs.
  ASSERT_EQ(clean.steps.size(), executed.steps.size());
  int differ = 0;
  for (std::size_t t = 0; t < clean.steps.size(); ++t) {
    EXPECT_EQ(clean.steps[t].state, executed.steps[t].state) << t;
    const Action& l = clean.steps[t].action;
    // A clean label obeys the expert's step limits; a noisy one does not always.
    EXPECT_LE(std::sqrt(l[kDx] * l[kDx] + l[kDy] * l[kDy] + l[kDz] * l[kDz]), c.expert.max_step + 1e-9) << t;
    EXPECT_LE(std::abs(l[kDrz]), c.expert.max_yaw_step + 1e-9) << t;
    EXPECT_EQ(l.gripper(), executed.steps[t].action.gripper()) << t;
    differ += l != executed.steps[t].action;
  }
  EXPECT_EQ(differ, static_cast<int>(clean.steps.size()));
}

TEST(Sim, ExpertSucceedsOnEveryFamilyOver50Seeds) {
  Scene scene(world());
  for (TaskFamily f : all_task_families()) {
    int task = 0, grasp = 0;
    for (int seed = 0; seed < 50; ++seed) {
      EpisodeConfig c;
      c.family = f;
      c.seed = static_cast<std::uint64_t>(seed);
      const EpisodeResult r = run_expert_episode(c, scene, nullptr);
      task += r.metrics.success;
      grasp += r.metrics.grasped;
    }
    EXPECT_GE(task, 48) << to_string(f);  // >= 95%
    EXPECT_GE(grasp, 48) << to_string(f);
    std::printf("expert %-10s task %d/50 grasp %d/50\n", to_string(f).c_str(), task, grasp);
  }
}

TEST(Sim, ClosedGraspHoldsForFiveSecondsWhileMoving) {
  const World& w = world();
  Scene scene(w);
  const TaskInstance task = setup_task(scene, TaskFamily::kPickPlace, 3);
  Expert expert(task, ExpertConfig{}, 3);
  int t = 0;
  while (expert.phase() != ExpertPhase::kCarry && t++ < 80) scene.step(expert.act(scene));
  ASSERT_EQ(expert.phase(), ExpertPhase::kCarry);
  const int geom = w.block_geom[task.target_block], body = w.block_body[task.target_block];
  ASSERT_TRUE(scene.fingers_hold(geom));
  // 50 control steps = 5 s: circles, up and down, and a turn, gripper closed.
  for (int k = 0; k < 50; ++k) {
    Action a;
    a[kDx] = 0.02 * std::cos(k * 0.4);
    a[kDy] = 0.02 * std::sin(k * 0.4);
    a[kDz] = 0.01 * std::sin(k * 0.9);
    a[kDrz] = 0.05;
    a.gripper() = 1.0;
    scene.step(a);
    ASSERT_TRUE(scene.fingers_hold(geom)) << "dropped at step " << k;
  }
  EXPECT_GT(scene.body_pos(body)[2], task.target_rest_z + 0.05);
  EXPECT_NEAR(scene.time(), 0.3 + 0.1 * (t + 50), 1e-6);
}

TEST(Sim, OracleCorrectionPointsAtTheNextGripperPose) {
  const World& w = world();
  Scene scene(w);
  const TaskInstance task = setup_task(scene, TaskFamily::kPickPlace, 11);
  const TaskGeometry g = task_geometry(scene, task);
  const AxisDelta d = oracle_correction(scene, task, GripperEvent::kClose);
  const Pose h = scene.hand();
  EXPECT_NEAR(d[0], g.grasp.x - h.x, 1e-12);
  EXPECT_NEAR(d[2], g.grasp.z - h.z, 1e-12);
  EXPECT_LT(d[2], -0.1);  // the hand starts 22 cm up: "Move down. Large."
  EXPECT_FALSE(oracle_answer(scene, task, GripperEvent::kClose).approve);
  // Run the expert to its grasp: there the oracle approves.
  Expert expert(task, ExpertConfig{}, 11);
  for (int t = 0; t < 80 && expert.phase() != ExpertPhase::kClose; ++t) scene.step(expert.act(scene));
  ASSERT_EQ(expert.phase(), ExpertPhase::kClose);
  EXPECT_TRUE(oracle_answer(scene, task, GripperEvent::kClose).approve)
      << render_answer(oracle_answer(scene, task, GripperEvent::kClose), LanguageConfig{});
  // Displaced by 5 cm along +x, it says move backward.
  scene.offset_target(0.05, 0, 0);
  scene.step(Action{});
  const Answer a = oracle_answer(scene, task, GripperEvent::kClose);
  EXPECT_FALSE(a.approve);
  EXPECT_EQ(a.axes[0].sign, -1);
}

TEST(Sim, PerturbationMagnitudesStayInBounds) {
  for (bool vertical : {false, true}) {
    PerturbConfig c = parse_perturb("0.01:0.1");
    c.vertical = vertical;
    Perturber p(c, 42);
    std::array<double, 3> o;
    double lo = 1, hi = 0;
    for (int i = 0; i < 2000; ++i) {
      ASSERT_TRUE(p.draw(o));
      const double m = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
      lo = std::min(lo, m);
      hi = std::max(hi, m);
      if (!vertical) {
        EXPECT_EQ(o[2], 0.0);
      }
    }
    EXPECT_GE(lo, 0.01 - 1e-12);
    EXPECT_LE(hi, 0.1 + 1e-12);
    EXPECT_LT(lo, 0.012);
    EXPECT_GT(hi, 0.098);
  }
  EXPECT_THROW(parse_perturb("0.2:0.1"), std::invalid_argument);
  EXPECT_THROW(parse_perturb("x"), std::invalid_argument);
  EXPECT_FALSE(parse_perturb("0").enabled());
}

TEST(Sim, DisturbanceBeforeTheGraspMakesItFail) {
  Scene scene(world());
  int failed = 0;
  for (int seed = 0; seed < 10; ++seed) {
    EpisodeConfig c;
    c.family = TaskFamily::kPickPlace;
    c.seed = static_cast<std::uint64_t>(seed);
    c.perturb = parse_perturb("0.06:0.1");
    const EpisodeResult r = run_expert_episode(c, scene, nullptr);
    EXPECT_GE(r.perturbations, 1);
    failed += !r.metrics.success;
  }
  EXPECT_GE(failed, 5);  // a 6-10 cm offset at the grasp usually misses
}

// One episode of (family, seed) under the failure taxonomy's observer, driven step by step by the
// test (the expert, or variants of it), to the step limit or the task's success.
class TaxonomyRun {
 public:
  TaxonomyRun(TaskFamily family, std::uint64_t seed, ExpertConfig config = {})
      : task(setup_task(scene, family, seed)), expert(task, config, seed), observer(scene, task) {}
  void step(const Action& a) {
    scene.step(a);
    update_metrics(scene, task, t++, metrics);
    observer.observe(scene);
  }
  bool over() const { return metrics.success || t >= task.max_steps; }
  // A move of the commanded hand target by (dx, dy, dz), at most 1.5 cm a step, the gripper at g.
  void move(double dx, double dy, double dz, double g) {
    const int n = std::max(1, static_cast<int>(std::ceil(std::hypot(dx, dy, dz) / 0.015)));
    for (int k = 0; k < n && !over(); ++k) {
      Action a;
      a[kDx] = dx / n, a[kDy] = dy / n, a[kDz] = dz / n;
      a.gripper() = g;
      step(a);
    }
  }
  void hold_to_the_end(double g) {
    while (!over()) move(0, 0, 0, g);
  }
  FailureReading classify() const { return observer.classify(scene, metrics.success, t, task.max_steps, false); }

  Scene scene{world()};
  TaskInstance task;
  Expert expert;
  FailureObserver observer;
  TaskMetrics metrics;
  int t = 0;
};

std::string class_of(const FailureReading& r) { return r.failure ? to_string(*r.failure) : "none"; }

TEST(Taxonomy, TheExpertsSuccessesHaveNoClass) {
  for (TaskFamily f : all_task_families()) {
    TaxonomyRun run(f, 1);
    while (!run.over()) run.step(run.expert.act(run.scene));
    ASSERT_TRUE(run.metrics.success) << to_string(f);
    const FailureReading r = run.classify();
    EXPECT_FALSE(r.failure) << to_string(f) << ": " << class_of(r);
    EXPECT_GE(r.facts.first_close_step, 0) << to_string(f);
    EXPECT_GE(r.facts.held_steps, kHoldSteps) << to_string(f);
    EXPECT_EQ(r.facts.held_other, "") << to_string(f);
    EXPECT_EQ(r.facts.slip_step, -1) << to_string(f);
    EXPECT_EQ(r.facts.object, f == TaskFamily::kDrawer ? "drawer handle"
                                                       : block_color_name(run.scene, run.task.target_block) + " block");
    std::printf("%-10s observer %.5f ms a step over %d steps\n", to_string(f).c_str(), r.facts.observe_ms, run.t);
  }
}

TEST(Taxonomy, NeverClosedTheGripperForcedOpenOrTheEpisodeCutShort) {
  for (TaskFamily f : {TaskFamily::kPickPlace, TaskFamily::kDrawer}) {
    TaxonomyRun run(f, 2);
    while (!run.over()) {
      Action a = run.expert.act(run.scene);
      a.gripper() = 0;
      run.step(a);
    }
    const FailureReading r = run.classify();
    EXPECT_EQ(class_of(r), "never closed") << to_string(f);
    EXPECT_EQ(r.facts.first_close_step, -1);
  }
  TaxonomyRun cut(TaskFamily::kStack, 2);
  for (int t = 0; t < 5; ++t) cut.step(cut.expert.act(cut.scene));
  EXPECT_EQ(class_of(cut.observer.classify(cut.scene, false, cut.t, cut.task.max_steps, true)), "never closed");
}

TEST(Taxonomy, AClose10CmOverTheBlockClosesOnNothing) {
  ExpertConfig high;
  high.hover = 0.1;
  TaxonomyRun run(TaskFamily::kPickPlace, 3, high);
  while (run.expert.phase() == ExpertPhase::kApproach && !run.over()) run.step(run.expert.act(run.scene));
  run.hold_to_the_end(1.0);  // closes there, over the block
  const FailureReading r = run.classify();
  EXPECT_EQ(class_of(r), "closed on nothing");
  EXPECT_GE(r.facts.first_close_step, 0);
  EXPECT_EQ(r.facts.held_steps, 0);
}

TEST(Taxonomy, ThePlanForAnotherBlockIsTheWrongObject) {
  TaxonomyRun run(TaskFamily::kPickPlace, 4);
  ASSERT_FALSE(run.task.distractor_blocks.empty());
  TaskInstance other = run.task;
  other.target_block = run.task.distractor_blocks.front();
  Expert wrong(other, ExpertConfig{}, 4);
  while (!run.over()) run.step(wrong.act(run.scene));
  const FailureReading r = run.classify();
  EXPECT_EQ(class_of(r), "wrong object");
  EXPECT_EQ(r.facts.held_other, block_color_name(run.scene, other.target_block) + " block");
  EXPECT_EQ(r.facts.held_steps, 0);
}

TEST(Taxonomy, OpeningInMidAirIsTheWrongPlace) {
  // A scene whose plate lies 15 cm or more from the block: the block falls off the plate.
  std::uint64_t seed = 5;
  for (;; ++seed) {
    Scene probe(world());
    const TaskInstance task = setup_task(probe, TaskFamily::kPickPlace, seed);
    const GoalRegion g = goal_region(probe, task);
    const auto p = probe.body_pos(probe.world().block_body[task.target_block]);
    if (std::hypot(p[0] - g.x, p[1] - g.y) > 0.15) break;
  }
  TaxonomyRun run(TaskFamily::kPickPlace, seed);
  while (run.expert.phase() != ExpertPhase::kCarry && !run.over()) run.step(run.expert.act(run.scene));
  for (int k = 0; k < 3; ++k) run.step(run.expert.act(run.scene));  // carried a little way
  run.hold_to_the_end(0.0);
  const FailureReading r = run.classify();
  EXPECT_EQ(class_of(r), "wrong place") << "gap " << r.facts.goal_gap_m;
  EXPECT_GE(r.facts.placed_step, 0);
  EXPECT_EQ(r.facts.slip_step, -1);
  EXPECT_FALSE(r.facts.held_at_end);
}

TEST(Taxonomy, HeldOverThePlateAtTheStepLimitIsOutOfTimeNearlyMet) {
  TaxonomyRun run(TaskFamily::kPickPlace, 8);
  while (run.expert.phase() != ExpertPhase::kLower && !run.over()) run.step(run.expert.act(run.scene));
  run.hold_to_the_end(1.0);  // over the plate, never let go
  const FailureReading r = run.classify();
  EXPECT_EQ(class_of(r), "out of time, nearly met") << "gap " << r.facts.goal_gap_m;
  EXPECT_TRUE(r.facts.held_at_end);
  EXPECT_TRUE(r.facts.nearly_met);
  EXPECT_EQ(run.observer.classify(run.scene, false, run.t, run.task.max_steps, true).failure, FailureClass::kOther)
      << "stopped by the controller: not out of time";
}

TEST(Taxonomy, ASlipperyBlockLostFromTheClosedHandIsDropped) {
  TaxonomyRun run(TaskFamily::kPickPlace, 6);
  // The block's own friction rules its contacts (a higher priority), and it is nearly frictionless.
  const int geom = run.scene.world().block_geom[run.task.target_block];
  run.scene.model()->geom_priority[geom] = 5;
  run.scene.model()->geom_friction[3 * geom] = 0.02;
  while (!run.over()) run.step(run.expert.act(run.scene));
  const FailureReading r = run.classify();
  EXPECT_EQ(class_of(r), "dropped") << "held " << r.facts.held_steps;
  EXPECT_GE(r.facts.slip_step, 0);
}

TEST(Taxonomy, ABlockPushedAfterItsGraspIsKnockedOver) {
  // The expert grasps and opens where it stands; the open hand then goes up, 10 cm aside along its
  // fingers' travel, down, and back: one finger pushes the block (one finger: never a hold).
  TaxonomyRun run(TaskFamily::kPickPlace, 7);
  for (Action a = run.expert.act(run.scene); run.expert.phase() != ExpertPhase::kLift && !run.over();
       a = run.expert.act(run.scene))
    run.step(a);  // up to the lift, not into it: the block is held, not carried
  const double yaw = run.scene.hand().yaw;
  auto aside = [&](double d) { run.move(-std::sin(yaw) * d, std::cos(yaw) * d, 0, 0.0); };
  for (int k = 0; k < 3; ++k) run.move(0, 0, 0, 0.0);
  run.move(0, 0, 0.06, 0.0);
  aside(-0.1);
  run.move(0, 0, -0.06, 0.0);
  aside(0.1);
  run.move(0, 0, 0.06, 0.0);
  run.hold_to_the_end(0.0);
  const FailureReading r = run.classify();
  EXPECT_EQ(class_of(r), "knocked over") << "placed " << r.facts.placed_step << " slip " << r.facts.slip_step;
  EXPECT_EQ(r.facts.knocked, r.facts.object);
  EXPECT_GE(r.facts.held_steps, kHoldSteps);
}

TEST(Sim, RecordedDatasetReadsBackThroughFpcAndPython) {
  const fs::path out = temp_dir("record");
  RecordOptions o;
  o.families = all_task_families();
  o.episodes = 2;
  o.seed = 5;
  o.out = out.string();
  o.jobs = 2;
  o.image_size = 64;
  o.episodes_per_shard = 3;
  const auto summary = record_dataset(o);
  EXPECT_EQ(summary["episodes"], 8);
  for (const auto& [task, v] : summary["tasks"].items()) EXPECT_EQ(v["task_success"], 1.0) << task;

  const RldsInfo info = read_rlds_info(out.string());
  EXPECT_EQ(info.name, "fpc_sim");
  const RldsSplit& train = info.split("train");
  ASSERT_EQ(train.files.size(), 3u);  // 3 + 3 + 2 episodes
  EXPECT_EQ(train.episodes(), 8);
  ASSERT_NE(info.feature("steps/observation/image_0"), nullptr);
  EXPECT_EQ(info.feature("steps/observation/image_0")->shape, (std::vector<std::int64_t>{64, 64, 3}));
  const DatasetSpec spec = load_dataset_spec("fpc_sim");
  ExampleRecord ex;
  int episodes = 0;
  for (const auto& file : train.files) {
    TFRecordReader reader(file);
    std::string_view rec;
    while (reader.next(rec)) {
      ex.parse(rec, file);
      Episode ep;
      decode_rlds_episode(ex, spec, "image_0", true, ep);
      EXPECT_GT(ep.steps(), 10);
      EXPECT_FALSE(ep.instruction.empty());
      EXPECT_EQ(ex.int64s("episode_metadata/success")[0], 1);
      EXPECT_EQ(ex.int64s("steps/is_first")[0], 1);
      EXPECT_EQ(ex.int64s("steps/is_last").back(), 1);
      const RgbImage img = decode_jpeg(ep.images[0], "image_0");
      EXPECT_EQ(img.width, 64);
      ++episodes;
    }
  }
  EXPECT_EQ(episodes, 8);
  // The independent parser (python3-crc32c, python3-protobuf) on the first shard.
  const std::string cmd = std::string(FPC_PYTHON) + " " + FPC_SOURCE_DIR + "/tests/tfrecord_read.py " + train.files[0] +
                          " " + FPC_SOURCE_DIR + "/src/data/proto/example.proto > " + (out / "py.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const auto py = nlohmann::json::parse(read_file((out / "py.json").string()));
  ASSERT_EQ(py["records"].size(), 3u);
  const auto& f0 = py["records"][0]["features"];
  const std::size_t steps = f0["steps/is_first"].size();
  EXPECT_EQ(f0["steps/action"].size(), steps * 7);
  EXPECT_EQ(f0["steps/observation/state"].size(), steps * 7);
  EXPECT_EQ(f0["episode_metadata/task"][0], "pick_place");

  // gen-data takes it unchanged (spec guessed from the dataset name).
  GenDataOptions g;
  g.rlds_dir = out.string();
  g.out = (out.parent_path() / "vqa").string();  // beside the dataset: gen-data refuses an output inside its input
  const auto stats = generate_failure_dataset(g);
  EXPECT_EQ(stats["episodes_read"], 8);
  EXPECT_EQ(stats["keyframes"], 16);  // a close and an open per episode
}

TEST(Sim, FailureDataIsLabelledByOutcomeAndBalanced) {
  const fs::path out = temp_dir("failures");
  FailureOptions o;
  o.families = {TaskFamily::kPickPlace, TaskFamily::kDrawer};
  o.episodes = 6;
  o.out = out.string();
  o.image_size = 64;
  const auto s = generate_sim_failures(o);
  EXPECT_EQ(s["keyframes"], 24);
  EXPECT_EQ(s["nominal_but_failed"], 0);  // the expert's own keyframes all work
  const int yes = s["answers_yes"], no = s["answers_no"];
  EXPECT_EQ(yes + no, 24);
  EXPECT_GE(no, 8);
  EXPECT_GE(yes, 8);
  std::ifstream in(out / "fpc_failure.jsonl");
  int lines = 0;
  for (std::string line; std::getline(in, line); ++lines) {
    const auto r = nlohmann::json::parse(line);
    const std::string answer = r["messages"][1]["content"];
    ASSERT_TRUE(parse_answer(answer, LanguageConfig{}).ok) << answer;
    EXPECT_TRUE(fs::exists(out / r["images"][0].get<std::string>()));
    if (answer != "Yes.") {
      // The correction points back toward the nominal pose: the meta delta.
      const ParseResult p = parse_answer(answer, LanguageConfig{});
      const auto& d = r["meta"]["delta"];
      for (int i = 0; i < 4; ++i)
        if (p.answer.axes[i].present()) {
          EXPECT_EQ(p.answer.axes[i].sign, d[i].get<double>() > 0 ? 1 : -1);
        }
    }
  }
  EXPECT_EQ(lines, 24);
}

TEST(Sim, PoseLabelsSayNoWheneverTheHandIsOffTheExpertsPose) {
  // --label pose: the paper's generator rule, not physics. A displaced keyframe is No with its
  // correction whenever some axis is off by more than delta_small, even when the grasp would hold.
  const fs::path out = temp_dir("failures_pose");
  FailureOptions o;
  o.families = {TaskFamily::kPickPlace, TaskFamily::kPutIn};
  o.episodes = 6;
  o.out = out.string();
  o.image_size = 64;
  o.perturb = {0.01, 0.03};  // near misses the fingers mostly forgive
  o.perturb_fraction = 1.0;
  o.label = FailureLabel::kPose;
  const auto s = generate_sim_failures(o);
  EXPECT_EQ(s["label"], "pose");
  EXPECT_EQ(s["perturbed_keyframes"], 24);
  std::ifstream in(out / "fpc_failure.jsonl");
  int no = 0, off = 0;
  for (std::string line; std::getline(in, line);) {
    const auto r = nlohmann::json::parse(line);
    const ParseResult p = parse_answer(r["messages"][1]["content"].get<std::string>(), LanguageConfig{});
    ASSERT_TRUE(p.ok);
    const auto& d = r["meta"]["delta"];
    bool is_off = false;
    for (int i = 0; i < 4; ++i) is_off = is_off || std::abs(d[i].get<double>()) > LanguageConfig{}.delta_small;
    EXPECT_EQ(!p.answer.approve, is_off) << r.dump();
    no += !p.answer.approve;
    off += is_off;
  }
  EXPECT_EQ(no, off);
  EXPECT_GE(no, 12);
  // Physics forgives many of these offsets: labelled by outcome, the same frames say Yes more often.
  FailureOptions physics = o;
  physics.label = FailureLabel::kPhysics;
  physics.max_tries = 1;
  physics.out = temp_dir("failures_physics").string();
  const auto sp = generate_sim_failures(physics);
  EXPECT_GT(sp["answers_yes"].get<int>(), s["answers_yes"].get<int>());
}

TEST(Sim, WrongBlockRecordsShowTheHandOverAnotherBlockAndPointBack) {
  // --wrong-block: at a grasp the hand is moved over another block of the scene, as when the
  // policy takes the wrong one. Every other record stays as it was; the extra one is a No whose
  // correction spans the distance between the two blocks.
  auto read_lines = [](const fs::path& dir) {
    std::vector<nlohmann::json> rows;
    std::ifstream in(dir / "fpc_failure.jsonl");
    for (std::string line; std::getline(in, line);) rows.push_back(nlohmann::json::parse(line));
    return rows;
  };
  FailureOptions o;
  o.families = {TaskFamily::kStack, TaskFamily::kPutIn};
  o.episodes = 3;
  o.image_size = 64;
  o.label = FailureLabel::kPose;
  o.out = temp_dir("wrong_block_none").string();
  generate_sim_failures(o);
  const auto plain = read_lines(o.out);
  o.wrong_block_fraction = 1;
  o.out = temp_dir("wrong_block").string();
  const auto s = generate_sim_failures(o);
  const auto rows = read_lines(o.out);
  std::vector<nlohmann::json> usual, wrong;
  for (const auto& r : rows) (r["meta"].contains("variant") ? wrong : usual).push_back(r);
  EXPECT_EQ(usual, plain);
  EXPECT_EQ(s["wrong_block_records"], wrong.size());
  EXPECT_EQ(s["keyframes"], plain.size());  // the extra records are not more keyframes
  EXPECT_GE(wrong.size(), 3u);              // stack always has its base block; put_in has distractors
  Scene scene(world());
  for (const auto& r : wrong) {
    EXPECT_EQ(r["meta"]["variant"], "wrong_block");
    EXPECT_EQ(r["meta"]["event"], "close");
    EXPECT_TRUE(fs::exists(fs::path(o.out) / r["images"][0].get<std::string>()));
    const ParseResult p = parse_answer(r["messages"][1]["content"].get<std::string>(), LanguageConfig{});
    ASSERT_TRUE(p.ok);
    EXPECT_FALSE(p.answer.approve) << r.dump();
    // The scene of the record: the correction's length in xy is the distance from some other
    // block to the named one (the hand arrives within 1.5 cm of where it was sent).
    const std::string file = r["meta"]["file"];
    const TaskFamily family = parse_task_family(file.substr(8, file.find(' ', 8) - 8));
    const TaskInstance task = setup_task(scene, family, std::stoull(file.substr(file.rfind(' ') + 1)));
    const auto& d = r["meta"]["delta"];
    const double moved = std::hypot(d[0].get<double>(), d[1].get<double>());
    std::vector<int> others = task.distractor_blocks;
    if (task.goal_block >= 0) others.push_back(task.goal_block);
    double nearest = 1e9;
    const auto target = scene.body_pos(world().block_body[task.target_block]);
    for (int b : others) {
      const auto at = scene.body_pos(world().block_body[b]);
      nearest = std::min(nearest, std::abs(std::hypot(at[0] - target[0], at[1] - target[1]) - moved));
    }
    EXPECT_LT(nearest, 0.015) << r.dump();
  }
  // By physics, none of them lifts the named block.
  o.label = FailureLabel::kPhysics;
  o.out = temp_dir("wrong_block_physics").string();
  const auto sp = generate_sim_failures(o);
  EXPECT_EQ(sp["wrong_block_records"], s["wrong_block_records"]);
  EXPECT_EQ(sp["wrong_block_but_succeeded"], 0);
  o.wrong_block_fraction = 1.5;
  EXPECT_THROW(generate_sim_failures(o), std::invalid_argument);
}

}  // namespace
}  // namespace fpc::sim
