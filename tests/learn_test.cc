// The embedded models: training reduces the loss, save/load round-trips, DDIM is deterministic
// per seed, normalisation round-trips, the supervisor's text always parses, TorchScript loads.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "data/example.h"
#include "data/failure_writer.h"
#include "data/jpeg.h"
#include "data/tfrecord.h"
#include "learn/learn_functions.h"
#include "learn/normalizer.h"
#include "learn/policy_model.h"
#include "learn/tokenizer.h"
#include "sim/failures.h"
#include "sim/recorder.h"
#include "sim/tasks.h"
#include "supervisor/answer.h"
#include "supervisor/prompt.h"

namespace fpc::learn {
namespace {

namespace fs = std::filesystem;

const fs::path& work() {
  static const fs::path p = [] {
    const fs::path d = fs::temp_directory_path() / ("fpc_learn_test_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
  }();
  return p;
}

// A tiny recorded dataset and a briefly trained policy, shared by the tests of one process.
const fs::path& tiny_dataset() {
  static const fs::path dir = [] {
    sim::RecordOptions r;
    r.families = {sim::TaskFamily::kPickPlace, sim::TaskFamily::kDrawer};
    r.episodes = 2;
    r.out = (work() / "rlds").string();
    r.image_size = 64;
    r.wrist_camera = true;
    sim::record_dataset(r);
    return fs::path(r.out);
  }();
  return dir;
}

const fs::path& tiny_policy() {
  static const fs::path model = [] {
    TrainPolicyOptions o;
    o.data = {tiny_dataset().string()};
    o.out = (work() / "policy").string();
    o.steps = 60;
    o.batch = 8;
    o.checkpoint_every = 30;
    o.holdout = 0.25;
    o.threads = 1;  // ctest runs tests side by side: one thread each avoids oversubscription
    train_policy(o);
    return fs::path(o.out);
  }();
  return model;
}

std::vector<double> losses(const fs::path& log) {
  std::ifstream in(log);
  std::vector<double> v;
  for (std::string line; std::getline(in, line);) v.push_back(nlohmann::json::parse(line)["loss"]);
  return v;
}

std::vector<std::uint8_t> test_image(int size, int seed) {
  std::vector<std::uint8_t> img(static_cast<std::size_t>(size) * size * 3);
  unsigned s = static_cast<unsigned>(seed) * 2654435761u + 1;
  for (auto& p : img) p = static_cast<std::uint8_t>((s = s * 1103515245u + 12345u) >> 24);
  return img;
}

// One chunk from a trained policy directory, on a random 64 px wrist image.
std::vector<Action> predict_once(const std::string& dir, int image_seed) {
  auto policy = load_policy(dir, 1);
  const auto wrist = test_image(64, image_seed);
  PolicyObservation obs;
  obs.images = {wrist.data()};
  obs.width = obs.height = 64;
  obs.pose = {0.5, 0.0, 0.2, 0.0};
  obs.instruction = "put the red block on the white plate";
  return policy->predict(obs, 1);
}

TEST(Learn, PolicyTrainingReducesTheLoss) {
  const auto l = losses(tiny_policy() / "train_log.jsonl");
  ASSERT_EQ(l.size(), 60u);
  double first = 0, last = 0;
  for (int i = 0; i < 15; ++i) first += l[i], last += l[l.size() - 1 - i];
  EXPECT_LT(last, first * 0.8) << "first 15 " << first / 15 << ", last 15 " << last / 15;
  for (const char* f : {"model.pt", "config.json", "dataset_statistics.json", "tokenizer.json", "train_log.jsonl"})
    EXPECT_TRUE(fs::exists(tiny_policy() / f)) << f;
  // Every row counts the process's minor page faults so far (what bench/train_step.sh reads).
  std::ifstream log(tiny_policy() / "train_log.jsonl");
  std::int64_t faults = 0;
  for (std::string line; std::getline(log, line);) {
    const std::int64_t now = nlohmann::json::parse(line).at("minor_faults");
    EXPECT_GE(now, faults);
    EXPECT_GT(now, 0);
    faults = now;
  }
  const auto config = nlohmann::json::parse(read_file((tiny_policy() / "config.json").string()));
  EXPECT_EQ(config["model"]["horizon"], 16);
  EXPECT_EQ(config["train"]["steps"], 60);
  EXPECT_EQ(config["model"]["film"], true);
  EXPECT_EQ(config["model"]["film_input"], "attention");
  EXPECT_EQ(config["model"]["repeats"], 2);
  // FiLM starts as the identity (zero weights) and must have been trained through the encoder.
  PolicyNet net(PolicyConfig::from_json(config["model"]));
  torch::load(net, (tiny_policy() / "model.pt").string());
  EXPECT_GT(net->named_parameters()["film.weight"].abs().sum().item<double>(), 0.0);
}

// FiLM's readers: the mean of the word embeddings cannot tell "stack the red block on the green
// block" from "stack the green block on the red block"; the attention reader (learned queries
// over the words and their positions) and the positional "words" reader can.
TEST(Learn, FilmAttentionReadsWordOrderWhereTheMeanCannot) {
  torch::manual_seed(3);
  const auto words = [](std::vector<int64_t> ids) {
    ids.resize(16, 0);
    return torch::tensor(ids).unsqueeze(0);
  };
  // stack the red block on the green block / ... green ... red ...
  const auto forward = words({3, 4, 5, 6, 7, 4, 8, 6}), reverse = words({3, 4, 8, 6, 7, 4, 5, 6});
  for (const std::string input : {"mean", "attention", "words"}) {
    PolicyConfig c;
    c.vocab = 12;
    c.film = true;
    c.film_input = input;
    PolicyNet net(c);
    torch::NoGradGuard no_grad;
    auto named = net->named_parameters();
    named["film.weight"].normal_(0, 0.5);  // zero at initialisation: the identity for any input
    if (input == "attention") named["film_queries"].normal_(0, 1);
    const double diff = (net->film_modulation(forward) - net->film_modulation(reverse)).abs().max().item<double>();
    if (input == "mean")
      EXPECT_LT(diff, 1e-5) << input;
    else
      EXPECT_GT(diff, 1e-3) << input;
  }
}

// The VLM sequence carries the words only up to the batch's longest instruction; padding is
// masked, so an instruction's cognition token is the same alone as beside a longer one.
TEST(Learn, CognitionIgnoresPaddingWhateverTheBatch) {
  torch::manual_seed(4);
  PolicyConfig c;
  c.vocab = 12;
  c.film = true;
  c.film_input = "attention";
  c.state = true;
  c.keypoints = true;
  c.state_mean.assign(kStateDim, 0.0);
  c.state_std.assign(kStateDim, 1.0);
  c.cameras = {"image_1"};
  PolicyNet net(c);
  net->eval();
  torch::NoGradGuard no_grad;
  net->named_parameters()["film.weight"].normal_(0, 0.5);
  auto images = torch::rand({2, 1, 3, 96, 96});
  auto state = torch::randn({2, kStateDim});
  auto words = torch::zeros({2, 16}, torch::kInt64);
  words[0].narrow(0, 0, 8).copy_(torch::tensor({3, 4, 5, 6, 7, 4, 8, 6}));
  words[1].narrow(0, 0, 3).copy_(torch::tensor({9, 4, 10}));
  const auto both = net->cognition(images, words, state);
  const auto alone = net->cognition(images.narrow(0, 1, 1), words.narrow(0, 1, 1), state.narrow(0, 1, 1));
  EXPECT_LT((both[1] - alone[0]).abs().max().item<double>(), 1e-5);
  // And the words do matter: another instruction gives another Z.
  auto other = words.narrow(0, 1, 1).clone();
  other[0][2] = 11;
  const auto changed = net->cognition(images.narrow(0, 1, 1), other, state.narrow(0, 1, 1));
  EXPECT_GT((changed[0] - alone[0]).abs().max().item<double>(), 1e-4);
}

TEST(Learn, PolicyWithAttentionFilmTrainsSavesAndLoads) {
  TrainPolicyOptions o;
  o.data = {tiny_dataset().string()};
  o.out = (work() / "policy_attention").string();
  o.steps = 30;
  o.batch = 8;
  o.checkpoint_every = 30;
  o.holdout = 0.25;
  o.threads = 1;
  o.film_input = "attention";
  train_policy(o);
  const auto config = nlohmann::json::parse(read_file((fs::path(o.out) / "config.json").string()));
  EXPECT_EQ(config["model"]["film_input"], "attention");
  PolicyNet net(PolicyConfig::from_json(config["model"]));
  torch::load(net, (fs::path(o.out) / "model.pt").string());
  auto named = net->named_parameters();
  EXPECT_GT(named["film.weight"].abs().sum().item<double>(), 0.0);
  ASSERT_TRUE(named.contains("film_queries"));
  EXPECT_EQ(named["film_queries"].size(0), kFilmQueries);
  EXPECT_EQ(predict_once(o.out, 5).size(), 16u);
}

// The target head: fpc sim record writes the named target's grasp and place positions per step
// (privileged, steps/task_geometry), and --target-weight trains a head on Z to find them from
// the hand. It must learn (its held-out error falls below an untrained head's), leave inference
// as it was, and refuse a dataset without the field, naming it.
TEST(Learn, TargetHeadLearnsWhereTheNamedTargetIs) {
  // The first recorded episode (pick_place, seed 0): step 0's geometry is task_geometry's.
  ExampleRecord ex;
  TFRecordReader reader((tiny_dataset() / "fpc_sim-train.tfrecord-00000-of-00001").string());
  std::string_view rec;
  ASSERT_TRUE(reader.next(rec));
  ex.parse(rec, "record 0");
  const auto geometry = ex.floats("steps/task_geometry");
  ASSERT_EQ(geometry.size(), ex.floats("steps/observation/state").size() / 7 * 6);
  sim::Scene scene(sim::world());
  const sim::TaskInstance task = sim::setup_task(scene, sim::TaskFamily::kPickPlace, 0);
  const sim::TaskGeometry g = sim::task_geometry(scene, task);
  const double expected[6] = {g.grasp.x, g.grasp.y, g.grasp.z, g.place.x, g.place.y, g.place.z};
  for (int d = 0; d < 6; ++d) EXPECT_NEAR(geometry[d], expected[d], 1e-6) << d;

  auto train = [](const std::string& name, int steps) {
    TrainPolicyOptions o;
    o.data = {tiny_dataset().string()};
    o.out = (work() / name).string();
    o.steps = steps;
    o.batch = 8;
    o.checkpoint_every = 1000;
    o.holdout = 0.25;
    o.threads = 1;
    o.target_weight = 1.0;
    return train_policy(o);
  };
  const auto untrained = train("policy_target0", 1), trained = train("policy_target", 80);
  ASSERT_TRUE(trained.contains("held_out_target_grasp_rmse"));
  EXPECT_LT(trained["held_out_target_grasp_rmse"].get<double>(),
            0.7 * untrained["held_out_target_grasp_rmse"].get<double>());
  EXPECT_LT(trained["held_out_target_place_rmse"].get<double>(),
            0.7 * untrained["held_out_target_place_rmse"].get<double>());
  const auto config = nlohmann::json::parse(read_file((work() / "policy_target" / "config.json").string()));
  EXPECT_EQ(config["model"]["target_weight"], 1.0);
  PolicyNet net(PolicyConfig::from_json(config["model"]));
  torch::load(net, (work() / "policy_target" / "model.pt").string());
  EXPECT_TRUE(net->named_parameters().contains("target_head.weight"));
  // Inference is the policy's as before: a chunk.
  EXPECT_EQ(predict_once((work() / "policy_target").string(), 6).size(), 16u);

  // A dataset without the field (the Bridge shard) is refused, naming the record and the field.
  TrainPolicyOptions bridge;
  bridge.data = {std::string(FPC_SOURCE_DIR) + "/data/rlds/bridge_dataset/1.0.0"};
  bridge.cameras = {"image_0"};
  bridge.out = (work() / "policy_target_bridge").string();
  bridge.steps = 1;
  bridge.threads = 1;
  bridge.target_weight = 1.0;
  try {
    train_policy(bridge);
    ADD_FAILURE() << "trained on a dataset without steps/task_geometry";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("steps/task_geometry"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("record 0"), std::string::npos) << e.what();
  }
  bridge.target_weight = -1;
  EXPECT_THROW(train_policy(bridge), std::invalid_argument);
}

// The batch split over two threads (data parallel): each part draws from its own generator and
// two gradients add up the same in either order, so two runs give the same losses step by step.
TEST(Learn, DataParallelTrainingStepIsReproducible) {
  std::vector<std::vector<double>> runs;
  for (int run = 0; run < 2; ++run) {
    TrainPolicyOptions o;
    o.data = {tiny_dataset().string()};
    o.out = (work() / ("policy_parts" + std::to_string(run))).string();
    o.steps = 20;
    o.batch = 16;
    o.checkpoint_every = 20;
    o.holdout = 0.25;
    o.threads = 2;
    train_policy(o);
    const auto config = nlohmann::json::parse(read_file((fs::path(o.out) / "config.json").string()));
    EXPECT_EQ(config["train"]["step_parts"], 2);
    runs.push_back(losses(fs::path(o.out) / "train_log.jsonl"));
  }
  ASSERT_EQ(runs[0].size(), 20u);
  EXPECT_EQ(runs[0], runs[1]);
}

TEST(Learn, PolicyConfigRejectsBadValuesAndReadsOldConfigs) {
  PolicyConfig c;
  c.vocab = 10;
  auto j = c.to_json();
  j.erase("film");
  j.erase("film_input");
  j.erase("repeats");
  const PolicyConfig old = PolicyConfig::from_json(j);
  EXPECT_FALSE(old.film);
  EXPECT_EQ(old.film_input, "mean");
  j["film_input"] = "sum";
  EXPECT_THROW(PolicyConfig::from_json(j), std::invalid_argument);
  j["film_input"] = "words";
  EXPECT_NO_THROW(PolicyConfig::from_json(j));
  j["film_input"] = "attention";
  EXPECT_NO_THROW(PolicyConfig::from_json(j));
  EXPECT_EQ(old.repeats, 1);
  j["patch"] = 10;  // does not divide 96
  EXPECT_THROW(PolicyConfig::from_json(j), std::invalid_argument);
  j["patch"] = 24;
  j["repeats"] = 0;
  EXPECT_THROW(PolicyConfig::from_json(j), std::invalid_argument);
}

TEST(Learn, SaveLoadRoundTripsAndDdimIsDeterministicPerSeed) {
  auto a = load_policy(tiny_policy().string(), 1);
  auto b = load_policy(tiny_policy().string(), 1);
  const auto img = test_image(128, 1), wrist = test_image(128, 2);
  ASSERT_EQ(a->cameras(), (std::vector<std::string>{"image_1"}));
  PolicyObservation obs;
  obs.images = {wrist.data()};
  obs.width = obs.height = 128;
  obs.pose = {0.5, 0.0, 0.2, 0.0};
  obs.instruction = "put the red block on the white plate";
  const auto p1 = a->predict(obs, 7);
  const auto p2 = b->predict(obs, 7);
  const auto p3 = a->predict(obs, 8);
  obs.pose = {0.3, 0.2, 0.05, 1.0};
  obs.gripper = 1;
  EXPECT_NE(a->predict(obs, 7), p1) << "the state token is read";
  obs.images.push_back(img.data());  // a second camera for a one-camera model
  EXPECT_THROW(a->predict(obs, 7), std::invalid_argument);
  ASSERT_EQ(p1.size(), 16u);
  EXPECT_EQ(p1, p2);
  EXPECT_NE(p1, p3);
  for (const Action& x : p1) {
    EXPECT_TRUE(x.gripper() == 0.0 || x.gripper() == 1.0);
    for (int d = 0; d < 7; ++d) EXPECT_TRUE(std::isfinite(x[d]));
  }
}

TEST(Learn, ResumeContinuesFromTheCheckpoint) {
  TrainPolicyOptions o;
  o.data = {tiny_dataset().string()};
  o.out = (work() / "resume").string();
  o.steps = 10;
  o.batch = 4;
  o.checkpoint_every = 5;
  o.threads = 1;
  train_policy(o);
  o.steps = 15;
  o.resume = true;
  train_policy(o);
  EXPECT_EQ(losses(fs::path(o.out) / "train_log.jsonl").size(), 15u);
}

TEST(Learn, NormalisationRoundTrips) {
  std::vector<Action> actions;
  for (int i = 0; i < 200; ++i) {
    Action a;
    for (int d = 0; d < 6; ++d) a[d] = 0.01 * ((i * (d + 3)) % 17 - 8);
    a.gripper() = i % 3 == 0 ? 1.0 : 0.0;
    actions.push_back(a);
  }
  const ActionStatistics s = ActionStatistics::compute(actions, 4);
  const ActionStatistics t = ActionStatistics::from_json(s.to_json("x"));
  EXPECT_EQ(t.q01, s.q01);
  EXPECT_EQ(t.mask, s.mask);
  for (const Action& a : actions) {
    const Action n = t.normalize(a);
    const Action back = t.unnormalize(n);
    for (int d = 0; d < 6; ++d) {
      EXPECT_GE(n[d], -1.0);
      EXPECT_LE(n[d], 1.0);
      if (a[d] >= s.q01[d] && a[d] <= s.q99[d]) {
        EXPECT_NEAR(back[d], a[d], 1e-12);
      }
    }
    EXPECT_EQ(back.gripper(), a.gripper());
  }
  EXPECT_FALSE(s.mask[kGripper]);
}

TEST(Learn, TokenizerIsDeterministicAndPads) {
  const Tokenizer t = Tokenizer::build({"put the red block on the plate", "Open the drawer."});
  const Tokenizer u = Tokenizer::from_json(t.to_json());
  EXPECT_EQ(t.encode("open the drawer", 5), u.encode("open the drawer", 5));
  const auto ids = t.encode("Open THE drawer, now", 6);
  EXPECT_EQ(ids.size(), 6u);
  EXPECT_EQ(ids[3], Tokenizer::kUnk);
  EXPECT_EQ(ids[5], Tokenizer::kPad);
}

TEST(Learn, SupervisorTextAlwaysParses) {
  sim::FailureOptions f;
  f.families = {sim::TaskFamily::kStack};
  f.episodes = 3;
  f.out = (work() / "fail").string();
  f.image_size = 64;
  sim::generate_sim_failures(f);
  TrainSupervisorOptions o;
  o.data = {f.out};
  o.out = (work() / "supervisor").string();
  o.steps = 30;
  o.batch = 8;
  o.threads = 1;
  const auto r = train_supervisor(o);
  EXPECT_EQ(r["records"], 6);
  auto sup = load_supervisor(o.out, 1);
  const LanguageConfig lang;
  for (int i = 0; i < 20; ++i) {
    const auto img = test_image(96, i);
    const std::string prompt = "My task is to stack the red block on the blue block. Should the robot arm " +
                               std::string(i % 2 ? "close" : "open") + " its gripper in the next step?";
    const std::string text = sup->answer(img.data(), 96, 96, prompt);
    EXPECT_TRUE(parse_answer(text, lang).ok) << text;
  }
  // The records' camera (sim failures' default, the third-person image_0) is the model's.
  const auto config = nlohmann::json::parse(std::ifstream(o.out + "/config.json"));
  EXPECT_EQ(config["camera"], "image_0");
}

// One keyframe record of the supervisor's: its instruction, whether it approves (a No says
// "Move forward. Small."), and its JPEG (a view: the bytes outlive the write).
struct TestRecord {
  std::string instruction;
  bool approve;
  std::string_view jpeg;
};

// 16 records, record(i) the i-th, written to `dir` as gen-data writes them (wrist camera).
void write_records(const std::string& dir, const LanguageConfig& lang, const std::function<TestRecord(int)>& record) {
  FailureWriter w(dir, OutputFormat::kShareGpt, PromptConfig{}, lang);
  const std::string dataset = fs::path(dir).filename().string();  // FailureRecord holds views
  for (int i = 0; i < 16; ++i) {
    const TestRecord t = record(i);
    FailureRecord r;
    r.dataset = dataset;
    r.split = "train";
    r.file = "test records";
    r.camera = "image_1";
    r.instruction = t.instruction;
    r.episode = i;
    r.step = r.keyframe = 3;
    r.answer.approve = t.approve;
    if (!t.approve) r.answer.axes[0] = {+1, Magnitude::kSmall};
    r.image = t.jpeg;
    w.add(r);
  }
  w.finish({});
}

// A 96 px image lit on its left half, or on its right.
std::vector<std::uint8_t> half_lit(bool left) {
  std::vector<std::uint8_t> img(96 * 96 * 3, 20);
  for (int y = 0; y < 96; ++y)
    for (int x = left ? 0 : 48; x < (left ? 48 : 96); ++x)
      for (int c = 0; c < 3; ++c) img[(static_cast<std::size_t>(y) * 96 + x) * 3 + c] = 230;
  return img;
}

// --sample balanced: batches of as many No records as Yes ones. One No in four here, each answer
// with its own image: the frequencies alone give ln 2 under balanced batches (not the 0.56 of the
// records' own Yes rate), and the supervisor learns the No (the images lit on the other side).
TEST(Learn, SupervisorBalancedBatchesLearnTheRareNo) {
  const std::string data = (work() / "rare_no").string();
  const LanguageConfig lang;
  const auto yes_img = half_lit(true), no_img = half_lit(false);
  const std::string yes_jpeg = encode_jpeg(yes_img.data(), 96, 96, 90),
                    no_jpeg = encode_jpeg(no_img.data(), 96, 96, 90);
  write_records(data, lang, [&](int i) {
    const bool approve = i % 4 != 0;
    return TestRecord{"stack the red block on the green block", approve, approve ? yes_jpeg : no_jpeg};
  });
  TrainSupervisorOptions o;
  o.data = {data};
  o.out = (work() / "sup_balanced").string();
  o.steps = 40;
  o.batch = 8;
  o.threads = 1;
  o.sample = "balanced";
  const auto r = train_supervisor(o);
  EXPECT_NEAR(r["frequency_loss"].get<double>(), std::log(2.0), 1e-9);
  EXPECT_TRUE(r["learned"].get<bool>()) << r.dump();
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(o.out + "/config.json"))["train"]["sample"], "balanced");
  auto sup = load_supervisor(o.out, 1);
  PromptConfig pc;
  const std::string prompt = build_prompt("stack the red block on the green block", GripperEvent::kClose, lang, pc);
  EXPECT_EQ(sup->answer(no_img.data(), 96, 96, prompt), "No. Move forward. Small.");
  EXPECT_EQ(sup->answer(yes_img.data(), 96, 96, prompt), "Yes.");
  o.sample = "sideways";
  o.out = (work() / "sup_bad_sample").string();
  EXPECT_THROW(train_supervisor(o), std::invalid_argument);
}

// A bag of words cannot tell "stack the red block on the green block" from its reverse; word
// slots can. The same image, Yes for one order and No for the other: only --word-input
// positions learns it.
TEST(Learn, SupervisorWordPositionsReadWordOrderWhereTheMeanCannot) {
  const std::string data = (work() / "word_order").string();
  const std::string right = "stack the red block on the green block",
                    reverse = "stack the green block on the red block";
  const LanguageConfig lang;
  const auto img = test_image(96, 7);
  const std::string jpeg = encode_jpeg(img.data(), 96, 96, 90);
  write_records(data, lang, [&](int i) { return TestRecord{i % 2 ? reverse : right, i % 2 == 0, jpeg}; });
  std::map<std::string, std::pair<std::string, std::string>> answers;  // by word input: (right, reverse)
  for (const std::string input : {"mean", "positions"}) {
    TrainSupervisorOptions o;
    o.data = {data};
    o.out = (work() / ("sup_words_" + input)).string();
    o.steps = 60;
    o.batch = 8;
    o.threads = 1;
    o.word_input = input;
    const auto r = train_supervisor(o);
    EXPECT_EQ(nlohmann::json::parse(std::ifstream(o.out + "/config.json"))["model"]["word_input"], input);
    // Half Yes, and every No the same correction: the answers' frequencies alone give ln 2. The
    // bag of words cannot beat it (each image and bag comes with both answers) and is told it has
    // not learned; word positions can.
    EXPECT_NEAR(r["frequency_loss"].get<double>(), std::log(2.0), 1e-9);
    EXPECT_EQ(r["recent_steps"], 6);
    EXPECT_EQ(r["learned"], input == "positions") << r.dump();
    EXPECT_EQ(nlohmann::json::parse(std::ifstream(o.out + "/train_result.json"))["learned"], r["learned"]);
    auto sup = load_supervisor(o.out, 1);
    const auto img = test_image(96, 7);
    PromptConfig pc;
    answers[input] = {sup->answer(img.data(), 96, 96, build_prompt(right, GripperEvent::kClose, lang, pc)),
                      sup->answer(img.data(), 96, 96, build_prompt(reverse, GripperEvent::kClose, lang, pc))};
  }
  EXPECT_EQ(answers["mean"].first, answers["mean"].second);  // the same bag of words, the same answer
  EXPECT_EQ(answers["positions"].first, "Yes.");
  EXPECT_EQ(answers["positions"].second, "No. Move forward. Small.");
  // A config naming an unknown word input is refused, naming the file.
  const std::string bad = (work() / "sup_words_bad").string();
  fs::copy(work() / "sup_words_positions", bad);
  auto config = nlohmann::json::parse(std::ifstream(bad + "/config.json"));
  config["model"]["word_input"] = "bag";
  std::ofstream(bad + "/config.json") << config.dump();
  try {
    load_supervisor(bad, 1);
    ADD_FAILURE() << "an unknown word_input loaded";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("word_input"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("sup_words_bad"), std::string::npos) << e.what();
  }
}

TEST(Learn, TorchScriptPolicyFromPython) {
  const std::string path = (work() / "policy_ts.pt").string();
  const std::string cmd =
      std::string(FPC_PYTHON) + " " + FPC_SOURCE_DIR + "/tests/export_torchscript.py " + path + " 5";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto p = load_torchscript_policy(path, 1);
  std::vector<std::uint8_t> img(32 * 24 * 3, 51);  // 51 / 255 = 0.2
  PolicyObservation obs;
  obs.images = {img.data()};
  obs.width = 32;
  obs.height = 24;
  obs.instruction = "close the gripper on the block";
  const auto a = p->predict(obs, 0);
  ASSERT_EQ(a.size(), 5u);
  EXPECT_EQ(p->horizon(), 5);
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(a[k][0], 0.2, 1e-6);
    EXPECT_NEAR(a[k][1], 0.01 * k, 1e-6);
    EXPECT_NEAR(a[k][2], -0.02, 1e-6);
    EXPECT_NEAR(a[k][5], 0.05, 1e-6);
    EXPECT_EQ(a[k].gripper(), 1.0);
  }
  obs.instruction = "open it";
  EXPECT_EQ(p->predict(obs, 0)[0].gripper(), 0.0);
  EXPECT_THROW(load_torchscript_policy((work() / "missing.pt").string(), 1), std::exception);
}

}  // namespace
}  // namespace fpc::learn
