#!/usr/bin/env bash
# Wall time to record 100 expert episodes (25 per task family, 128x128 image_0 + wrist camera,
# JPEG, RLDS) with 1 and 2 parallel jobs, and the same recording's bytes compared between them.
# Usage: bench/sim_record.sh [BUILD_DIR=build]
set -euo pipefail
cd "$(dirname "$0")/.."
fpc=${1:-build}/fpc
work=$(mktemp -d /tmp/fpc_bench_sim.XXXXXX)
trap 'rm -rf "$work"' EXIT
for jobs in 1 2; do
  t0=$(date +%s.%N)
  "$fpc" sim record --task all --episodes 25 --seed 0 --out "$work/j$jobs" --jobs "$jobs" --quiet
  t1=$(date +%s.%N)
  steps=$(/usr/bin/python3 -c "import json; s=json.load(open('$work/j$jobs/fpc_sim_summary.json')); print(int(sum(v['episodes']*v['mean_steps'] for v in s['tasks'].values())))")
  awk -v a="$t0" -v b="$t1" -v j="$jobs" -v s="$steps" 'BEGIN { printf "100 episodes, %d steps, --jobs %d: %.1f s (%.0f steps/s)\n", s, j, b - a, s / (b - a) }'
done
cmp -s "$work/j1/fpc_sim-train.tfrecord-00000-of-00001" "$work/j2/fpc_sim-train.tfrecord-00000-of-00001" &&
  echo "identical bytes with 1 and 2 jobs" || echo "RECORDINGS DIFFER between 1 and 2 jobs"
"$fpc" sim record --task all --episodes 25 --seed 0 --out "$work/j2" --jobs 2 | tail -4
