#!/usr/bin/env bash
# The test suite under AddressSanitizer + UndefinedBehaviorSanitizer, in its own build directory
# (build-asan; -O1, line tables), after the Release suite. libtorch, MuJoCo and the other Debian
# libraries run uninstrumented; fpc's own code is checked. Left out: fuzz_smoke (its targets are
# sanitized builds already), slurm_test (the same fpc runs as in gen_data_cli_test and
# eval_shard_test, through Slurm) and python_module_test (a sanitized module inside an
# uninstrumented python needs the runtime preloaded).
# Usage: scripts/sanitize.sh [ctest arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --no-build
dir=build-asan
# Paths under the checkout hash relative, so a fresh clone reuses the compiler cache.
export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
if [ ! -f "$dir/build.ninja" ]; then
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=None -DCMAKE_C_FLAGS="-O1 -g1" -DCMAKE_CXX_FLAGS="-O1 -g1" \
    -DFPC_SANITIZE=address,undefined
fi
cmake --build "$dir" -j"$(nproc)"
# Leak checking is off: LeakSanitizer's tracer crashed (signal 11) at the exit of a process with
# libtorch's OpenMP threads (fpc train supervisor); with it on, every leak reported was Mesa's
# (scripts/lsan.supp). Edit detect_leaks below to look again.
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=0"
export LSAN_OPTIONS="suppressions=$PWD/scripts/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
ctest --test-dir "$dir" --output-on-failure -j"$(nproc)" --timeout 1800 \
  -E '^(fuzz_smoke|slurm_test|python_module_test)$' "$@"
