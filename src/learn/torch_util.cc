#include "learn/torch_util.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <thread>

#include "core/atomic_file.h"

namespace fpc::learn {

torch::Tensor image_tensor(const std::uint8_t* rgb, int width, int height, int size) {
  auto t = torch::from_blob(const_cast<std::uint8_t*>(rgb), {height, width, 3}, torch::kUInt8)
               .permute({2, 0, 1})
               .to(torch::kFloat32)
               .unsqueeze(0);
  if (width != size || height != size)
    t = torch::nn::functional::interpolate(t, torch::nn::functional::InterpolateFuncOptions()
                                                  .size(std::vector<int64_t>{size, size})
                                                  .mode(torch::kBilinear)
                                                  .align_corners(false));
  return t.squeeze(0).round().clamp(0, 255).to(torch::kUInt8).contiguous();
}

torch::Tensor prepare_images(const torch::Tensor& images, bool augment, torch::Generator& gen) {
  auto x = images.to(torch::kFloat32) / 255.0;
  if (!augment) return x;
  const auto B = x.size(0), S = x.size(2);
  auto padded =
      torch::nn::functional::pad(x, torch::nn::functional::PadFuncOptions({4, 4, 4, 4}).mode(torch::kReplicate));
  auto shifts = torch::randint(0, 9, {B, 2}, gen, torch::kInt64);
  std::vector<torch::Tensor> crops;
  crops.reserve(B);
  for (int64_t b = 0; b < B; ++b) {
    const auto dy = shifts[b][0].item<int64_t>(), dx = shifts[b][1].item<int64_t>();
    crops.push_back(padded[b].slice(1, dy, dy + S).slice(2, dx, dx + S));
  }
  x = torch::stack(crops);
  auto brightness = 1 + 0.2 * (torch::rand({B, 1, 1, 1}, gen) - 0.5);
  auto contrast = 1 + 0.2 * (torch::rand({B, 1, 1, 1}, gen) - 0.5);
  auto mean = x.mean({1, 2, 3}, true);
  return ((x - mean) * contrast + mean * brightness).clamp(0, 1);
}

void set_threads(int threads) {
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  torch::set_num_threads(n);
}

void save_atomic(const std::string& path, const std::function<void(const std::string&)>& save) {
  const std::string temp = path + ".tmp." + std::to_string(::getpid());
  save(temp);
  std::filesystem::rename(temp, path);
}

void write_json_atomic(const std::string& path, const nlohmann::json& j) { write_file_atomic(path, j.dump(2) + "\n"); }

nlohmann::json read_json_file(const std::string& path) { return nlohmann::json::parse(read_file(path)); }

}  // namespace fpc::learn
