// fpc train policy, and the embedded policy backend.
#include <cmath>
#include <condition_variable>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <thread>

#include "core/error.h"
#include "core/progress.h"
#include "data/dataset_spec.h"
#include "data/example.h"
#include "data/hdf5_episodes.h"
#include "data/jpeg.h"
#include "data/lerobot.h"
#include "data/rlds.h"
#include "data/tfrecord.h"
#include "learn/learn_api.h"
#include "learn/normalizer.h"
#include "learn/policy_model.h"
#include "learn/tokenizer.h"
#include "learn/torch_util.h"

namespace fpc::learn {

namespace fs = std::filesystem;

namespace {

struct EpisodeData {
  torch::Tensor images;  // [T, V, 3, S, S] uint8
  std::vector<Action> actions;
  std::vector<std::array<float, kStateDim>> states;  // raw: x, y, z, yaw, last gripper command
  // The target head's labels [T, kTargetDim]: the grasp and place positions minus the hand's, in
  // kTargetScale units (only with --target-weight).
  torch::Tensor targets;
  std::string instruction;
};

// The target head's labels of one episode from its privileged steps/task_geometry (grasp and
// place [x, y, z] per step, base frame) and the hand's positions.
torch::Tensor target_offsets(ExampleRecord& ex, const Episode& ep) {
  const std::string key = "steps/task_geometry";
  if (!ex.has(key))
    throw DataError(ex.where() + ": no field " + key +
                    " (--target-weight needs the target's positions, which fpc sim record writes)");
  const auto v = ex.floats(key);
  const auto steps = static_cast<std::size_t>(ep.steps());
  if (v.size() != steps * kTargetDim)
    throw DataError(ex.where() + " field " + key + ": " + std::to_string(v.size()) + " values for " +
                    std::to_string(steps) + " steps of " + std::to_string(kTargetDim));
  auto out = torch::empty({static_cast<int64_t>(steps), kTargetDim});
  auto acc = out.accessor<float, 2>();
  for (std::size_t t = 0; t < steps; ++t) {
    const EePose& p = ep.states[t];
    const double hand[3] = {p.x, p.y, p.z};
    for (int d = 0; d < kTargetDim; ++d) {
      const float g = v[t * kTargetDim + d];
      if (!std::isfinite(g))
        throw DataError(ex.where() + " field " + key + " step " + std::to_string(t) + ": not a finite number");
      acc[t][d] = static_cast<float>((g - hand[d % 3]) / kTargetScale);
    }
  }
  return out;
}

// One training episode from the same episode read once per camera (views[i] for o.cameras[i]).
// `where` names the episode in errors.
EpisodeData make_episode(std::vector<Episode>& views, const TrainPolicyOptions& o, int size, const std::string& where) {
  EpisodeData e;
  const Episode& ep = views.front();
  e.actions = ep.actions;
  e.instruction = ep.instruction;
  if (o.state && ep.states.size() != ep.actions.size())
    throw DataError(where + ": no end-effector state for every step; pass --no-state");
  for (std::size_t c = 0; c < views.size(); ++c)
    if (views[c].steps() != ep.steps() || views[c].images.size() != ep.actions.size())
      throw DataError(where + ": camera " + o.cameras[c] + " has " + std::to_string(views[c].images.size()) +
                      " images for " + std::to_string(ep.steps()) + " steps");
  for (int t = 0; o.state && t < ep.steps(); ++t) {
    const EePose& p = ep.states[t];
    const float g = t > 0 ? static_cast<float>(ep.actions[t - 1].gripper()) : 0.0f;
    e.states.push_back(
        {static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z), static_cast<float>(p.yaw), g});
  }
  std::vector<torch::Tensor> steps;
  for (int t = 0; t < ep.steps(); ++t) {
    std::vector<torch::Tensor> v;
    for (std::size_t c = 0; c < views.size(); ++c) {
      const Episode& view = views[c];
      const RgbImage img =
          decode_image(view.images[t], where + " camera " + o.cameras[c] + " step " + std::to_string(t));
      v.push_back(image_tensor(img.pixels.data(), img.width, img.height, size));
    }
    steps.push_back(torch::stack(v));
  }
  e.images = torch::stack(steps);
  return e;
}

// HDF5 files and LeRobot datasets: the spec given, else libero (HDF5) or the dataset's name's
// (LeRobot, else lerobot); cameras through the spec's cameras maps.
void load_files(const TrainPolicyOptions& o, int size, std::vector<EpisodeData>& episodes) {
  if (o.target_weight > 0 && (!o.hdf5.empty() || !o.lerobot.empty()))
    throw std::invalid_argument(
        "train policy: --target-weight needs steps/task_geometry, which only fpc sim's RLDS "
        "datasets have (not --hdf5 or --lerobot)");
  const auto bad = [](std::int64_t, const std::string& why) { throw DataError(why); };
  // Each file read once per camera (read(c, use) calls use for its episodes in order), the views
  // of episode d put together.
  const auto gather = [&](const std::string& name, const auto& read) {
    std::vector<std::vector<Episode>> eps;  // [episode][camera]
    for (std::size_t c = 0; c < o.cameras.size(); ++c) {
      std::size_t n = 0;
      read(c, [&](Episode& ep) {
        if (c == 0) eps.emplace_back();
        if (n >= eps.size()) throw DataError("'" + name + "': the cameras have different numbers of episodes");
        eps[n++].push_back(std::move(ep));
      });
    }
    for (auto& views : eps)
      episodes.push_back(make_episode(views, o, size, "'" + name + "' episode " + std::to_string(views[0].record)));
  };
  for (const std::string& path : o.hdf5) {
    const DatasetSpec spec = load_dataset_spec(o.spec.empty() ? "libero" : o.spec);
    gather(path, [&](std::size_t c, const std::function<void(Episode&)>& use) {
      for_each_hdf5_episode(
          path, spec, spec.hdf5_camera_key(o.cameras[c]), o.state, "", [](std::int64_t) { return true; }, use, bad);
    });
  }
  for (const std::string& dir : o.lerobot) {
    const LeRobotInfo info = read_lerobot_info(dir);
    std::string name = o.spec;
    if (name.empty()) name = guess_spec(fs::path(dir).lexically_normal().filename().string());
    const DatasetSpec spec = load_dataset_spec(name.empty() ? "lerobot" : name);
    if (const std::string why = lerobot_action_problem(info, spec); !why.empty())
      throw DataError("train policy: '" + info.dir + "/meta/info.json': " + why);
    gather(dir, [&](std::size_t c, const std::function<void(Episode&)>& use) {
      for_each_lerobot_episode(
          info, spec, spec.lerobot_camera_key(o.cameras[c]), o.state, [](std::int64_t) { return true; }, use, bad,
          [&](std::int64_t index, const std::vector<std::string>& files) {
            throw DataError("'" + dir + "' episode " + std::to_string(index) + ": absent (" + files.front() + ")");
          });
    });
  }
}

std::vector<EpisodeData> load_episodes(const TrainPolicyOptions& o, int size) {
  std::vector<EpisodeData> episodes;
  if (o.cameras.empty()) throw std::invalid_argument("train policy: no cameras");
  if (o.data.empty() && o.hdf5.empty() && o.lerobot.empty())
    throw std::invalid_argument("train policy: give --data (RLDS), --hdf5 or --lerobot");
  if (o.target_weight > 0 && !o.state)
    throw std::invalid_argument("train policy: --target-weight measures from the hand, so it needs the state");
  for (const std::string& dir : o.data) {
    const RldsInfo info = read_rlds_info(dir);
    const std::string spec_name = o.spec.empty() ? guess_spec(info.name) : o.spec;
    if (spec_name.empty()) throw DataError("train policy: no spec fits dataset '" + info.name + "'; pass --spec");
    const DatasetSpec spec = load_dataset_spec(spec_name);
    if (o.state && spec.state_key.empty())
      throw DataError("train policy: dataset '" + info.name + "' (spec " + spec_name +
                      ") has no end-effector state; pass --no-state");
    ExampleRecord ex;
    for (const auto& split : info.splits) {
      if (split.name != "train") continue;
      for (std::size_t f = 0; f < split.files.size(); ++f) {
        const std::string& file = split.files[f];
        TFRecordReader reader(file);
        std::string_view rec;
        std::int64_t records = 0;
        while (reader.next(rec)) {
          ++records;
          ex.parse(rec, "'" + file + "' record " + std::to_string(reader.record_index()));
          std::vector<Episode> views;
          for (const std::string& camera : o.cameras) {
            views.emplace_back();
            decode_rlds_episode(ex, spec, camera, o.state, views.back());
          }
          EpisodeData e = make_episode(views, o, size, ex.where());
          if (o.target_weight > 0) e.targets = target_offsets(ex, views.front());
          episodes.push_back(std::move(e));
        }
        // gen-data's rule: a file must hold the records dataset_info.json lists for it.
        if (records != split.shard_lengths[f])
          throw DataError("'" + file + "' holds " + std::to_string(records) + " records, dataset_info.json says " +
                          std::to_string(split.shard_lengths[f]));
      }
    }
  }
  load_files(o, size, episodes);
  if (episodes.empty()) throw DataError("train policy: no episodes in the given datasets");
  return episodes;
}

torch::Tensor state_tensor(const std::array<float, kStateDim>& raw, const PolicyConfig& c) {
  std::vector<float> v(kStateDim);
  for (int d = 0; d < kStateDim; ++d)
    v[d] = static_cast<float>((raw[d] - c.state_mean[d]) / std::max(c.state_std[d], 1e-6));
  return torch::tensor(v);
}

// The chunk for step t: actions t .. t+H-1; past the end the arm stands still with its last gripper.
torch::Tensor chunk_for(const EpisodeData& e, int t, int horizon, const ActionStatistics& stats) {
  std::vector<float> v;
  v.reserve(static_cast<std::size_t>(horizon) * 7);
  for (int k = 0; k < horizon; ++k) {
    Action a;
    if (t + k < static_cast<int>(e.actions.size())) {
      a = e.actions[t + k];
    } else {
      a.gripper() = e.actions.back().gripper();
      for (int d = 0; d < kPoseDim; ++d) a[d] = 0;
    }
    const Action n = stats.normalize(a);
    for (int d = 0; d < 7; ++d) v.push_back(static_cast<float>(n[d]));
  }
  return torch::tensor(v).view({horizon, 7});
}

// How many threads share a training step's batch by default: one per torch thread, each with at
// least 8 samples (below that the per-kernel overhead dominates again).
int step_parts(int threads, int batch) { return std::max(1, std::min(threads, batch / 8)); }

std::uint64_t part_seed(std::uint64_t seed, int step, int part) {
  std::uint64_t x = seed * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(step) * 0xBF58476D1CE4E5B9ull +
                    static_cast<std::uint64_t>(part + 1) * 0x94D049BB133111EBull;
  x ^= x >> 31;
  return x * 0xD6E8FEB86659D5BBull;
}

// The threads that run parts 1..n-1 of every step's batch (the calling thread runs part 0), one
// intra-op thread each, kept for the whole training: a thread started per step begins each step
// with cold thread-local state (oneDNN's scratchpad, its malloc arena) and faults those pages in
// again (measured on the real data: 26k page faults a second, a step 153 ms instead of 77).
class PartWorkers {
 public:
  explicit PartWorkers(int parts) : errors_(static_cast<std::size_t>(parts)) {
    for (int p = 1; p < parts; ++p) threads_.emplace_back([this, p] { loop(p); });
  }
  PartWorkers(const PartWorkers&) = delete;
  PartWorkers& operator=(const PartWorkers&) = delete;
  ~PartWorkers() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
      ++generation_;
    }
    start_.notify_all();
    for (auto& t : threads_) t.join();
  }
  // Runs job(p) for every part p and waits for all; rethrows the first part's error.
  void run(const std::function<void(int)>& job) {
    {
      std::lock_guard lock(mutex_);
      job_ = &job;
      pending_ = static_cast<int>(threads_.size());
      std::fill(errors_.begin(), errors_.end(), nullptr);
      ++generation_;
    }
    start_.notify_all();
    try {
      job(0);
    } catch (...) {
      errors_[0] = std::current_exception();
    }
    std::unique_lock lock(mutex_);
    done_.wait(lock, [&] { return pending_ == 0; });
    for (const auto& e : errors_)
      if (e) std::rethrow_exception(e);
  }

 private:
  void loop(int part) {
    at::set_num_threads(1);
    std::uint64_t seen = 0;
    for (;;) {
      const std::function<void(int)>* job = nullptr;
      {
        std::unique_lock lock(mutex_);
        start_.wait(lock, [&] { return generation_ != seen; });
        seen = generation_;
        if (stop_) return;
        job = job_;
      }
      std::exception_ptr error;
      try {
        (*job)(part);
      } catch (...) {
        error = std::current_exception();
      }
      std::lock_guard lock(mutex_);
      errors_[static_cast<std::size_t>(part)] = error;
      if (--pending_ == 0) done_.notify_one();
    }
  }
  std::mutex mutex_;
  std::condition_variable start_, done_;
  std::vector<std::thread> threads_;
  std::vector<std::exception_ptr> errors_;
  const std::function<void(int)>* job_ = nullptr;
  std::uint64_t generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
};

class EmbeddedPolicy final : public PolicyBackend {
 public:
  EmbeddedPolicy(const std::string& dir, int threads) {
    set_threads(threads);
    const auto config = read_json_file((fs::path(dir) / "config.json").string());
    config_ = PolicyConfig::from_json(config.at("model"));
    tokenizer_ = Tokenizer::from_json(read_json_file((fs::path(dir) / "tokenizer.json").string()));
    stats_ = ActionStatistics::from_json(read_json_file((fs::path(dir) / "dataset_statistics.json").string()));
    net_ = PolicyNet(config_);
    torch::load(net_, (fs::path(dir) / "model.pt").string());
    net_->eval();
  }
  std::vector<Action> predict(const PolicyObservation& obs, std::uint64_t seed) override {
    if (obs.images.size() != config_.cameras.size())
      throw std::invalid_argument("policy: " + std::to_string(obs.images.size()) + " camera images for a model of " +
                                  std::to_string(config_.cameras.size()));
    c10::InferenceMode inference;  // no autograd bookkeeping at all (cheaper than NoGradGuard)
    auto gen = at::detail::createCPUGenerator(seed);
    std::vector<torch::Tensor> views;
    for (const std::uint8_t* rgb : obs.images)
      views.push_back(image_tensor(rgb, obs.width, obs.height, config_.image_size));
    auto images = prepare_images(torch::stack(views), false, gen).unsqueeze(0);
    auto words = torch::tensor(tokenizer_.encode(obs.instruction, config_.max_words), torch::kInt64).unsqueeze(0);
    torch::Tensor state;
    if (config_.state)
      state = state_tensor(
                  {static_cast<float>(obs.pose[0]), static_cast<float>(obs.pose[1]), static_cast<float>(obs.pose[2]),
                   static_cast<float>(obs.pose[3]), static_cast<float>(obs.gripper)},
                  config_)
                  .unsqueeze(0);
    auto chunk = net_->sample(images, words, state, gen)[0];
    std::vector<Action> out(config_.horizon);
    auto acc = chunk.accessor<float, 2>();
    for (int k = 0; k < config_.horizon; ++k) {
      Action n;
      for (int d = 0; d < 7; ++d) n[d] = acc[k][d];
      out[k] = stats_.unnormalize(n);
    }
    return out;
  }
  int horizon() const override { return config_.horizon; }
  std::vector<std::string> cameras() const override { return config_.cameras; }

 private:
  PolicyConfig config_;
  Tokenizer tokenizer_;
  ActionStatistics stats_;
  PolicyNet net_{nullptr};
};

}  // namespace

nlohmann::json train_policy(const TrainPolicyOptions& o) {
  if (o.out.empty()) throw std::invalid_argument("train policy: --out is required");
  const int threads = set_threads(o.threads);
  torch::manual_seed(o.seed);
  auto gen = at::detail::createCPUGenerator(o.seed);
  fs::create_directories(o.out);
  PolicyConfig config = policy_config(o);
  const auto t_start = std::chrono::steady_clock::now();

  std::vector<EpisodeData> episodes = load_episodes(o, config.image_size);
  // Hold out the last episodes (every 10th by default) for the open-loop error.
  std::vector<int> train_ids, held_ids;
  const int every = o.holdout > 0 ? std::max(2, static_cast<int>(std::lround(1.0 / o.holdout))) : 0;
  for (int i = 0; i < static_cast<int>(episodes.size()); ++i)
    ((every && i % every == every - 1) ? held_ids : train_ids).push_back(i);
  if (train_ids.empty()) throw DataError("train policy: every episode was held out");

  std::vector<Action> all_actions;
  std::vector<std::string> instructions;
  for (int i : train_ids) {
    all_actions.insert(all_actions.end(), episodes[i].actions.begin(), episodes[i].actions.end());
    instructions.push_back(episodes[i].instruction);
  }
  TrainingRun run(o.out, o.resume);
  const bool resuming = run.resuming();
  Tokenizer tokenizer = resuming ? Tokenizer::from_json(read_json_file((fs::path(o.out) / "tokenizer.json").string()))
                                 : Tokenizer::build(instructions);
  ActionStatistics stats =
      resuming ? ActionStatistics::from_json(read_json_file((fs::path(o.out) / "dataset_statistics.json").string()))
               : ActionStatistics::compute(all_actions, static_cast<std::int64_t>(train_ids.size()));
  config.vocab = tokenizer.size();
  if (config.state) {  // standardisation of the proprioceptive token, from the training episodes
    if (resuming) {
      const auto saved =
          PolicyConfig::from_json(read_json_file((fs::path(o.out) / "config.json").string()).at("model"));
      config.state_mean = saved.state_mean;
      config.state_std = saved.state_std;
    } else {
      std::vector<double> sum(kStateDim, 0), sq(kStateDim, 0);
      double n = 0;
      for (int i : train_ids)
        for (const auto& st : episodes[i].states) {
          for (int d = 0; d < kStateDim; ++d) sum[d] += st[d], sq[d] += static_cast<double>(st[d]) * st[d];
          n += 1;
        }
      config.state_mean.resize(kStateDim);
      config.state_std.resize(kStateDim);
      for (int d = 0; d < kStateDim; ++d) {
        config.state_mean[d] = sum[d] / n;
        config.state_std[d] = std::sqrt(std::max(sq[d] / n - config.state_mean[d] * config.state_mean[d], 0.0));
      }
    }
  }

  // Samples: (episode, step).
  std::vector<std::pair<int, int>> samples;
  for (int i : train_ids)
    for (int t = 0; t < static_cast<int>(episodes[i].actions.size()); ++t) samples.push_back({i, t});
  std::vector<torch::Tensor> words(episodes.size());
  for (std::size_t i = 0; i < episodes.size(); ++i)
    words[i] = torch::tensor(tokenizer.encode(episodes[i].instruction, config.max_words), torch::kInt64);

  const int parts = o.step_parts > 0 ? std::min(o.step_parts, o.batch) : step_parts(threads, o.batch);
  PolicyNet net(config);
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(o.lr).weight_decay(1e-4));
  const int start_step = run.restore(net.ptr(), optimizer);
  const nlohmann::json full_config = {{"kind", "policy"},
                                      {"model", config.to_json()},
                                      {"train",
                                       {{"data", o.data},
                                        {"hdf5", o.hdf5},
                                        {"lerobot", o.lerobot},
                                        {"spec", o.spec},
                                        {"cameras", o.cameras},
                                        {"state", o.state},
                                        {"keypoints", o.keypoints},
                                        {"film", o.film},
                                        {"film_input", o.film_input},
                                        {"patch", o.patch},
                                        {"image_size", o.image_size},
                                        {"repeats", o.repeats},
                                        {"target_weight", o.target_weight},
                                        {"steps", o.steps},
                                        {"batch", o.batch},
                                        {"seed", o.seed},
                                        {"threads", threads},
                                        {"step_parts", parts},
                                        {"lr", o.lr},
                                        {"lr_schedule", "linear warm-up 100 steps, cosine decay to 10%"},
                                        {"weight_decay", 1e-4},
                                        {"holdout", o.holdout},
                                        {"augment", "shift 4 px, brightness and contrast 10%"},
                                        {"episodes_train", train_ids.size()},
                                        {"episodes_held_out", held_ids.size()},
                                        {"samples", samples.size()}}}};
  write_json_atomic((fs::path(o.out) / "config.json").string(), full_config);
  write_json_atomic((fs::path(o.out) / "tokenizer.json").string(), tokenizer.to_json());
  write_json_atomic((fs::path(o.out) / "dataset_statistics.json").string(), stats.to_json("fpc_train"));

  Progress progress("train policy", "steps", o.steps);
  progress.update(start_step);
  net->train();
  double recent = 0;
  int recent_n = 0;
  // The loss and gradient of samples [begin, end) of the step's batch, scaled by their share of
  // the batch (so the parts' gradients add up to the whole batch's mean).
  auto run_part = [&](const torch::Tensor& idx, int begin, int end, torch::Generator& g) {
    std::vector<torch::Tensor> imgs, ws, chunks, states, targets;
    for (int b = begin; b < end; ++b) {
      const auto [e, t] = samples[idx[b].item<int64_t>()];
      imgs.push_back(episodes[e].images[t]);
      ws.push_back(words[e]);
      chunks.push_back(chunk_for(episodes[e], t, config.horizon, stats));
      if (config.state) states.push_back(state_tensor(episodes[e].states[t], config));
      if (config.target_weight > 0) targets.push_back(episodes[e].targets[t]);
    }
    auto batch_images = torch::stack(imgs);  // [b, V, 3, S, S]
    auto images = prepare_images(batch_images.flatten(0, 1), true, g).view(batch_images.sizes());
    auto loss = net->loss(images, torch::stack(ws), config.state ? torch::stack(states) : torch::Tensor(),
                          torch::stack(chunks), g, targets.empty() ? torch::Tensor() : torch::stack(targets));
    const double share = static_cast<double>(end - begin) / o.batch;
    (loss * share).backward();
    return loss.item<double>() * share;
  };
  std::unique_ptr<PartWorkers> workers;
  if (parts > 1) {
    at::set_num_threads(1);  // the calling thread runs part 0
    workers = std::make_unique<PartWorkers>(parts);
  }
  for (int step = start_step; step < o.steps; ++step) {
    auto idx = torch::randint(0, static_cast<int64_t>(samples.size()), {o.batch}, gen, torch::kInt64);
    // Learning rate: linear warm-up over the first 100 steps, then cosine decay to 10%.
    const double warm = std::min(1.0, (step + 1) / 100.0);
    const double cosine = 0.55 + 0.45 * std::cos(M_PI * step / std::max(1, o.steps));
    for (auto& group : optimizer.param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(o.lr * warm * cosine);
    optimizer.zero_grad();
    double l = 0;
    if (parts == 1) {
      l = run_part(idx, 0, o.batch, gen);
    } else {
      // Data parallel: each part of the batch runs forward and backward on its own thread with
      // one intra-op thread, and the gradients accumulate into the shared parameters (libtorch's
      // accumulation is thread safe). At this network's size most kernels are too small to
      // split well, and each split wakes the other thread; on the 2-core VM a step took 96 ms
      // in two parts against 145 ms with 2 intra-op threads (bench/train_step.sh). Each part
      // draws its augmentation and noise from its own generator, seeded by (seed, step, part).
      std::vector<double> losses(parts);
      workers->run([&](int p) {
        auto g = at::detail::createCPUGenerator(part_seed(o.seed, step, p));
        losses[p] = run_part(idx, p * o.batch / parts, (p + 1) * o.batch / parts, g);
      });
      for (double v : losses) l += v;
    }
    torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
    optimizer.step();
    if (o.steps - step <= 100) {  // the reported loss: the mean of the last 100 steps
      recent += l;
      ++recent_n;
    }
    run.log(step + 1, l);
    if ((step + 1) % o.checkpoint_every == 0 || step + 1 == o.steps) run.checkpoint(net.ptr(), optimizer, step + 1);
    progress.update(step + 1);
  }
  progress.finish();
  workers.reset();
  // The held-out evaluation below samples one step at a time, on one thread as `fpc eval` runs
  // its policy (batch-1 kernels are too small to split).
  at::set_num_threads(1);
  save_atomic((fs::path(o.out) / "model.pt").string(), [&](const std::string& p) { torch::save(net, p); });

  // Open-loop error on held-out episodes: MSE of the first predicted action (unnormalised) and
  // gripper accuracy, one DDIM sample per step.
  net->eval();
  torch::NoGradGuard no_grad;
  double pose_se = 0, count = 0, gripper_ok = 0, grasp_se = 0, place_se = 0;
  for (int i : held_ids) {
    const auto& e = episodes[i];
    for (int t = 0; t < static_cast<int>(e.actions.size()); ++t) {
      auto g2 = at::detail::createCPUGenerator(o.seed + static_cast<std::uint64_t>(t));
      const auto images = prepare_images(e.images[t], false, g2).unsqueeze(0);
      const auto state = config.state ? state_tensor(e.states[t], config).unsqueeze(0) : torch::Tensor();
      const auto z = net->cognition(images, words[i].unsqueeze(0), state);
      auto pred = net->sample(z, g2)[0][0];
      if (config.target_weight > 0) {  // the target head's error, in metres
        const auto err = ((net->target(z)[0] - e.targets[t]) * kTargetScale).pow(2);
        grasp_se += err.narrow(0, 0, 3).sum().item<double>();
        place_se += err.narrow(0, 3, 3).sum().item<double>();
      }
      Action n;
      for (int d = 0; d < 7; ++d) n[d] = pred[d].item<float>();
      const Action a = stats.unnormalize(n);
      for (int d = 0; d < kPoseDim; ++d) pose_se += (a[d] - e.actions[t][d]) * (a[d] - e.actions[t][d]);
      gripper_ok += (a.gripper() > 0.5) == (e.actions[t].gripper() > 0.5);
      count += 1;
    }
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  nlohmann::json result = {{"steps", o.steps},
                           {"final_loss", recent_n ? recent / recent_n : 0.0},
                           {"wall_s", wall},
                           {"held_out_steps", count},
                           {"held_out_pose_rmse", count ? std::sqrt(pose_se / (count * kPoseDim)) : 0.0},
                           {"held_out_gripper_accuracy", count ? gripper_ok / count : 0.0}};
  if (config.target_weight > 0 && count) {  // per axis, like the pose RMSE
    result["held_out_target_grasp_rmse"] = std::sqrt(grasp_se / (count * 3));
    result["held_out_target_place_rmse"] = std::sqrt(place_se / (count * 3));
  }
  write_json_atomic((fs::path(o.out) / "train_result.json").string(), result);
  return result;
}

std::unique_ptr<PolicyBackend> load_policy(const std::string& dir, int threads) {
  return std::make_unique<EmbeddedPolicy>(dir, threads);
}

}  // namespace fpc::learn
