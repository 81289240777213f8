// A policy exported as TorchScript (torch.jit.script / trace in Python), loaded with
// torch::jit::load. The contract (docs/torchscript.md):
//   forward(image: Tensor[1, 3, H, W] float32 RGB in [0, 1], instruction: str) -> Tensor[K, 7]
// K >= 1 actions, row 0 for the current step, in fpc's conventions (base-frame end-effector
// deltas in metres/radians, gripper g in [0, 1] with 1 = closed). fpc binarises g at 0.5.
#include <torch/script.h>

#include "core/error.h"
#include "learn/learn_api.h"
#include "learn/torch_util.h"

namespace fpc::learn {

namespace {

class TorchScriptPolicy final : public PolicyBackend {
 public:
  TorchScriptPolicy(const std::string& path, int threads) {
    set_threads(threads);
    try {
      module_ = torch::jit::load(path);
    } catch (const c10::Error& e) {
      throw DataError("'" + path + "': not a TorchScript module (" + e.what_without_backtrace() + ")");
    }
    module_.eval();
    path_ = path;
  }
  std::vector<Action> predict(const PolicyObservation& obs, std::uint64_t) override {
    if (obs.images.size() != 1) throw std::invalid_argument("TorchScript policy: expects exactly one camera image");
    const std::uint8_t* rgb = obs.images[0];
    const int width = obs.width, height = obs.height;
    const std::string& instruction = obs.instruction;
    torch::NoGradGuard no_grad;
    auto image = torch::from_blob(const_cast<std::uint8_t*>(rgb), {height, width, 3}, torch::kUInt8)
                     .permute({2, 0, 1})
                     .to(torch::kFloat32)
                     .div(255.0)
                     .unsqueeze(0)
                     .contiguous();
    torch::Tensor out;
    try {
      out = module_.forward({image, instruction}).toTensor().to(torch::kFloat32).contiguous();
    } catch (const c10::Error& e) {
      throw DataError("'" + path_ + "': forward(image, instruction) failed: " + e.what_without_backtrace());
    }
    if (out.dim() != 2 || out.size(1) != 7 || out.size(0) < 1)
      throw DataError("'" + path_ + "': forward returned shape " + c10::str(out.sizes()) + ", expected [K, 7]");
    std::vector<Action> actions(static_cast<std::size_t>(out.size(0)));
    auto acc = out.accessor<float, 2>();
    for (int k = 0; k < out.size(0); ++k) {
      for (int d = 0; d < 7; ++d) actions[k][d] = acc[k][d];
      actions[k].gripper() = actions[k].gripper() > 0.5 ? 1.0 : 0.0;
      horizon_ = static_cast<int>(out.size(0));
    }
    return actions;
  }
  int horizon() const override { return horizon_; }
  std::vector<std::string> cameras() const override { return {"image_0"}; }

 private:
  torch::jit::script::Module module_;
  std::string path_;
  int horizon_ = 0;
};

}  // namespace

std::unique_ptr<PolicyBackend> load_torchscript_policy(const std::string& path, int threads) {
  return std::make_unique<TorchScriptPolicy>(path, threads);
}

}  // namespace fpc::learn
