#!/usr/bin/env bash
# Trains the embedded models from `fpc sim` data and measures them: the policy first (the shipped
# supervisor learns from its rollouts), then the supervisor on held-out sim failures (wrist
# camera: the shipped models/supervisor; third-person camera: comparison) and,
# per gen-data delta mode, on held-out gen-data records; the policy's open-loop error on held-out
# episodes. Models land in WORK_DIR/models; copy them to models/ to ship.
# Usage: scripts/train_models.sh [WORK_DIR=out/train_models] [FPC=build/fpc]
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-out/train_models}
fpc=${2:-build/fpc}
mkdir -p "$work"
log() { echo "[$(date +%H:%M:%S)] $*"; }

log "expert demonstrations (train: seeds 0-199 per family; held out: seeds 1000-1009)"
"$fpc" sim record --task all --episodes 200 --seed 0 --out "$work/sim_train" --jobs 2 --quiet
"$fpc" sim record --task all --episodes 10 --seed 1000 --out "$work/sim_heldout" --jobs 2 --quiet
log "DART demonstrations for the policy (noisy transit, clean labels; seeds 0-199 per family)"
"$fpc" sim record --task all --episodes 200 --seed 0 --noise 0.01 --out "$work/sim_dart" --jobs 2 --quiet
log "policy (the shipped recipe: wrist camera, FiLM by attention, 10000 steps)"
"$fpc" train policy --data "$work/sim_dart" --out "$work/models/policy" --cameras image_1 --steps 10000 --batch 32 \
    --film-input attention --seed 0
"$fpc" eval --policy "$work/models/policy" --tasks all --trials 6 --configs no-supervisor --out "$work/policy_check" --jobs 2

log "pose-labelled failures: the expert's displaced keyframes (train: seeds 0-99 per family; held out: 1000-1019)"
"$fpc" sim failures --label pose --task all --episodes 100 --seed 0 --camera wrist --out "$work/fail_wrist_pose_train" --jobs 2 --quiet
"$fpc" sim failures --label pose --task all --episodes 20 --seed 1000 --camera wrist --out "$work/fail_wrist_pose_heldout" --jobs 2 --quiet
log "pose-labelled failures: the policy's own rollout keyframes (train: seeds 300000-300099; held out: 400000-400024)"
"$fpc" sim failures --policy "$work/models/policy" --label pose --task all --episodes 100 --seed 300000 --camera wrist \
    --out "$work/rollouts_wrist_pose_train" --jobs 2 --quiet
"$fpc" sim failures --policy "$work/models/policy" --label pose --task all --episodes 25 --seed 400000 --camera wrist \
    --out "$work/rollouts_wrist_pose_heldout" --jobs 2 --quiet
log "supervisor on the wrist camera (shipped): both pose-labelled sets"
"$fpc" train supervisor --data "$work/fail_wrist_pose_train" "$work/rollouts_wrist_pose_train" --out "$work/models/supervisor" \
    --steps 3000 --batch 64 --seed 0
"$fpc" eval-supervisor --model "$work/models/supervisor" --data "$work/fail_wrist_pose_heldout" \
    --out "$work/models/supervisor/eval_heldout.json"
"$fpc" eval-supervisor --model "$work/models/supervisor" --data "$work/rollouts_wrist_pose_heldout" \
    --out "$work/models/supervisor/eval_heldout_rollouts.json"

log "physics-labelled failures (the previous recipe): the shipped supervisor on held-out wrist records (seeds 1000-1019)"
"$fpc" sim failures --task all --episodes 20 --seed 1000 --camera wrist --out "$work/fail_wrist_heldout" --jobs 2 --quiet
"$fpc" eval-supervisor --model "$work/models/supervisor" --data "$work/fail_wrist_heldout" --out "$work/supervisor_physics_heldout.json"
log "the third-person camera (comparison, physics labels)"
"$fpc" sim failures --task all --episodes 100 --seed 0 --camera image_0 --out "$work/fail_image_0_train" --jobs 2 --quiet
"$fpc" sim failures --task all --episodes 20 --seed 1000 --camera image_0 --out "$work/fail_image_0_heldout" --jobs 2 --quiet
"$fpc" train supervisor --data "$work/fail_image_0_train" --out "$work/sup_image_0" --steps 3000 --batch 64 --seed 0
"$fpc" eval-supervisor --model "$work/sup_image_0" --data "$work/fail_image_0_heldout" \
    --out "$work/sup_image_0/eval_heldout.json"

log "supervisors per gen-data delta mode"
for mode in action state cumulative; do
  "$fpc" gen-data --rlds "$work/sim_train" --out "$work/gd_$mode" --delta "$mode" --quiet --no-preview
  "$fpc" gen-data --rlds "$work/sim_heldout" --out "$work/gdh_$mode" --delta "$mode" --quiet --no-preview
  "$fpc" train supervisor --data "$work/gd_$mode" --out "$work/sup_$mode" --steps 2000 --batch 64 --seed 0
  "$fpc" eval-supervisor --model "$work/sup_$mode" --data "$work/gdh_$mode" --out "$work/sup_$mode/eval_heldout.json"
done
rm -f "$work"/models/*/checkpoint.pt "$work"/models/*/optimizer.pt "$work"/models/*/checkpoint.json
log "done"
