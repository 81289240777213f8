#include "learn/torch_util.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>

#include "core/atomic_file.h"
#include "core/shard.h"

namespace fpc::learn {

torch::Tensor image_tensor(const std::uint8_t* rgb, int width, int height, int size) {
  return image_tensor(rgb, width, height, size, size);
}

torch::Tensor image_tensor(const std::uint8_t* rgb, int width, int height, int out_height, int out_width) {
  auto t = torch::from_blob(const_cast<std::uint8_t*>(rgb), {height, width, 3}, torch::kUInt8)
               .permute({2, 0, 1})
               .to(torch::kFloat32)
               .unsqueeze(0);
  if (width != out_width || height != out_height)
    t = torch::nn::functional::interpolate(t, torch::nn::functional::InterpolateFuncOptions()
                                                  .size(std::vector<int64_t>{out_height, out_width})
                                                  .mode(torch::kBilinear)
                                                  .align_corners(false));
  return t.squeeze(0).round().clamp(0, 255).to(torch::kUInt8).contiguous();
}

torch::Tensor prepare_images(const torch::Tensor& images, bool augment, torch::Generator& gen) {
  auto x = images.to(torch::kFloat32) / 255.0;
  if (!augment) return x;
  const auto B = x.size(0), H = x.size(2), W = x.size(3);
  auto padded =
      torch::nn::functional::pad(x, torch::nn::functional::PadFuncOptions({4, 4, 4, 4}).mode(torch::kReplicate));
  auto shifts = torch::randint(0, 9, {B, 2}, gen, torch::kInt64);
  std::vector<torch::Tensor> crops;
  crops.reserve(B);
  for (int64_t b = 0; b < B; ++b) {
    const auto dy = shifts[b][0].item<int64_t>(), dx = shifts[b][1].item<int64_t>();
    crops.push_back(padded[b].slice(1, dy, dy + H).slice(2, dx, dx + W));
  }
  x = torch::stack(crops);
  auto brightness = 1 + 0.2 * (torch::rand({B, 1, 1, 1}, gen) - 0.5);
  auto contrast = 1 + 0.2 * (torch::rand({B, 1, 1, 1}, gen) - 0.5);
  auto mean = x.mean({1, 2, 3}, true);
  return ((x - mean) * contrast + mean * brightness).clamp(0, 1);
}

int set_threads(int threads) {
  const int n = threads > 0 ? threads : available_cores();
  torch::set_num_threads(n);
  return n;
}

void save_atomic(const std::string& path, const std::function<void(const std::string&)>& save) {
  const std::string temp = path + ".tmp." + std::to_string(::getpid());
  save(temp);
  std::filesystem::rename(temp, path);
}

void write_json_atomic(const std::string& path, const nlohmann::json& j) { write_file_atomic(path, j.dump(2) + "\n"); }

nlohmann::json read_json_file(const std::string& path) { return nlohmann::json::parse(read_file(path)); }

TrainingRun::TrainingRun(std::string dir, bool resume)
    : dir_(std::move(dir)),
      resuming_(resume && std::filesystem::exists(std::filesystem::path(dir_) / "checkpoint.pt")),
      start_(std::chrono::steady_clock::now()) {
  const std::string log = (std::filesystem::path(dir_) / "train_log.jsonl").string();
  if (!resuming_) std::filesystem::remove(log);
  log_.open(log, std::ios::app);
}

int TrainingRun::restore(const std::shared_ptr<torch::nn::Module>& net, torch::optim::Optimizer& optimizer) {
  if (!resuming_) return 0;
  const std::filesystem::path d(dir_);
  torch::load(net, (d / "checkpoint.pt").string());
  torch::load(optimizer, (d / "optimizer.pt").string());
  return read_json_file((d / "checkpoint.json").string()).at("step");
}

void TrainingRun::checkpoint(const std::shared_ptr<torch::nn::Module>& net, const torch::optim::Optimizer& optimizer,
                             int step) {
  log_.flush();
  const std::filesystem::path d(dir_);
  save_atomic((d / "checkpoint.pt").string(), [&](const std::string& p) { torch::save(net, p); });
  save_atomic((d / "optimizer.pt").string(), [&](const std::string& p) { torch::save(optimizer, p); });
  write_json_atomic((d / "checkpoint.json").string(), {{"step", step}});
}

void TrainingRun::log(int step, double loss) {
  // The process's minor page faults so far: a heap that is mapped and unmapped every step shows
  // here as thousands a step (bench/train_step.sh reads it).
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  log_ << nlohmann::json{{"step", step}, {"loss", loss}, {"wall_s", wall_seconds()}, {"minor_faults", usage.ru_minflt}}
              .dump()
       << "\n";
}

double TrainingRun::wall_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

}  // namespace fpc::learn
