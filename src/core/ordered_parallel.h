// Runs n independent jobs on a few threads and hands their results back in job order on the
// calling thread, so output is identical for any thread count. Each thread builds its own state
// once (a MuJoCo scene and a renderer, say). The first exception stops the run and is rethrown.
#pragma once

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

namespace fpc {

// make_state() -> State (per thread); work(State&, k) -> Result; consume(k, Result&&) in order.
template <typename MakeState, typename Work, typename Consume>
void ordered_parallel(int n, int threads, MakeState make_state, Work work, Consume consume) {
  using State = decltype(make_state());
  using Result = decltype(work(std::declval<State&>(), 0));
  if (threads <= 1 || n <= 1) {  // on the calling thread: no hand-offs
    if (n <= 0) return;
    State state = make_state();
    for (int k = 0; k < n; ++k) consume(k, work(state, k));
    return;
  }
  std::vector<std::optional<Result>> slots(static_cast<std::size_t>(n));
  std::mutex mutex;
  std::condition_variable ready;
  std::atomic<int> next{0};
  std::exception_ptr failure;
  auto worker = [&] {
    try {
      State state = make_state();
      for (int k = next++; k < n; k = next++) {
        Result r = work(state, k);
        std::lock_guard<std::mutex> lock(mutex);
        slots[k] = std::move(r);
        ready.notify_all();
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      if (!failure) failure = std::current_exception();
      next = n;
      ready.notify_all();
    }
  };
  std::vector<std::thread> pool;
  for (int j = 0; j < std::max(1, std::min(threads, n)); ++j) pool.emplace_back(worker);
  try {
    for (int k = 0; k < n; ++k) {
      Result r;
      {
        std::unique_lock<std::mutex> lock(mutex);
        ready.wait(lock, [&] { return slots[k].has_value() || failure; });
        if (!slots[k]) break;
        r = std::move(*slots[k]);
        slots[k].reset();
      }
      consume(k, std::move(r));
    }
  } catch (...) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (!failure) failure = std::current_exception();
      next = n;
    }
    for (auto& t : pool) t.join();
    std::rethrow_exception(failure);
  }
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace fpc
