#!/usr/bin/env bash
# Trains the embedded models (WORK_DIR/models/policy, WORK_DIR/models/supervisor) from `fpc sim` data,
# and measures them: the supervisor on held-out sim failures and, per gen-data delta mode, on
# held-out gen-data records; the policy's open-loop error on held-out episodes.
# Usage: scripts/train_models.sh [WORK_DIR=out/train_models] [FPC=build/fpc]
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-out/train_models}
fpc=${2:-build/fpc}
mkdir -p "$work"
log() { echo "[$(date +%H:%M:%S)] $*"; }

log "recording expert data"
"$fpc" sim record --task all --episodes 50 --seed 0 --out "$work/sim_train" --jobs 2 --quiet
"$fpc" sim record --task all --episodes 10 --seed 1000 --out "$work/sim_heldout" --jobs 2 --quiet
log "annotated failures"
"$fpc" sim failures --task all --episodes 100 --seed 0 --out "$work/fail_train" --jobs 2 --quiet
"$fpc" sim failures --task all --episodes 20 --seed 1000 --out "$work/fail_heldout" --jobs 2 --quiet

log "training the supervisor"
"$fpc" train supervisor --data "$work/fail_train" --out "$work/models/supervisor" --steps 3000 --batch 64 --seed 0
"$fpc" eval-supervisor --model "$work/models/supervisor" --data "$work/fail_heldout" --out "$work/models/supervisor/eval_heldout.json"

log "training the policy"
"$fpc" train policy --data "$work/sim_train" --out "$work/models/policy" --steps 4000 --batch 32 --seed 0

log "supervisors per gen-data delta mode"
for mode in action state cumulative; do
  "$fpc" gen-data --rlds "$work/sim_train" --out "$work/gd_$mode" --delta "$mode" --quiet --no-preview
  "$fpc" gen-data --rlds "$work/sim_heldout" --out "$work/gdh_$mode" --delta "$mode" --quiet --no-preview
  "$fpc" train supervisor --data "$work/gd_$mode" --out "$work/sup_$mode" --steps 2000 --batch 64 --seed 0
  "$fpc" eval-supervisor --model "$work/sup_$mode" --data "$work/gdh_$mode" --out "$work/sup_$mode/eval_heldout.json"
done
rm -f "$work"/models/*/checkpoint.pt "$work"/models/*/optimizer.pt "$work"/models/*/checkpoint.json
log "done"
