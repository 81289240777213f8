#!/usr/bin/env bash
# The policy's training step: `fpc train policy` (batch 32, the shipped recipe's network) on a
# small recording, milliseconds per step from its train_log.jsonl (steps 20-100, so loading and
# warm-up are left out), in three set-ups run in turn: fpc's default (the batch split over the
# threads, data parallel, and fpc's allocator settings), --step-parts 1 (one batch, intra-op
# threads), and --step-parts 1 with glibc's allocator defaults (kept when any glibc.malloc
# tunable is set: here the no-op glibc.malloc.perturb=0), which is how fpc trained before; idle
# and beside one process that keeps a core busy. Minor page faults a step (train_log.jsonl's
# minor_faults, steps 20-100) are printed under each line: thousands a step mean a heap mapped and
# unmapped every step, which this small recording may not provoke.
# Usage: bench/train_step.sh [BUILD_DIR=build] [ROUNDS=3] [THREADS=2]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
pairs=${2:-3}
threads=${3:-2}
work=$(mktemp -d /tmp/fpc_bench_step.XXXXXX)
busy_pid=
stop_busy() {
  if [ -n "$busy_pid" ]; then kill "$busy_pid" 2>/dev/null || true; wait "$busy_pid" 2>/dev/null || true; fi
  busy_pid=
}
trap 'stop_busy; rm -rf "$work"' EXIT
"$build/fpc" sim record --task all --episodes 4 --seed 0 --noise 0.01 --out "$work/sim" --quiet
step_ms() {  # $1: fpc|intra|glibc -> ms per step over steps 20-100
  local env_=(env -u GLIBC_TUNABLES) parts=0
  [ "$1" != fpc ] && parts=1
  [ "$1" = glibc ] && env_=(env GLIBC_TUNABLES=glibc.malloc.perturb=0)
  rm -rf "$work/m"
  "${env_[@]}" "$build/fpc" train policy --data "$work/sim" --out "$work/m" --steps 100 --threads "$threads" \
    --film-input attention --step-parts "$parts" --checkpoint-every 1000 >/dev/null 2>&1
  /usr/bin/python3 -c '
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print("%.1f" % ((rows[99]["wall_s"] - rows[19]["wall_s"]) / 80 * 1000))
with open(sys.argv[2], "a") as f:  # minor page faults a step: a heap mapped and unmapped every step
    f.write("%.0f\n" % ((rows[99]["minor_faults"] - rows[19]["minor_faults"]) / 80))' "$work/m/train_log.jsonl" "$work/faults_$1"
}
median() { tr ' ' '\n' | sort -g | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }'; }
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); $threads torch threads"
for load in idle busy; do
  [ "$load" = busy ] && { sh -c 'while :; do :; done' & busy_pid=$!; sleep 0.3; }
  f=() i=() g=()
  rm -f "$work"/faults_*
  for _ in $(seq "$pairs"); do
    f+=("$(step_ms fpc)")
    i+=("$(step_ms intra)")
    g+=("$(step_ms glibc)")
  done
  stop_busy
  mf=$(echo "${f[*]}" | median)
  mi=$(echo "${i[*]}" | median)
  mg=$(echo "${g[*]}" | median)
  ff=$(median < "$work/faults_fpc") fi=$(median < "$work/faults_intra") fg=$(median < "$work/faults_glibc")
  awk -v l="$load" -v f="$mf" -v i="$mi" -v g="$mg" -v fa="${f[*]}" -v ia="${i[*]}" -v ga="${g[*]}" \
    -v ff="$ff" -v fi="$fi" -v fg="$fg" 'BEGIN {
    printf "%-5s fpc %6.1f ms (%s) | --step-parts 1: %6.1f ms (%s) | and glibc malloc: %6.1f ms (%s) | %.2fx, %.2fx\n",
      l, f, fa, i, ia, g, ga, i / f, g / f
    printf "      minor page faults a step (median): %s | %s | %s\n", ff, fi, fg }'
done
