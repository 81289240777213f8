#!/usr/bin/env bash
# The README's LIBERO table again, in one command.
# Usage: scripts/libero_table.sh [--full] [SUITE ...]
#   (default) the reduced table: each suite's shipped policy and supervisor (models/libero/SUITE) on
#             init states 0-1 of every task the shipped models were trained for, the four
#             configurations (no supervisor, FPC, latest, mean) paired: about 10 minutes a suite on
#             2 cores. SUITE: those fpc ships models for (default: all of them).
#   --full    the table as the README reports it: scripts/libero_replica.sh's whole recipe per suite
#             (demos, three training seeds, the supervisor, init states 0-9), hours a suite; every
#             step resumes, so a rerun continues. SUITE: libero_spatial, libero_object, libero_goal.
# Writes out/libero_table/{reduced,full}/: an eval folder a suite and summary.md (the table), which
# it prints. Needs scripts/setup.sh --libero.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-${MUJOCO_GL:-egl}}
export PYTHONPATH=build/python${PYTHONPATH:+:$PYTHONPATH}
py=.venv/bin/python
if [ ! -x "$py" ] || ! "$py" -c 'import libero' 2> /dev/null; then
  echo "scripts/libero_table.sh: no LIBERO in .venv: run scripts/setup.sh --libero first" >&2
  exit 1
fi
if [ ! -d build/python/fpc/libero ]; then
  echo "scripts/libero_table.sh: no build/python/fpc: run scripts/setup.sh first" >&2
  exit 1
fi
full=0
if [ "${1:-}" = --full ]; then
  full=1
  shift
fi
jobs=$(nproc)
configs=no-supervisor,fpc,latest,mean

if [ "$full" = 0 ]; then
  out=out/libero_table/reduced
  suites=("$@")
  [ ${#suites[@]} = 0 ] && mapfile -t suites < <($py -m fpc.libero shipped | cut -f1)
  dirs=()
  for suite in "${suites[@]}"; do
    # the tasks the shipped models were trained for (models/libero/SUITE/recipe.json); an error
    # naming the suites fpc ships models for when SUITE is not one
    tasks=$($py -m fpc.libero shipped --suite "$suite" --tasks)
    $py -m fpc.libero eval --suite "$suite" --tasks "$tasks" --inits 0-1 --configs "$configs" \
      --oracle-rule outcome --jobs "$jobs" --out "$out/$suite" > /dev/null
    dirs+=("$out/$suite")
  done
else
  out=out/libero_table/full
  suites=("$@")
  [ ${#suites[@]} = 0 ] && suites=(libero_spatial libero_object libero_goal)
  dirs=()
  for suite in "${suites[@]}"; do
    w=$out/$suite
    case $suite in
      libero_spatial) # a folder a seed, each with its own failures (init states 10-19) and supervisor
        for seed in 0 1 2; do
          SEEDS=$seed FAIL_INITS=10-19 CONFIGS=$configs JOBS=$jobs scripts/libero_replica.sh "$suite" "${w}_s$seed"
        done
        $py -m fpc.libero merge --out "$w/eval_all" "$w"_s?/eval_s?/part* > /dev/null ;;
      libero_object) # the paper's generator alone: the supervisor on gen-data of the demos
        SEEDS="0 1 2" FAIL_INITS=none CONFIGS=$configs JOBS=$jobs scripts/libero_replica.sh "$suite" "$w" ;;
      libero_goal) # its six pick-and-place tasks; the supervisor also on seed 0's failures (10-29)
        TASKS=1,2,4,6,8,9 SEEDS="0 1 2" FAIL_INITS=10-29 CONFIGS=$configs JOBS=$jobs \
          scripts/libero_replica.sh "$suite" "$w" ;;
      *)
        echo "scripts/libero_table.sh --full: no recipe for $suite (libero_spatial, libero_object, libero_goal)" >&2
        exit 1 ;;
    esac
    dirs+=("$w/eval_all")
  done
fi
$py -m fpc.libero summary --out "$out/summary.md" "${dirs[@]}"
