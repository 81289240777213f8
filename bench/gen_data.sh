#!/usr/bin/env bash
# Throughput of `fpc gen-data` on >= 100 MB of RLDS shards (copies of the bundled Bridge shard)
# from a warm page cache, side by side in one run with `cat FILES > /dev/null` and the
# straightforward Python pipeline (bench/python_gen_data.py), fpc with one thread, with
# --threads (default: every core), and as 2 processes via --shard; the outputs of 1 and N
# threads are compared byte for byte.
# Usage: bench/gen_data.sh [COPIES=100] [BUILD_DIR=build]
set -euo pipefail
cd "$(dirname "$0")/.."
copies=${1:-100}
fpc=${2:-build}/fpc
src=data/rlds/bridge_dataset/1.0.0
shard=$src/bridge_dataset-train.tfrecord-00000-of-00001
work=$(mktemp -d /tmp/fpc_bench_gen_data.XXXXXX)
trap 'rm -rf "$work"' EXIT
ds=$work/bridge_dataset/1.0.0
mkdir -p "$ds"
cp $src/features.json "$ds/"
size=$(stat -c %s "$shard")
/usr/bin/python3 - "$src/dataset_info.json" "$ds/dataset_info.json" "$copies" "$size" <<'PY'
import json, sys
info = json.load(open(sys.argv[1]))
n, size = int(sys.argv[3]), int(sys.argv[4])
info["splits"] = [dict(info["splits"][0], shardLengths=["25"] * n, numBytes=str(n * size))]
json.dump(info, open(sys.argv[2], "w"), indent=2)
PY
for i in $(seq 0 $((copies - 1))); do
  cp "$shard" "$ds/$(printf 'bridge_dataset-train.tfrecord-%05d-of-%05d' "$i" "$copies")"
done
files=("$ds"/bridge_dataset-train.tfrecord-*)
bytes=$((size * copies))
cat "${files[@]}" > /dev/null; cat "${files[@]}" > /dev/null  # warm the page cache

now() { date +%s.%N; }
best() {  # best wall time of N runs of a command
  local n=$1; shift
  local b=
  for _ in $(seq "$n"); do
    rm -rf "$work"/out*
    local t0; t0=$(now); "$@"; local t1; t1=$(now)
    b=$(echo "$t0 $t1 ${b:-1e9}" | awk '{d=$2-$1; print (d<$3)?d:$3}')
  done
  echo "$b"
}
gen1() { "$fpc" gen-data --rlds "$ds" --out "$work/out" --quiet --threads 1; }
gent() { "$fpc" gen-data --rlds "$ds" --out "$work/out" --quiet; }
gen2() {
  "$fpc" gen-data --rlds "$ds" --out "$work/out0" --shard 0/2 --quiet --threads 1 &
  "$fpc" gen-data --rlds "$ds" --out "$work/out1" --shard 1/2 --quiet --threads 1 &
  wait
}
python_pipeline() { /usr/bin/python3 bench/python_gen_data.py "$ds" "$work/out" 2>/dev/null; }
catall() { cat "${files[@]}" > /dev/null; }

t_cat=$(best 5 catall)
t_fpc=$(best 3 gen1)
t_fpct=$(best 3 gent)
t_fpc2=$(best 3 gen2)
t_py=$(best 2 python_pipeline)
records=$( (gen1 && wc -l < "$work/out/fpc_failure.jsonl") )
mv "$work/out" "$work/ref"
gent
same=$(diff -r -q "$work/ref" "$work/out" > /dev/null && echo "identical" || echo "DIFFERENT")
rm -rf "$work/ref"
awk -v b="$bytes" -v c="$t_cat" -v f="$t_fpc" -v ft="$t_fpct" -v f2="$t_fpc2" -v p="$t_py" -v n="$copies" \
  -v r="$records" -v cores="$(nproc)" -v same="$same" 'BEGIN {
  mb = b / 1e6
  printf "input: %d shards, %.1f MB, %d episodes, %d records written; %d cores\n", n, mb, n * 25, r, cores
  printf "%-44s %8.3f s %9.1f MB/s\n", "cat FILES > /dev/null", c, mb / c
  printf "%-44s %8.3f s %9.1f MB/s\n", "python pipeline (1 process)", p, mb / p
  printf "%-44s %8.3f s %9.1f MB/s\n", "fpc gen-data --threads 1", f, mb / f
  printf "%-44s %8.3f s %9.1f MB/s\n", "fpc gen-data (default: a thread per core)", ft, mb / ft
  printf "%-44s %8.3f s %9.1f MB/s\n", "fpc gen-data (2 processes, --shard, 1 thread)", f2, mb / f2
  printf "fpc / python: %.1fx (1 thread %.1fx)   fpc / cat: %.2f   outputs of 1 and %d threads: %s\n",
    p / ft, p / f, c / ft, cores, same
}'
