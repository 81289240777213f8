#include "core/chunk_history.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace fpc {

ChunkHistory::ChunkHistory(int horizon, int capacity) : horizon_(horizon), capacity_(capacity) {
  if (horizon < 1) throw std::invalid_argument("chunk history: horizon must be >= 1, got " + std::to_string(horizon));
  if (capacity < 1)
    throw std::invalid_argument("chunk history: capacity (history N) must be >= 1, got " + std::to_string(capacity));
  rows_.resize(static_cast<std::size_t>(horizon) * capacity);
}

int ChunkHistory::available() const { return std::min({size_, capacity_, horizon_}); }

void ChunkHistory::push(std::span<const Action> chunk) {
  if (static_cast<int>(chunk.size()) != horizon_)
    throw std::invalid_argument("chunk history: chunk has " + std::to_string(chunk.size()) + " rows, expected " +
                                std::to_string(horizon_));
  newest_ = (newest_ + 1) % capacity_;
  std::copy(chunk.begin(), chunk.end(), rows_.begin() + static_cast<std::ptrdiff_t>(newest_) * horizon_);
  size_ = std::min(size_ + 1, capacity_);
}

void ChunkHistory::clear() {
  size_ = 0;
  newest_ = -1;
}

const Action& ChunkHistory::prediction(int k) const {
  const int slot = (newest_ - k + capacity_) % capacity_;
  return rows_[static_cast<std::size_t>(slot) * horizon_ + k];
}

int ChunkHistory::gather(std::span<Action> out) const {
  const int n = available();
  if (static_cast<int>(out.size()) < n)
    throw std::invalid_argument("chunk history: gather buffer holds " + std::to_string(out.size()) + ", need " +
                                std::to_string(n));
  for (int k = 0; k < n; ++k) out[k] = prediction(k);
  return n;
}

}  // namespace fpc
