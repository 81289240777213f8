// The embedded supervisor (paper Sec. 3.5, small): a constrained decoder. A conv encoder over
// the keyframe image, the instruction's words and the close/open question from the prompt feed
// a Yes/No head and one head per axis over {none, +small, +large, -small, -large}; the answer
// text is rendered by the foundation's renderer, so it always parses. fpc train supervisor,
// fpc eval-supervisor, and the supervisor backend.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/progress.h"
#include "data/failure_dataset.h"
#include "data/jpeg.h"
#include "learn/learn_api.h"
#include "learn/tokenizer.h"
#include "learn/torch_util.h"
#include "supervisor/answer.h"
#include "supervisor/language_json.h"

namespace fpc::learn {

namespace fs = std::filesystem;

namespace {

constexpr int kImage = 96, kWords = 16, kClasses = 5;

// Axis class <-> clause: 0 none, 1 +small, 2 +large, 3 -small, 4 -large.
int axis_class(const AxisClause& c) {
  if (!c.present()) return 0;
  return (c.sign > 0 ? 1 : 3) + (c.magnitude == Magnitude::kLarge ? 1 : 0);
}
AxisClause clause_of(int k) {
  if (k == 0) return {};
  return {k <= 2 ? +1 : -1, (k == 2 || k == 4) ? Magnitude::kLarge : Magnitude::kSmall};
}

struct Prompt {
  std::string instruction;
  bool close = true;
};
bool read_prompt(const std::string& text, Prompt& out) {
  GripperEvent event = GripperEvent::kClose;
  if (!parse_prompt(text, out.instruction, event)) return false;
  out.close = event == GripperEvent::kClose;
  return true;
}

class SupervisorNetImpl : public torch::nn::Module {
 public:
  // views: images of that many camera views side by side (96 x 96 each).
  SupervisorNetImpl(int vocab, bool word_positions, int views = 1) : word_positions_(word_positions) {
    encoder_ = register_module(
        "encoder",
        torch::nn::Sequential(
            torch::nn::Conv2d(torch::nn::Conv2dOptions(3, 32, 3).stride(2).padding(1)), torch::nn::GELU(),
            torch::nn::Conv2d(torch::nn::Conv2dOptions(32, 64, 3).stride(2).padding(1)), torch::nn::GELU(),
            torch::nn::Conv2d(torch::nn::Conv2dOptions(64, 96, 3).stride(2).padding(1)), torch::nn::GELU(),
            torch::nn::Conv2d(torch::nn::Conv2dOptions(96, 128, 3).stride(2).padding(1)), torch::nn::GELU()));
    spatial_ = register_module("spatial", torch::nn::Linear(128 * 6 * 6 * views, 256));
    words_ = register_module("words", torch::nn::Embedding(std::max(vocab, 3), 64));
    if (word_positions_)  // registered only then: a "mean" model's parameters stay as they were
      slots_ = register_module("slots", torch::nn::Linear(kWords * 64, 64));
    event_ = register_module("event", torch::nn::Embedding(2, 16));
    trunk_ = register_module("trunk", torch::nn::Sequential(torch::nn::Linear(256 + 64 + 16, 256), torch::nn::GELU(),
                                                            torch::nn::Linear(256, 256), torch::nn::GELU()));
    yes_ = register_module("yes", torch::nn::Linear(256, 2));
    axes_ = register_module("axes", torch::nn::Linear(256, 4 * kClasses));
  }
  // images [B,3,96,96 x views] float, words [B,W] int64 (0 = pad), events [B] int64 -> (yes [B,2], axes [B,4,5])
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& images, const torch::Tensor& words,
                                                  const torch::Tensor& events) {
    auto f = encoder_->forward(images).flatten(1);  // 6x6 spatial grid kept: where things are matters
    auto v = torch::gelu(spatial_->forward(f));
    auto mask = words.ne(0).to(torch::kFloat32).unsqueeze(2);
    auto embedded = words_->forward(words) * mask;
    auto w = word_positions_ ? torch::gelu(slots_->forward(embedded.flatten(1)))  // slot by slot
                             : embedded.sum(1) / mask.sum(1).clamp_min(1.0);      // mean over the real words
    auto h = trunk_->forward(torch::cat({v, w, event_->forward(events)}, 1));
    return {yes_->forward(h), axes_->forward(h).view({-1, 4, kClasses})};
  }

 private:
  torch::nn::Sequential encoder_{nullptr}, trunk_{nullptr};
  torch::nn::Linear spatial_{nullptr}, yes_{nullptr}, axes_{nullptr}, slots_{nullptr};
  torch::nn::Embedding words_{nullptr}, event_{nullptr};
  bool word_positions_ = false;
};
TORCH_MODULE(SupervisorNet);

struct VqaSet {
  torch::Tensor images;  // [N,3,96,96 x views] uint8
  int views = 0;         // camera views side by side in each image (its width over its height)
  std::vector<std::string> instructions, answers;
  std::vector<int> events;  // 1 close, 0 open
  std::vector<Answer> parsed;
};

VqaSet load_vqa(const std::vector<std::string>& dirs, const LanguageConfig& lang) {
  VqaSet set;
  std::vector<torch::Tensor> images;
  for (const std::string& dir : dirs) {
    const std::string path = (fs::path(dir) / "fpc_failure.jsonl").string();
    std::ifstream in(path);
    if (!in) throw DataError("'" + path + "': cannot open (not a gen-data / sim failures output)");
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      const std::string where = "'" + path + "' line " + std::to_string(n);
      nlohmann::json r;
      try {
        r = nlohmann::json::parse(line);
      } catch (const nlohmann::json::exception& e) {
        throw DataError(where + ": " + e.what());
      }
      const bool sharegpt = r.contains("messages");
      const std::string prompt = sharegpt ? r["messages"][0]["content"] : r["conversations"][0]["value"];
      const std::string answer = sharegpt ? r["messages"][1]["content"] : r["conversations"][1]["value"];
      const std::string image = sharegpt ? r["images"][0] : r["image"];
      Prompt p;
      if (!read_prompt(prompt, p)) throw DataError(where + ": field 'content': not an fpc supervisor prompt");
      const ParseResult parsed = parse_answer(answer, lang);
      if (!parsed.ok) throw DataError(where + ": answer '" + answer + "': " + parsed.error);
      const RgbImage img = decode_jpeg(read_file((fs::path(dir) / image).string()), (fs::path(dir) / image).string());
      const int views = std::max(1, static_cast<int>(std::lround(static_cast<double>(img.width) / img.height)));
      if (set.views != 0 && views != set.views)
        throw DataError(where + ": image '" + image + "' holds " + std::to_string(views) +
                        " views side by side, earlier records " + std::to_string(set.views));
      set.views = views;
      images.push_back(image_tensor(img.pixels.data(), img.width, img.height, kImage, kImage * views));
      set.instructions.push_back(p.instruction);
      set.events.push_back(p.close ? 1 : 0);
      set.answers.push_back(answer);
      set.parsed.push_back(parsed.answer);
    }
  }
  if (images.empty()) throw DataError("no records in the given VQA directories");
  set.images = torch::stack(images);
  return set;
}

// config.json's model.word_input; models from before the option read the mean.
bool word_positions(const nlohmann::json& config, const std::string& dir) {
  const std::string w = config.contains("model") ? config["model"].value("word_input", "mean") : "mean";
  if (w != "mean" && w != "positions")
    throw DataError("'" + (fs::path(dir) / "config.json").string() + "': model.word_input '" + w +
                    "': expected mean or positions");
  return w == "positions";
}

class EmbeddedSupervisor final : public SupervisorBackend {
 public:
  EmbeddedSupervisor(const std::string& dir, int threads) {
    set_threads(threads);
    const auto config = read_json_file((fs::path(dir) / "config.json").string());
    if (config.contains("language"))  // it answers in the words it learned
      lang_ = language_from_json(config["language"], "'" + (fs::path(dir) / "config.json").string() + "'");
    tokenizer_ = Tokenizer::from_json(read_json_file((fs::path(dir) / "tokenizer.json").string()));
    views_ = config.contains("model") ? config["model"].value("views", 1) : 1;  // models before views: 1
    if (views_ < 1 || views_ > 8)
      throw DataError("'" + (fs::path(dir) / "config.json").string() + "': model.views " + std::to_string(views_) +
                      ": expected 1 to 8");
    net_ = SupervisorNet(tokenizer_.size(), word_positions(config, dir), views_);
    torch::load(net_, (fs::path(dir) / "model.pt").string());
    net_->eval();
  }
  ScoredAnswer scored_answer(const std::uint8_t* rgb, int width, int height, const std::string& prompt) override {
    Prompt p;
    if (!read_prompt(prompt, p)) p.instruction = prompt;  // a foreign prompt: use its words
    return decode(torch::stack({image_tensor(rgb, width, height, kImage, kImage * views_)}), {p.instruction},
                  {p.close ? 1 : 0})[0];
  }
  std::vector<ScoredAnswer> decode(const torch::Tensor& images, const std::vector<std::string>& instructions,
                                   const std::vector<int>& events) {
    torch::NoGradGuard no_grad;
    auto gen = at::detail::createCPUGenerator(0);
    std::vector<torch::Tensor> ws;
    for (const auto& s : instructions) ws.push_back(torch::tensor(tokenizer_.encode(s, kWords), torch::kInt64));
    auto [yes, axes] = net_->forward(prepare_images(images, false, gen), torch::stack(ws),
                                     torch::tensor(std::vector<int64_t>(events.begin(), events.end())));
    auto approve = yes.argmax(1);
    auto p_no = torch::softmax(yes, 1).select(1, 0);  // class 0 is No, 1 Yes
    auto classes = axes.argmax(2);
    std::vector<ScoredAnswer> out;
    const LanguageConfig& lang = lang_;
    for (int64_t b = 0; b < images.size(0); ++b) {
      Answer a;
      a.approve = approve[b].item<int64_t>() == 1;
      if (!a.approve)
        for (int i = 0; i < 4; ++i) a.axes[i] = clause_of(static_cast<int>(classes[b][i].item<int64_t>()));
      out.push_back({render_answer(a, lang), p_no[b].item<double>()});
    }
    return out;
  }

 private:
  Tokenizer tokenizer_;
  SupervisorNet net_{nullptr};
  LanguageConfig lang_;
  int views_ = 1;
};

// The loss of a supervisor that has learned only how often each answer comes: the Yes/No
// cross-entropy of the Yes rate, plus, as the loss weighs the axes (on "No" records only), the mean
// over the four axes of the entropy of each axis's classes among the "No" records. A supervisor
// whose loss stays near it has learned nothing from the images or the instruction.
// Under --sample balanced the batches hold as many Yes as No records, so the rate it knows is 1/2.
double frequency_loss(const std::vector<int64_t>& yes, const std::vector<int64_t>& axes, bool balanced) {
  auto entropy = [](const std::vector<double>& counts) {
    double n = 0, h = 0;
    for (double c : counts) n += c;
    for (double c : counts)
      if (c > 0) h -= c / n * std::log(c / n);
    return h;
  };
  std::vector<double> yes_no(2, 0);
  std::vector<std::vector<double>> axis(4, std::vector<double>(kClasses, 0));
  for (std::size_t i = 0; i < yes.size(); ++i) {
    yes_no[static_cast<std::size_t>(yes[i])] += 1;
    if (yes[i] == 0)
      for (std::size_t a = 0; a < 4; ++a) axis[a][static_cast<std::size_t>(axes[i * 4 + a])] += 1;
  }
  double h = balanced && yes_no[0] > 0 && yes_no[1] > 0 ? std::log(2.0) : entropy(yes_no);
  if (yes_no[0] > 0) {
    double ha = 0;
    for (const auto& c : axis) ha += entropy(c);
    h += ha / 4;
  }
  return h;
}

// The last `window` losses of an earlier run in `dir` (train_log.jsonl) up to step `until`: a
// resumed run judges its last steps across the resume.
std::vector<double> logged_losses(const std::string& dir, int until, std::size_t window) {
  std::vector<double> out;
  std::ifstream in(fs::path(dir) / "train_log.jsonl");
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.contains("step") || !j.contains("loss") || j["step"].get<int>() > until) continue;
    out.push_back(j["loss"].get<double>());
  }
  if (out.size() > window) out.erase(out.begin(), out.end() - static_cast<std::ptrdiff_t>(window));
  return out;
}

}  // namespace

nlohmann::json train_supervisor(const TrainSupervisorOptions& o) {
  if (o.out.empty()) throw std::invalid_argument("train supervisor: --out is required");
  if (o.word_input != "mean" && o.word_input != "positions")
    throw std::invalid_argument("train supervisor: --word-input '" + o.word_input + "': expected mean or positions");
  if (o.sample != "uniform" && o.sample != "balanced")
    throw std::invalid_argument("train supervisor: --sample '" + o.sample + "': expected uniform or balanced");
  set_threads(o.threads);
  torch::manual_seed(o.seed);
  auto gen = at::detail::createCPUGenerator(o.seed);
  const auto t_start = std::chrono::steady_clock::now();
  fs::create_directories(o.out);
  // The records' language (the words and clause order its answers are written in): the model
  // learns it, stores it, and answers in it.
  const LanguageConfig lang = failure_data_language(o.data.front());
  for (const std::string& d : o.data)
    if (!same_language(failure_data_language(d), lang))
      throw DataError("train supervisor: '" + d + "' answers in another language (directions, clause order) than '" +
                      o.data.front() + "'");
  VqaSet set = load_vqa(o.data, lang);
  const int N = static_cast<int>(set.answers.size());
  TrainingRun run(o.out, o.resume);
  const bool resuming = run.resuming();
  Tokenizer tokenizer = resuming ? Tokenizer::from_json(read_json_file((fs::path(o.out) / "tokenizer.json").string()))
                                 : Tokenizer::build(set.instructions);
  std::vector<torch::Tensor> ws;
  for (const auto& s : set.instructions) ws.push_back(torch::tensor(tokenizer.encode(s, kWords), torch::kInt64));
  auto words = torch::stack(ws);
  auto events = torch::tensor(std::vector<int64_t>(set.events.begin(), set.events.end()));
  std::vector<int64_t> yes_labels(N), axis_labels(static_cast<std::size_t>(N) * 4);
  std::map<std::string, int> answer_counts;
  for (int i = 0; i < N; ++i) {
    yes_labels[i] = set.parsed[i].approve ? 1 : 0;
    for (int a = 0; a < 4; ++a) axis_labels[static_cast<std::size_t>(i) * 4 + a] = axis_class(set.parsed[i].axes[a]);
    answer_counts[set.answers[i]]++;
  }
  auto yes_t = torch::tensor(yes_labels), axes_t = torch::tensor(axis_labels).view({N, 4});
  std::string majority;
  int best = -1;
  for (const auto& [a, n] : answer_counts)
    if (n > best) best = n, majority = a;

  // The camera the records come from: the runtime shows the supervisor that camera.
  std::string camera;
  for (const std::string& d : o.data) {
    const std::string c = failure_data_camera(d);
    if (!camera.empty() && !c.empty() && c != camera)
      throw DataError("train supervisor: '" + d + "' holds " + c + " images, an earlier directory " + camera +
                      " images; train on one camera");
    if (camera.empty()) camera = c;
  }

  // The sim task families the records come from (the cross-platform evaluation tells seen from
  // unseen ones); null when any directory is not sim data.
  nlohmann::json families = nlohmann::json::array();
  {
    std::set<std::string> all;
    bool known = true;
    for (const std::string& d : o.data) {
      const auto f = failure_data_families(d);
      known = known && !f.empty();
      all.insert(f.begin(), f.end());
    }
    if (known)
      for (const auto& f : all) families.push_back(f);
    else
      families = nullptr;
  }

  SupervisorNet net(tokenizer.size(), o.word_input == "positions", set.views);
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(o.lr).weight_decay(1e-4));
  const int start = run.restore(net.ptr(), optimizer);
  write_json_atomic((fs::path(o.out) / "config.json").string(),
                    {{"kind", "supervisor"},
                     {"camera", camera.empty() ? nlohmann::json(nullptr) : nlohmann::json(camera)},
                     {"language", to_json(lang)},
                     {"families", families},
                     {"model",
                      {{"image_size", kImage},
                       {"max_words", kWords},
                       {"word_input", o.word_input},
                       {"views", set.views},
                       {"vocab", tokenizer.size()},
                       {"decoder", "constrained: Yes/No head + per-axis {none, +small, +large, -small, -large}"}}},
                     {"train",
                      {{"data", o.data},
                       {"records", N},
                       {"steps", o.steps},
                       {"batch", o.batch},
                       {"seed", o.seed},
                       {"lr", o.lr},
                       {"sample", o.sample},
                       {"weight_decay", 1e-4},
                       {"augment", "shift 4 px, brightness and contrast 10%"},
                       {"majority_answer", majority}}}});
  write_json_atomic((fs::path(o.out) / "tokenizer.json").string(), tokenizer.to_json());
  // The mean loss of the last tenth of the steps (at most 100) against the answers' frequencies
  // alone (frequency_loss): it learned when it is below kLearnedFraction of that.
  const std::size_t recent_steps = static_cast<std::size_t>(std::clamp(o.steps / 10, 1, 100));
  constexpr double kLearnedFraction = 0.5;
  std::vector<double> recent = resuming ? logged_losses(o.out, start, recent_steps) : std::vector<double>{};
  Progress progress("train supervisor", "steps", o.steps);
  net->train();
  double last = 0;
  // --sample balanced: the batch's first half drawn from the Yes records, the rest from the No ones.
  std::vector<int64_t> yes_rows, no_rows;
  for (int i = 0; i < N; ++i) (yes_labels[i] ? yes_rows : no_rows).push_back(i);
  const bool balanced = o.sample == "balanced" && !yes_rows.empty() && !no_rows.empty();
  const auto yes_index = torch::tensor(yes_rows), no_index = torch::tensor(no_rows);
  const double prior = frequency_loss(yes_labels, axis_labels, balanced);
  auto draw = [&]() {
    const int64_t b = std::min(o.batch, N);
    if (!balanced) return torch::randint(0, N, {b}, gen, torch::kInt64);
    const int64_t half = std::max<int64_t>(1, b / 2);
    auto y = yes_index.index_select(0, torch::randint(0, yes_index.size(0), {half}, gen, torch::kInt64));
    auto n = no_index.index_select(0, torch::randint(0, no_index.size(0), {b - half}, gen, torch::kInt64));
    return torch::cat({y, n});
  };
  for (int step = start; step < o.steps; ++step) {
    auto idx = draw();
    auto images = prepare_images(set.images.index_select(0, idx), true, gen);
    auto [yes, axes] = net->forward(images, words.index_select(0, idx), events.index_select(0, idx));
    auto target_axes = axes_t.index_select(0, idx);
    // Axis heads learn only from "No" records: a "Yes" says nothing about the axes.
    auto no_mask = (yes_t.index_select(0, idx) == 0).to(torch::kFloat32);
    auto axis_loss =
        torch::nn::functional::cross_entropy(axes.reshape({-1, kClasses}), target_axes.reshape({-1}),
                                             torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kNone))
            .view({-1, 4})
            .mean(1);
    auto loss = torch::nn::functional::cross_entropy(yes, yes_t.index_select(0, idx)) +
                (axis_loss * no_mask).sum() / no_mask.sum().clamp_min(1.0);
    optimizer.zero_grad();
    loss.backward();
    optimizer.step();
    last = loss.item<double>();
    recent.push_back(last);
    if (recent.size() > recent_steps) recent.erase(recent.begin());
    run.log(step + 1, last);
    if ((step + 1) % o.checkpoint_every == 0 || step + 1 == o.steps) run.checkpoint(net.ptr(), optimizer, step + 1);
    progress.update(step + 1);
  }
  progress.finish();
  save_atomic((fs::path(o.out) / "model.pt").string(), [&](const std::string& p) { torch::save(net, p); });
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  double recent_loss = last;
  if (!recent.empty()) {
    recent_loss = 0;
    for (double l : recent) recent_loss += l;
    recent_loss /= static_cast<double>(recent.size());
  }
  const bool learned = recent_loss < kLearnedFraction * prior;
  const nlohmann::json result = {{"records", N},
                                 {"steps", o.steps},
                                 {"final_loss", last},
                                 {"recent_loss", recent_loss},
                                 {"recent_steps", recent.size()},
                                 {"frequency_loss", prior},
                                 {"answers", answer_counts.size()},
                                 {"majority_answer", majority},
                                 {"learned", learned},
                                 {"wall_s", wall}};
  write_json_atomic((fs::path(o.out) / "train_result.json").string(), result);
  return result;
}

std::unique_ptr<SupervisorBackend> load_supervisor(const std::string& dir, int threads) {
  return std::make_unique<EmbeddedSupervisor>(dir, threads);
}

}  // namespace fpc::learn
