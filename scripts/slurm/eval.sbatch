#!/usr/bin/env bash
# `fpc eval` as a Slurm array job: the (task, trial, configuration) grid split over the array's
# tasks (`--shard`), each into OUT/shards/I; finished shards are skipped on resubmission. With
# FPC_POLICIES (policy directories or servers, space-separated; e.g. one per training seed) the
# one array runs the grid for each: with P policies and an array of P x S tasks, task T runs
# shard T mod S of policy T div S into OUT/<policy name>/shards/I. Join with merge.sbatch.
#
#   jid=$(sbatch --parsable --array=0-7 scripts/slurm/eval.sbatch OUT [fpc eval options...])
#   sbatch --dependency=afterok:$jid scripts/slurm/merge.sbatch eval OUT
#
# fpc is $FPC, else `fpc` on PATH, else build/fpc (sbatch passes the environment on). Episodes
# run in parallel on the task's CPUs (--jobs $SLURM_CPUS_PER_TASK).
#SBATCH --job-name=fpc-eval
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --output=fpc-eval-%A_%a.log
set -euo pipefail
[ $# -ge 1 ] || { echo "usage: sbatch --array=0-N scripts/slurm/eval.sbatch OUT [fpc eval options...]" >&2; exit 2; }
out=$1
shift
fpc=${FPC:-$(command -v fpc || echo build/fpc)}
: "${SLURM_ARRAY_TASK_ID:?not inside a Slurm array job: submit with sbatch --array=0-N}"
jobs=${SLURM_CPUS_PER_TASK:-1}
if [ -z "${FPC_POLICIES:-}" ]; then
  exec "$fpc" eval --out "$out/shards/$SLURM_ARRAY_TASK_ID" --shard slurm --skip-done --jobs "$jobs" "$@"
fi
read -r -a policies <<<"$FPC_POLICIES"
shard=$("$fpc" shard-of slurm)  # "I N": this task's place in the whole array
read -r t n <<<"$shard"
p=${#policies[@]}
if [ $((n % p)) -ne 0 ]; then
  echo "eval.sbatch: the array has $n tasks, not a multiple of the ${p} policies in FPC_POLICIES" >&2
  exit 2
fi
s=$((n / p)) i=$((t % s)) policy=${policies[$((t / s))]}
name=$(basename "${policy%/}")
exec "$fpc" eval --policy "$policy" --out "$out/$name/shards/$i" --shard "$i/$s" --skip-done --jobs "$jobs" "$@"
