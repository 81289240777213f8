#!/usr/bin/env bash
# The replica on LIBERO, end to end on CPUs: the scripted expert's demos of a suite (drawn fast,
# init states DEMO_INITS), the embedded policy trained on them (one per seed in SEEDS), the
# supervisor trained on the first seed's policy's own LIBERO rollouts (init states FAIL_INITS,
# keyframes labelled by the oracle), and fpc.libero eval of each policy on held-out init states
# (EVAL_INITS) with that supervisor, its configurations paired.
# Every step is skipped when its output exists, so a rerun continues.
# Usage: scripts/libero_replica.sh [SUITE] [WORK_DIR]
#   env: TASKS (0-9), DEMO_INITS (30-49), FAIL_INITS (10-29; none: the supervisor on gen-data alone),
#        EVAL_INITS (0-9), SEEDS ("0 1 2"),
#        STEPS (10000), SUP_STEPS (3000), SUP_RECIPES ("uniform:0 uniform:1 uniform:2 balanced:0":
#        the supervisor's --sample:--seed, tried in turn until one has learned),
#        ORACLE_RULE (outcome: the failures' labels and fpc-oracle),
#        CONFIGS (no-supervisor,fpc,fpc-oracle,latest,mean), SUPERVISOR (default: the one trained here),
#        JOBS (2: processes that split the tasks),
#        VARIANT (a name: the failures, supervisor and eval folders get the suffix _VARIANT, so a
#        second supervisor recipe runs beside the first on the same demos and policies; the eval
#        keeps the no-supervisor episodes of the folders without the suffix, --reuse, when those
#        ran on scenes seeded per episode)
set -euo pipefail
cd "$(dirname "$0")/.."
suite=${1:-libero_spatial}
work=${2:-out/libero_replica/$suite}
tasks=${TASKS:-0-9}
jobs=${JOBS:-2}
oracle_rule=${ORACLE_RULE:-outcome}
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-${MUJOCO_GL:-egl}}
export PYTHONPATH=build/python${PYTHONPATH:+:$PYTHONPATH}
py=.venv/bin/python
v=${VARIANT:+_$VARIANT}
mkdir -p "$work"

# Waits for every background process of a step; a step one of whose processes failed (a crash, an
# error) stops the script before its "done" mark, naming the process's log, so a rerun runs it again.
wait_all() {  # wait_all STEP LOG_PATTERN
  local failed=0 pid
  for pid in $(jobs -p); do
    wait "$pid" || failed=1
  done
  if [ "$failed" = 1 ]; then
    echo "scripts/libero_replica.sh: a process of the $1 step failed (see $2); rerun to run the step again" >&2
    exit 1
  fi
}

# The task list split into JOBS comma lists, one process each.
split_tasks() {
  $py - "$tasks" "$jobs" <<'EOF'
import sys
from fpc.libero import parse_range
tasks, jobs = parse_range(sys.argv[1], 1000, "tasks"), int(sys.argv[2])
for j in range(jobs):
    part = tasks[j::jobs]
    if part:
        print(",".join(map(str, part)))
EOF
}

# 1. Demos: the expert's successful episodes, both cameras at 128 x 128 drawn fast.
if [ ! -f "$work/demos/done" ]; then
  i=0
  for part in $(split_tasks); do
    $py -m fpc.libero record --suite "$suite" --tasks "$part" --inits "${DEMO_INITS:-30-49}" --render 128 \
      --render-mode fast --out "$work/demos/part$i" > "$work/demos_part$i.log" 2>&1 &
    i=$((i + 1))
  done
  wait_all demos "$work/demos_part*.log"
  touch "$work/demos/done"
fi
demos=$(ls "$work"/demos/part*/*_demo.hdf5)

# 2. A policy per seed (the shipped recipe, wrist camera).
for seed in ${SEEDS:-0 1 2}; do
  if [ ! -f "$work/policy_s$seed/model.pt" ]; then
    build/fpc train policy --hdf5 $demos --out "$work/policy_s$seed" --seed "$seed" --steps "${STEPS:-10000}"
  fi
done

# 3. The supervisor: gen-data on the demos (the paper's generator; --delta state, the pose
#    difference, since LIBERO's actions are deltas) and the first seed's policy's rollouts, each
#    keyframe labelled by the oracle (ORACLE_RULE: outcome, the gripper change tried ahead in
#    LIBERO's physics, which the fourth slice chose on tuning init states; Large corrections left out); the
#    supervisor's recipe of fpc's sim on both (FAIL_INITS=none: on gen-data alone, the paper's
#    generator without sim-annotated failures).
seeds=(${SEEDS:-0 1 2})
first=${seeds[0]}
fail_inits=${FAIL_INITS:-10-29}
failures=()
if [ "$fail_inits" != none ] && [ ! -f "$work/failures$v/done" ]; then
  i=0
  for part in $(split_tasks); do
    rm -rf "$work/failures$v/part$i"
    $py -m fpc.libero failures --suite "$suite" --tasks "$part" --inits "$fail_inits" \
      --policy "$work/policy_s$first" --oracle-rule "$oracle_rule" --out "$work/failures$v/part$i" \
      > "$work/failures${v}_part$i.log" 2>&1 &
    i=$((i + 1))
  done
  wait_all failures "$work/failures${v}_part*.log"
  touch "$work/failures$v/done"
fi
if [ "$fail_inits" != none ]; then failures=("$work"/failures$v/part*); fi
if [ ! -f "$work/gen_data/fpc_failure.jsonl" ]; then
  build/fpc gen-data --hdf5 $demos --spec libero --camera image_1 --delta state --out "$work/gen_data" --quiet
fi
# A supervisor that has not learned (train_result.json: learned false; the mean loss of its last
# steps not below half of what the answers' frequencies alone give) is trained again with the next
# of SUP_RECIPES (--sample:--seed; by default three seeds of uniform batches, then batches half Yes
# and half No); each that did not learn is kept beside it as supervisor$v.SAMPLE-seedK, and a rerun
# skips those. The choice reads only the supervisor's own training, never an eval init state.
if [ -z "${SUPERVISOR:-}" ] && [ ! -f "$work/supervisor$v/model.pt" ]; then
  recipes=(${SUP_RECIPES:-uniform:0 uniform:1 uniform:2 balanced:0})
  for ((k = 0; k < ${#recipes[@]}; k++)); do
    sample=${recipes[k]%%:*} sup_seed=${recipes[k]##*:}
    kept="$work/supervisor$v.$sample-seed$sup_seed"
    last=$((k + 1 == ${#recipes[@]}))
    if [ "$last" = 0 ] && [ -f "$kept/train_result.json" ]; then continue; fi
    rm -rf "$work/supervisor$v"
    build/fpc train supervisor --data "$work/gen_data" "${failures[@]}" --out "$work/supervisor$v" \
      --steps "${SUP_STEPS:-3000}" --batch 64 --sample "$sample" --seed "$sup_seed"
    if [ "$last" = 1 ] || $py -c 'import json, sys
sys.exit(not json.load(open(sys.argv[1]))["learned"])' "$work/supervisor$v/train_result.json"; then break; fi
    rm -rf "$kept"
    mv "$work/supervisor$v" "$kept"
  done
fi
supervisor=${SUPERVISOR:-$work/supervisor$v}

# 4. Each policy on the held-out init states, every configuration on the same ones. A folder
#    whose results have other configurations is run again: eval keeps its episodes and runs only
#    the new configurations.
configs=${CONFIGS:-no-supervisor,fpc,fpc-oracle,latest,mean}
same_configs() {
  [ -f "$1/results.json" ] && $py -c 'import json, sys
sys.exit(json.load(open(sys.argv[1]))["configs"] != sys.argv[2].split(","))' "$1/results.json" "$configs"
}
for seed in ${SEEDS:-0 1 2}; do
  if ! same_configs "$work/eval_s$seed$v"; then
    i=0
    for part in $(split_tasks); do
      reuse=()
      # (only a run whose scenes were seeded per episode, as every run since 2026-12-22: its
      # episodes are the ones this run would make)
      if [ -n "$v" ] && [ -f "$work/eval_s$seed/part$i/episodes.jsonl" ] &&
        grep -q '"scenes"' "$work/eval_s$seed/part$i/run.json"; then reuse=(--reuse "$work/eval_s$seed/part$i"); fi
      $py -m fpc.libero eval --suite "$suite" --tasks "$part" --inits "${EVAL_INITS:-0-9}" \
        --policy "$work/policy_s$seed" --supervisor "$supervisor" --oracle-rule "$oracle_rule" \
        --configs "$configs" "${reuse[@]}" \
        --out "$work/eval_s$seed$v/part$i" > "$work/eval_s${seed}${v}_part$i.log" 2>&1 &
      i=$((i + 1))
    done
    wait_all eval "$work/eval_s${seed}${v}_part*.log"
    $py -m fpc.libero merge --out "$work/eval_s$seed$v" "$work"/eval_s$seed$v/part*
  fi
done
# Every seed's table together, of the configurations asked for now (an earlier seed may have more).
$py -m fpc.libero merge --out "$work/eval_all$v" --configs "$configs" "$work"/eval_s?$v/part*
cat "$work/eval_all$v/results.md"
