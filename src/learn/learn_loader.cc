#include <cstdlib>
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

}  // namespace

const LearnApi& learn_api() {
  static const LearnApi* api = [] {
    configure_thread_pools();
    return reinterpret_cast<const LearnApi* (*)()>(load_module_entry("learn", "fpc_learn_api"))();
  }();
  return *api;
}

}  // namespace fpc::learn
