// Shared helpers of the libtorch translation units: images to tensors, atomic saves, threads,
// training logs.
#pragma once

#include <torch/torch.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace fpc::learn {

// Decodes a JPEG/PNG-free RGB buffer into a [3, S, S] uint8 tensor, resized (bilinear).
torch::Tensor image_tensor(const std::uint8_t* rgb, int width, int height, int size);
// uint8 [B, 3, S, S] -> float [0, 1]; with `augment`, random shifts (+-4 px) and brightness /
// contrast jitter (+-10%), drawn from `generator`.
torch::Tensor prepare_images(const torch::Tensor& images, bool augment, torch::Generator& generator);
void set_threads(int threads);  // 0: all cores (libtorch's default is 1 here)
// Runs save(temp_path) (e.g. torch::save), then renames the file into place.
void save_atomic(const std::string& path, const std::function<void(const std::string&)>& save);
void write_json_atomic(const std::string& path, const nlohmann::json& j);
nlohmann::json read_json_file(const std::string& path);

}  // namespace fpc::learn
