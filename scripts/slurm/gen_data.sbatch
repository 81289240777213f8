#!/usr/bin/env bash
# The failure dataset over a directory tree of RLDS datasets, as a Slurm array job: task I of N
# runs `fpc gen-data --shard I/N` on every dataset under ROOT (each directory holding a
# dataset_info.json, e.g. bridge_dataset/1.0.0), into OUT/<dataset path>/shards/I. Finished shards
# are skipped, so a failed or preempted array is resubmitted as it is. Join the shards with
# merge.sbatch, submitted with --dependency=afterok on this job (README, "Slurm").
#
#   jid=$(sbatch --parsable --array=0-15 scripts/slurm/gen_data.sbatch ROOT OUT [gen-data options...])
#   sbatch --dependency=afterok:$jid scripts/slurm/merge.sbatch gen-data OUT
#
# fpc is $FPC, else `fpc` on PATH, else build/fpc (sbatch passes the environment on).
#SBATCH --job-name=fpc-gen-data
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=08:00:00
#SBATCH --output=fpc-gen-data-%A_%a.log
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: sbatch --array=0-N scripts/slurm/gen_data.sbatch ROOT OUT [gen-data options...]" >&2; exit 2; }
root=$1 out=$2
shift 2
fpc=${FPC:-$(command -v fpc || echo build/fpc)}
: "${SLURM_ARRAY_TASK_ID:?not inside a Slurm array job: submit with sbatch --array=0-N}"
# An RLDS (TFDS) version directory holds dataset_info.json and features.json (a gen-data output
# has only the former). OUT must not be inside ROOT: gen-data refuses an output inside an input.
mapfile -t datasets < <(find -L "$root" -name features.json -printf '%h\n' | sort |
  while read -r d; do [ -f "$d/dataset_info.json" ] && echo "$d"; done)
[ ${#datasets[@]} -gt 0 ] || { echo "gen_data.sbatch: no RLDS dataset (dataset_info.json + features.json) under $root" >&2; exit 1; }
for d in "${datasets[@]}"; do
  rel=$(realpath -s --relative-to="$root" "$d")  # -s: the path under ROOT, not where its links lead
  echo "task $SLURM_ARRAY_TASK_ID: $d"
  "$fpc" gen-data --rlds "$d" --out "$out/$rel/shards/$SLURM_ARRAY_TASK_ID" --shard slurm --skip-done \
    --no-preview "$@"
done
