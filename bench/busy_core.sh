#!/usr/bin/env bash
# Threads on a machine that is not idle: a batch-32 training step (`fpc train policy`, 2 torch
# threads, 30 steps on 2 recorded episodes) and a 10-step chunk (bench_learn, 1 thread as `fpc
# eval` runs it, and 2 threads), each
# on an idle machine and beside one process that keeps a core busy, with GNU OpenMP's default
# wait policy (spin, then sleep) and with fpc's (OMP_WAIT_POLICY=PASSIVE, set by fpc itself
# unless the user sets the variable; an empty value keeps libgomp's default).
# Usage: bench/busy_core.sh [BUILD_DIR=build]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
work=$(mktemp -d /tmp/fpc_bench_busy.XXXXXX)
busy_pid=
stop_busy() {
  if [ -n "$busy_pid" ]; then kill "$busy_pid" 2>/dev/null || true; wait "$busy_pid" 2>/dev/null || true; fi
  busy_pid=
}
trap 'stop_busy; rm -rf "$work"' EXIT
"$build/fpc" sim record --task all --episodes 2 --seed 0 --out "$work/sim" --quiet
run() {  # $1: idle|busy, $2: default|fpc
  [ "$1" = busy ] && { sh -c 'while :; do :; done' & busy_pid=$!; sleep 0.3; }
  local policy=(env -u OMP_WAIT_POLICY)
  [ "$2" = default ] && policy=(env OMP_WAIT_POLICY=)
  local train chunk1 chunk2
  train=$("${policy[@]}" "$build/fpc" train policy --data "$work/sim" --out "$work/m" --steps 30 --threads 2 \
    --checkpoint-every 1000 2>&1 | sed -n 's/.*30 steps in \([0-9.]*\) s.*/\1/p')
  local chunk_env=(env OMP_WAIT_POLICY=)
  [ "$2" = fpc ] && chunk_env=(env OMP_WAIT_POLICY=PASSIVE)
  chunk() {
    "${chunk_env[@]}" FPC_THREADS=$1 "$build/bench/bench_learn" --benchmark_filter='BM_PolicyChunkInference/10' \
      --benchmark_min_time=2 --benchmark_format=csv 2>/dev/null | awk -F, '/BM_/ { print $3 }'
  }
  chunk1=$(chunk 1)
  chunk2=$(chunk 2)
  stop_busy
  awk -v w="$1" -v p="$2" -v t="$train" -v c1="$chunk1" -v c2="$chunk2" 'BEGIN {
    printf "%-5s %-8s train step (2 threads) %5.0f ms   chunk: 1 thread %5.1f ms, 2 threads %5.1f ms\n",
      w, p, 1000 * t / 30, c1, c2 }'
}
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
for load in idle busy; do for policy in default fpc; do run "$load" "$policy"; done; done
