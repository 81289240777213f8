// The Fuser interface: turns the predictions available for the current step,
// predictions[k] = a_t^(k) (k = 0 the newest), into the one action executed.
// Fusers are immutable configuration; the per-episode chunk history lives outside them.
#pragma once

#include <memory>
#include <span>
#include <string_view>

#include "core/action.h"
#include "fusion/fusion_config.h"

namespace fpc {

class Fuser {
 public:
  virtual ~Fuser() = default;
  // predictions must be non-empty; predictions[0] is the newest. Never allocates.
  virtual Action fuse(std::span<const Action> predictions) const = 0;
  virtual FusionMethod method() const = 0;
};

// Validates the config and builds the fuser for config.method.
std::unique_ptr<Fuser> make_fuser(const FusionConfig& config);

// The individual methods, for callers that want them without the virtual call.
Action fuse_dual_stream(std::span<const Action> predictions, double alpha, double lambda, double beta, double eps);
Action fuse_latest(std::span<const Action> predictions);
Action fuse_mean(std::span<const Action> predictions);
Action fuse_act(std::span<const Action> predictions, double k);
Action fuse_adaptive(std::span<const Action> predictions, double alpha, double eps);

// How much the predictions for this step agree: the mean of dual-stream's sim_k (Algorithm 1: the
// pose's cosine similarity of a_t^(k) with the newest a_t^(0)) over k >= 1; NaN with fewer than two.
double pose_agreement(std::span<const Action> predictions, double eps);

}  // namespace fpc
