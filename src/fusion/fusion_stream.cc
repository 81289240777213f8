#include "fusion/fusion_stream.h"

#include <algorithm>

namespace fpc {

FusionStream::FusionStream(const FusionConfig& config, int horizon)
    : fuser_(make_fuser(config)),
      history_(horizon, config.history_for(horizon)),
      scratch_(static_cast<std::size_t>(std::min(horizon, config.history_for(horizon)))),
      eps_(config.eps) {}

Action FusionStream::step(std::span<const Action> chunk) {
  history_.push(chunk);
  fused_ = history_.gather(scratch_);
  return fuser_->fuse(std::span<const Action>(scratch_.data(), static_cast<std::size_t>(fused_)));
}

double FusionStream::agreement() const {
  return pose_agreement(std::span<const Action>(scratch_.data(), static_cast<std::size_t>(fused_)), eps_);
}

}  // namespace fpc
