// The chunk history: the last N action chunks a policy predicted, one per control step.
// A chunk predicted at step t-k holds, in row k, that prediction's action for step t:
// a_t^(k) (paper Sec. 3.3). This is per-episode state; it allocates only when constructed.
#pragma once

#include <span>
#include <vector>

#include "core/action.h"

namespace fpc {

class ChunkHistory {
 public:
  // horizon: rows per chunk (H); capacity: chunks kept (N). Both >= 1.
  ChunkHistory(int horizon, int capacity);

  int horizon() const { return horizon_; }
  int capacity() const { return capacity_; }
  int size() const { return size_; }
  // Predictions available for the current step: min(size, N, H).
  int available() const;

  // Adds the chunk predicted at the current step; it must have exactly horizon() rows.
  void push(std::span<const Action> chunk);
  void clear();

  // a_t^(k): row k of the chunk pushed k steps ago, 0 <= k < available().
  const Action& prediction(int k) const;
  // Writes a_t^(0..available()-1) into out (which must hold that many) and returns the count.
  int gather(std::span<Action> out) const;

 private:
  int horizon_;
  int capacity_;
  int size_ = 0;
  int newest_ = -1;           // slot of the newest chunk in the ring
  std::vector<Action> rows_;  // capacity_ chunks of horizon_ rows
};

}  // namespace fpc
