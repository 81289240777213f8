// Shared helpers of the libtorch translation units: images to tensors, atomic saves, threads,
// training logs.
#pragma once

#include <torch/torch.h>

#include <chrono>
#include <cstdint>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace fpc::learn {

// Decodes a JPEG/PNG-free RGB buffer into a [3, S, S] uint8 tensor, resized (bilinear).
torch::Tensor image_tensor(const std::uint8_t* rgb, int width, int height, int size);
// The same into [3, out_height, out_width].
torch::Tensor image_tensor(const std::uint8_t* rgb, int width, int height, int out_height, int out_width);
// uint8 [B, 3, H, W] -> float [0, 1]; with `augment`, random shifts (+-4 px) and brightness /
// contrast jitter (+-10%), drawn from `generator`.
torch::Tensor prepare_images(const torch::Tensor& images, bool augment, torch::Generator& generator);
int set_threads(int threads);  // 0: the available cores (libtorch's default is 1 here); returns the count
// Runs save(temp_path) (e.g. torch::save), then renames the file into place.
void save_atomic(const std::string& path, const std::function<void(const std::string&)>& save);
void write_json_atomic(const std::string& path, const nlohmann::json& j);

// A training run's files in its model directory: checkpoint.pt, optimizer.pt and
// checkpoint.json (the step) for --resume, and train_log.jsonl (loss and wall time per step).
class TrainingRun {
 public:
  // resume: continue from the directory's checkpoint if there is one; otherwise start afresh.
  TrainingRun(std::string dir, bool resume);
  bool resuming() const { return resuming_; }
  // Loads the checkpoint into net and optimizer; returns the step to continue from (0 afresh).
  int restore(const std::shared_ptr<torch::nn::Module>& net, torch::optim::Optimizer& optimizer);
  void checkpoint(const std::shared_ptr<torch::nn::Module>& net, const torch::optim::Optimizer& optimizer, int step);
  void log(int step, double loss);
  double wall_seconds() const;

 private:
  std::string dir_;
  bool resuming_;
  std::ofstream log_;
  std::chrono::steady_clock::time_point start_;
};
nlohmann::json read_json_file(const std::string& path);

}  // namespace fpc::learn
