#!/usr/bin/env bash
# The test suite under AddressSanitizer + UndefinedBehaviorSanitizer, in its own build directory
# (build-asan; -O1, line tables), after the Release suite. libtorch, MuJoCo and the other Debian
# libraries run uninstrumented; fpc's own code is checked. Left out: fuzz_smoke (its targets are
# sanitized builds already), slurm_test (the same fpc runs as in gen_data_cli_test and
# eval_shard_test, through Slurm), python_module_test, libero_eval_test, libero_taxonomy_test and
# libero_bad_input_test and simpler_test (a sanitized module inside an uninstrumented python needs
# the runtime preloaded) and pip_install_test
# (a Release wheel).
# Usage: scripts/sanitize.sh [ctest arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --all --no-build
dir=build-asan
# Paths under the checkout hash relative, so a fresh clone reuses the compiler cache.
export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
if [ ! -f "$dir/build.ninja" ]; then
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=None -DCMAKE_C_FLAGS="-O1 -g1" -DCMAKE_CXX_FLAGS="-O1 -g1" \
    -DFPC_SANITIZE=address,undefined
fi
cmake --build "$dir" -j"$(nproc)"
# Leak checking is on. intercept_tls_get_addr=0: GCC 12's libasan predates the fix for
# google/sanitizers#1267 (LeakSanitizer's tracer faulted, signal 11, walking the dynamic TLS of
# libtorch's OpenMP threads at exit). The cost: a pointer kept only in the thread-local storage of
# a library loaded later with dlopen would be reported as a leak (a false report, never a missed
# leak). Leaks in uninstrumented Debian libraries are listed in scripts/lsan.supp; none of fpc's.
export ASAN_OPTIONS="detect_leaks=1:intercept_tls_get_addr=0:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=0"
export LSAN_OPTIONS="suppressions=$PWD/scripts/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
ctest --test-dir "$dir" --output-on-failure -j"$(nproc)" --timeout 1800 \
  -E '^(fuzz_smoke|slurm_test|python_module_test|libero_eval_test|libero_taxonomy_test|libero_bad_input_test|simpler_test|pip_install_test)$' "$@"
