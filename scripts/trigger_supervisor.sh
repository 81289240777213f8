#!/usr/bin/env bash
# A supervisor trained for fpc's added triggers (issue 50 §4) on fpc's MuJoCo suite, measured:
# the shipped policy's rollouts asked by the paper's trigger and by hesitation and after-grasp,
# with regrasp (seeds 300000-300099 per family; the after-grasp questions labelled by physics,
# whether the grasp holds, the rest by the pose rule, as the shipped supervisor's), the expert's
# displaced keyframes beside them as the shipped recipe has, the supervisor trained on both, and
# scored against the shipped one on held-out rollouts (seeds 400000-400024: balanced accuracy and
# ROC-AUC per trigger, always-Yes beside); then the closed loop on the test seeds, paired. A second
# recipe (supervisor_added) keeps the shipped supervisor's data whole (its rollouts asked by the
# paper's trigger alone, seeds 300000...) and adds the rollouts above.
# Every step is skipped when its output exists, so a rerun continues.
# Usage: scripts/trigger_supervisor.sh [WORK_DIR=out/trigger_supervisor] [FPC=build/fpc]
#   env: EPISODES (100 training rollouts a family), TRIALS (24 test trials a family), SEED (0: the
#        supervisor's training seed), TRIGGERS (gripper,hesitation,after-grasp)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-out/trigger_supervisor}
fpc=${2:-build/fpc}
triggers=${TRIGGERS:-gripper,hesitation,after-grasp}
mkdir -p "$work"
log() { echo "[$(date +%H:%M:%S)] $*"; }
step() {  # step OUTPUT COMMAND...: runs the command unless OUTPUT exists
  local out=$1
  shift
  if [ ! -e "$out" ]; then "$@"; fi
}

log "the expert's displaced keyframes (seeds 0-99 a family, the shipped recipe's)"
step "$work/expert_train/fpc_failure.jsonl" "$fpc" sim failures --label pose --task all --episodes 100 --seed 0 \
  --camera wrist --out "$work/expert_train" --jobs 2 --quiet
log "the shipped policy's rollouts with $triggers and regrasp (train: 300000..., held out: 400000...)"
step "$work/rollouts_train/fpc_failure.jsonl" "$fpc" sim failures --policy models/policy --label pose \
  --triggers "$triggers" --regrasp --task all --episodes "${EPISODES:-100}" --seed 300000 --camera wrist \
  --out "$work/rollouts_train" --jobs 2 --quiet
step "$work/rollouts_heldout/fpc_failure.jsonl" "$fpc" sim failures --policy models/policy --label pose \
  --triggers "$triggers" --regrasp --task all --episodes 25 --seed 400000 --camera wrist \
  --out "$work/rollouts_heldout" --jobs 2 --quiet
log "the supervisor (the shipped recipe: 3000 steps, batch 64)"
step "$work/supervisor/model.pt" "$fpc" train supervisor --data "$work/expert_train" "$work/rollouts_train" \
  --out "$work/supervisor" --steps 3000 --batch 64 --seed "${SEED:-0}"
log "held out: the shipped supervisor and this one, per trigger"
step "$work/heldout_shipped.json" "$fpc" eval-supervisor --model models/supervisor --data "$work/rollouts_heldout" \
  --out "$work/heldout_shipped.json"
step "$work/heldout_trained.json" "$fpc" eval-supervisor --model "$work/supervisor" --data "$work/rollouts_heldout" \
  --out "$work/heldout_trained.json"
log "closed loop, test seeds: the shipped supervisor and this one, paired with no supervisor"
"$fpc" eval --split test --trials "${TRIALS:-24}" --skip-done --configs no-supervisor,fpc,fpc+hesitation+regrasp \
  --out "$work/test_shipped"
"$fpc" eval --split test --trials "${TRIALS:-24}" --skip-done --supervisor-model "$work/supervisor" \
  --configs no-supervisor,fpc,fpc+hesitation+regrasp --out "$work/test_trained"
log "the second recipe: the shipped supervisor's data whole (its rollouts asked by the paper's trigger alone) and the rollouts above"
step "$work/rollouts_paper/fpc_failure.jsonl" "$fpc" sim failures --policy models/policy --label pose --task all \
  --episodes "${EPISODES:-100}" --seed 300000 --camera wrist --out "$work/rollouts_paper" --jobs 2 --quiet
step "$work/supervisor_added/model.pt" "$fpc" train supervisor --data "$work/expert_train" "$work/rollouts_paper" \
  "$work/rollouts_train" --out "$work/supervisor_added" --steps 3000 --batch 64 --seed "${SEED:-0}"
step "$work/heldout_added.json" "$fpc" eval-supervisor --model "$work/supervisor_added" \
  --data "$work/rollouts_heldout" --out "$work/heldout_added.json"
"$fpc" eval --split test --trials "${TRIALS:-24}" --skip-done --supervisor-model "$work/supervisor_added" \
  --configs no-supervisor,fpc,fpc+hesitation+regrasp --out "$work/test_added"
log "done"
