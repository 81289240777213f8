#!/usr/bin/env bash
# Joins the shards gen_data.sbatch or eval.sbatch wrote under OUT: every directory holding a
# shards/ directory gets merged/ beside it (`fpc gen-data merge` or `fpc eval merge`). Submit it
# with --dependency=afterok:ARRAY_JOB; if a shard failed, this job never starts: resubmit the
# array as it was (finished shards are skipped), then this.
#
#   sbatch --dependency=afterok:$jid scripts/slurm/merge.sbatch gen-data|eval OUT
#SBATCH --job-name=fpc-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=02:00:00
#SBATCH --output=fpc-merge-%j.log
#SBATCH --kill-on-invalid-dep=yes
set -euo pipefail
[ $# -eq 2 ] && { [ "$1" = gen-data ] || [ "$1" = eval ]; } ||
  { echo "usage: sbatch scripts/slurm/merge.sbatch gen-data|eval OUT" >&2; exit 2; }
kind=$1 out=$2
fpc=${FPC:-$(command -v fpc || echo build/fpc)}
mapfile -t parents < <(find "$out" -type d -name shards -printf '%h\n' | sort)
[ ${#parents[@]} -gt 0 ] || { echo "merge.sbatch: no shards/ directory under $out" >&2; exit 1; }
for d in "${parents[@]}"; do
  mapfile -t shards < <(find "$d/shards" -mindepth 1 -maxdepth 1 -type d | sort -V)
  echo "merging ${#shards[@]} shards -> $d/merged"
  if [ "$kind" = gen-data ]; then
    "$fpc" gen-data merge "${shards[@]}" --out "$d/merged"
  else
    "$fpc" eval merge "${shards[@]}" --out "$d/merged" >/dev/null
  fi
done
