#include <malloc.h>

#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "core/module.h"
#include "learn/learn_api.h"

namespace fpc::learn {

namespace {

// libtorch and OpenBLAS (Debian's openblas-openmp) share one GNU OpenMP pool, whose threads spin
// for up to ~300k iterations after each parallel region (OMP_WAIT_POLICY's default). On an idle
// machine that saves microseconds; when anything else runs (a robot's computer always has
// something), the spinning workers compete with it and with each other for the cores: measured on
// a 2-core VM with one core busy, a batch-32 training step went 183 -> 543 ms and a 10-step chunk
// 12.5 -> 125 ms with the default policy, against 228 ms and 21 ms with PASSIVE (bench/busy_core.sh).
// libgomp reads the variable once, when it is loaded, and the learn module is the first thing in
// fpc that loads it; so it is set here, before dlopen, unless the user chose a policy.
void configure_thread_pools() { ::setenv("OMP_WAIT_POLICY", "PASSIVE", /*overwrite=*/0); }

bool glibc_malloc_tunables() {
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  return tunables && std::strstr(tunables, "glibc.malloc.");
}

// A training step allocates and frees tensors of 0.1-40 MB by the hundred. glibc serves every
// block above its mmap threshold (128 kB at start, raised only as such blocks are freed, to at
// most 32 MB) with a fresh mmap and returns it with munmap, and trims the heap's top above 128 kB,
// so the next step faults the same pages in again: in a VM a page fault costs microseconds. On the
// 2-core VM a batch-32 policy training step took 189 ms with glibc's defaults and 145 ms with the
// heap kept (342 vs 186 ms beside a busy core; bench/train_step.sh), and the two-view supervisor,
// whose first convolution's activations are 38 MB at batch 64, 0.83 s a step with the threshold at
// 32 MB against 0.15 s at 256 MB. So blocks up to 256 MB come from the heap, and up to 512 MB of
// freed heap stays mapped for the next step. A user's own malloc settings (MALLOC_*_ variables or
// glibc.malloc tunables) win.
void configure_allocator() {
  if (std::getenv("MALLOC_MMAP_THRESHOLD_") || std::getenv("MALLOC_TRIM_THRESHOLD_") || glibc_malloc_tunables()) return;
  ::mallopt(M_MMAP_THRESHOLD, 256 << 20);
  ::mallopt(M_TRIM_THRESHOLD, 512 << 20);
}

}  // namespace

// The policy's training splits each step's batch over long-lived threads (policy_train.cc).
// glibc gives each such thread its own arena, made of heaps of at most 64 MB; when a step's
// blocks no longer fit the thread's heap, glibc maps a new one, and when they are freed it
// unmaps the emptied heap whatever the trim threshold, so the next step faults the same pages in
// again. Training the shipped recipe (with --target-weight) this came to 30k page faults a second
// and 0.18 s a step, against 0 faults and 0.107 s with one arena for all threads
// (docs/paper-notes.md). The main arena grows with brk and keeps its freed memory up to the
// trim threshold, so with it as the only arena nothing is unmapped. Set before any thread
// allocates; a user's MALLOC_ARENA_MAX or glibc.malloc tunables win.
void configure_training_allocator() {
  if (std::getenv("MALLOC_ARENA_MAX") || glibc_malloc_tunables()) return;
  ::mallopt(M_ARENA_MAX, 1);
}

const LearnApi& learn_api() {
  static const LearnApi* api = [] {
    configure_thread_pools();
    configure_allocator();
    return reinterpret_cast<const LearnApi* (*)()>(load_module_entry("learn", "fpc_learn_api"))();
  }();
  return *api;
}

}  // namespace fpc::learn
