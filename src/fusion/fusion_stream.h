// One episode of fusion: the chunk history (per-episode state) together with a fuser
// (configuration). Each step: push the chunk predicted now, get the fused action for now.
// Allocates only when constructed.
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "core/chunk_history.h"
#include "fusion/fuser.h"

namespace fpc {

class FusionStream {
 public:
  FusionStream(const FusionConfig& config, int horizon);

  // Adds the chunk predicted at this step (horizon rows) and returns the fused action.
  Action step(std::span<const Action> chunk);
  void reset() {
    history_.clear();
    fused_ = 0;
  }
  // The last step's predictions' agreement (pose_agreement, whatever the method; it does not
  // change the fused action): NaN before a step, or with one prediction.
  double agreement() const;

  const ChunkHistory& history() const { return history_; }
  const Fuser& fuser() const { return *fuser_; }

 private:
  std::unique_ptr<Fuser> fuser_;
  ChunkHistory history_;
  std::vector<Action> scratch_;
  int fused_ = 0;  // predictions fused at the last step (scratch_'s first rows)
  double eps_;
};

}  // namespace fpc
