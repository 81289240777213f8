#!/usr/bin/env bash
# The replica on SIMPLER's WidowX tasks, end to end on CPUs: the scripted expert's demos from drawn
# placements (python -m fpc.simpler record, RLDS in Bridge's layout), the embedded policy trained on
# them (one per seed in SEEDS, the third-view camera, the only one SIMPLER's WidowX has), the
# supervisor trained on gen-data of the demos (the paper's generator, --spec bridge), and
# python -m fpc.simpler eval of each policy on SimplerEnv's 24 episodes a task, the configurations
# paired. Every step is skipped when its output exists, so a rerun continues.
# Usage: scripts/simpler_replica.sh [WORK_DIR]
#   env: TASKS (all), DEMOS (24 a task), DEMO_SEED (1000), SEEDS ("0 1 2"), STEPS (10000),
#        SUP_STEPS (3000), CONFIGS (no-supervisor,fpc,latest,mean), EPISODES (0-23), JOBS (2)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-out/simpler_replica}
py=.venv-simpler/bin/python
jobs=${JOBS:-2}
if [ ! -x "$py" ]; then
  echo "scripts/simpler_replica.sh: no $py: run scripts/setup.sh --simpler first" >&2
  exit 1
fi
mkdir -p "$work"

# 1. Demos.
if [ ! -f "$work/demos/dataset_info.json" ]; then
  $py -m fpc.simpler record --tasks "${TASKS:-all}" --demos "${DEMOS:-24}" --seed "${DEMO_SEED:-1000}" --jobs "$jobs" \
    --out "$work/demos"
fi

# 2. A policy per seed (the shipped recipe but the camera).
for seed in ${SEEDS:-0 1 2}; do
  if [ ! -f "$work/policy_s$seed/model.pt" ]; then
    build/fpc train policy --data "$work/demos" --spec bridge --cameras image_0 --out "$work/policy_s$seed" \
      --seed "$seed" --steps "${STEPS:-10000}"
  fi
done

# 3. The supervisor: the paper's generator on the demos (its --delta action), trained.
if [ ! -f "$work/gen_data/fpc_failure.jsonl" ]; then
  build/fpc gen-data --rlds "$work/demos" --spec bridge --camera image_0 --out "$work/gen_data"
fi
if [ ! -f "$work/supervisor/model.pt" ]; then
  build/fpc train supervisor --data "$work/gen_data" --out "$work/supervisor" --steps "${SUP_STEPS:-3000}"
fi

# 4. Each policy in SimplerEnv's loop, the configurations paired.
for seed in ${SEEDS:-0 1 2}; do
  if [ ! -f "$work/eval_s$seed/results.md" ]; then
    $py -m fpc.simpler eval --policy "$work/policy_s$seed" --supervisor "$work/supervisor" \
      --configs "${CONFIGS:-no-supervisor,fpc,latest,mean}" --tasks "${TASKS:-all}" --episodes "${EPISODES:-0-23}" \
      --seed "$((seed * 100000))" --jobs "$jobs" --out "$work/eval_s$seed"
  fi
done
cat "$work"/eval_s*/results.md
