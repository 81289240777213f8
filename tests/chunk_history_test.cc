#include "core/chunk_history.h"

#include <gtest/gtest.h>

#include <vector>

namespace fpc {
namespace {

// A chunk whose row k is tagged (step predicted at, k) so gathers can be checked by eye.
std::vector<Action> tagged_chunk(int predicted_at, int horizon) {
  std::vector<Action> chunk(horizon);
  for (int k = 0; k < horizon; ++k) {
    chunk[k][0] = predicted_at;
    chunk[k][1] = k;
  }
  return chunk;
}

TEST(ChunkHistory, GathersRowKOfTheChunkPredictedKStepsAgo) {
  ChunkHistory h(/*horizon=*/4, /*capacity=*/4);
  for (int t = 0; t < 10; ++t) {
    h.push(tagged_chunk(t, 4));
    ASSERT_EQ(h.available(), std::min(t + 1, 4));
    for (int k = 0; k < h.available(); ++k) {
      EXPECT_EQ(h.prediction(k)[0], t - k) << "t=" << t << " k=" << k;
      EXPECT_EQ(h.prediction(k)[1], k);
    }
  }
}

TEST(ChunkHistory, AvailableIsLimitedByHorizonAndCapacity) {
  ChunkHistory short_chunks(/*horizon=*/2, /*capacity=*/5);
  ChunkHistory short_history(/*horizon=*/5, /*capacity=*/2);
  for (int t = 0; t < 6; ++t) {
    short_chunks.push(tagged_chunk(t, 2));
    short_history.push(tagged_chunk(t, 5));
  }
  EXPECT_EQ(short_chunks.available(), 2);
  EXPECT_EQ(short_history.available(), 2);
  EXPECT_EQ(short_history.prediction(1)[0], 4);
  EXPECT_EQ(short_history.prediction(1)[1], 1);
}

TEST(ChunkHistory, GatherCopiesInOrderNewestFirst) {
  ChunkHistory h(3, 3);
  h.push(tagged_chunk(0, 3));
  h.push(tagged_chunk(1, 3));
  std::vector<Action> out(3);
  ASSERT_EQ(h.gather(out), 2);
  EXPECT_EQ(out[0][0], 1);
  EXPECT_EQ(out[0][1], 0);
  EXPECT_EQ(out[1][0], 0);
  EXPECT_EQ(out[1][1], 1);
}

TEST(ChunkHistory, ClearForgetsEverything) {
  ChunkHistory h(3, 3);
  h.push(tagged_chunk(0, 3));
  h.clear();
  EXPECT_EQ(h.available(), 0);
  h.push(tagged_chunk(7, 3));
  EXPECT_EQ(h.prediction(0)[0], 7);
}

TEST(ChunkHistory, RejectsBadShapes) {
  EXPECT_THROW(ChunkHistory(0, 3), std::invalid_argument);
  EXPECT_THROW(ChunkHistory(3, 0), std::invalid_argument);
  ChunkHistory h(3, 3);
  EXPECT_THROW(h.push(tagged_chunk(0, 2)), std::invalid_argument);
  h.push(tagged_chunk(0, 3));
  h.push(tagged_chunk(1, 3));
  std::vector<Action> small(1);
  EXPECT_THROW(h.gather(small), std::invalid_argument);
}

}  // namespace
}  // namespace fpc
