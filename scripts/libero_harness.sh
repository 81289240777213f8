#!/usr/bin/env bash
# A policy in openpi's own LIBERO harness (examples/libero/main.py, unchanged, from $FPC_PEERS or
# ../shared/peers; tests/libero_harness.py only cuts the suite to TASKS) through `fpc serve`, and
# the harness's outcomes beside fpc.libero eval's on the same task and init state.
# Usage: scripts/libero_harness.sh SUITE POLICY OUT [EVAL_DIR]
#   POLICY: what `fpc serve --policy` takes (a model directory, a server URL with POLICY_SPEC).
#   OUT: harness.log (the harness's own log), serve_episodes.jsonl (`fpc serve --log`), videos/.
#   EVAL_DIR: an fpc.libero eval folder (its part* folders or itself) to pair the outcomes with.
#   env: TASKS (0-9), TRIALS (2: init states 0..TRIALS-1, as the harness runs them),
#        SUPERVISOR (a supervisor model directory, or none), CONFIG (the eval configuration to
#        pair with: fpc, or no-supervisor with SUPERVISOR=none), FUSION (dual-stream),
#        POLICY_SPEC (a server policy's spec), PORT (8101)
set -euo pipefail
cd "$(dirname "$0")/.."
suite=$1 policy=$2 out=$3 eval_dir=${4:-}
tasks=${TASKS:-0-9} trials=${TRIALS:-2} port=${PORT:-8101}
supervisor=${SUPERVISOR:-none}
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-${MUJOCO_GL:-egl}}
export PYTHONPATH=build/python${PYTHONPATH:+:$PYTHONPATH}
py=.venv/bin/python
peers=${FPC_PEERS:-../shared/peers}
main_py=$peers/openpi/examples/libero/main.py
[ -f "$main_py" ] || { echo "libero_harness.sh: $main_py: no such file (set FPC_PEERS)" >&2; exit 1; }
task_list=$($py -c 'import sys; from fpc.libero import parse_range
print(",".join(map(str, parse_range(sys.argv[1], 1000, "tasks"))))' "$tasks")
mkdir -p "$out"
rm -f "$out/serve_episodes.jsonl" "$out/harness.log"
if [ "$supervisor" = none ]; then sup=(--supervisor none); else sup=(--supervisor embedded --supervisor-model "$supervisor"); fi
spec=()
[ -n "${POLICY_SPEC:-}" ] && spec=(--policy-spec "$POLICY_SPEC")
build/fpc serve --policy "$policy" "${spec[@]}" --spec openpi-libero "${sup[@]}" --fusion "${FUSION:-dual-stream}" \
  --port "$port" --log "$out/serve_episodes.jsonl" > "$out/serve.log" 2>&1 &
serve_pid=$!
trap 'kill $serve_pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do grep -q " on ws://" "$out/serve.log" && break; kill -0 $serve_pid || { cat "$out/serve.log"; exit 1; }; sleep 0.2; done
start=$(date +%s)
$py tests/libero_harness.py "$main_py" "$suite" "$task_list" --args.host 127.0.0.1 --args.port "$port" \
  --args.replan-steps 1 --args.num-trials-per-task "$trials" --args.video-out-path "$out/videos" > "$out/harness.log" 2>&1
seconds=$(( $(date +%s) - start ))
kill $serve_pid; wait $serve_pid 2>/dev/null || true
$py - "$out" "$task_list" "$trials" "$seconds" "$eval_dir" "${CONFIG:-fpc}" <<'EOF'
import glob, json, os, re, sys
out, tasks, trials, seconds, eval_dir, config = sys.argv[1], [int(t) for t in sys.argv[2].split(",")], int(sys.argv[3]), \
    int(sys.argv[4]), sys.argv[5], sys.argv[6]
success = [s == "True" for s in re.findall(r"Success: (True|False)", open(os.path.join(out, "harness.log")).read())]
served = [json.loads(line) for line in open(os.path.join(out, "serve_episodes.jsonl"))]
if len(success) != len(tasks) * trials or len(served) != len(success):
    sys.exit(f"libero_harness.sh: {len(success)} harness outcomes and {len(served)} served episodes for "
             f"{len(tasks)} tasks x {trials} trials (see {out}/harness.log)")
evals = {}
for f in glob.glob(os.path.join(eval_dir, "part*", "episodes.jsonl")) + glob.glob(os.path.join(eval_dir, "episodes.jsonl")):
    for line in open(f):
        e = json.loads(line)
        evals[(e["config"], e["task"], e["init"])] = e
print(f"openpi's harness through fpc serve: {sum(success)}/{len(success)} episodes succeeded, {seconds} s")
print("| task | init | harness | steps | supervisor Nos/calls | eval | steps |\n| ---: | ---: | --- | ---: | ---: | --- | ---: |")
same = paired = paired_ok = 0
for i, (ok, ep) in enumerate(zip(success, served)):
    task, init = tasks[i // trials], i % trials
    e = evals.get((config, task, init))
    nos = sum(c["kind"] != "yes" for c in ep["calls"])
    if e:
        paired += 1
        paired_ok += e["success"]
        same += e["success"] == ok
    print(f"| {task} | {init} | {'yes' if ok else 'no'} | {ep['steps']} | {nos}/{len(ep['calls'])} | "
          f"{('yes' if e['success'] else 'no') if e else '-'} | {e['steps'] if e else '-'} |")
if paired:
    print(f"fpc.libero eval ({config}) on the same {paired}: {paired_ok}/{paired} succeeded; the same outcome in "
          f"{same}/{paired}")
for kind in ("other", "keyframe"):
    n = sum(ep["ms"][kind]["steps"] for ep in served)
    mean = {k: sum((ep["ms"][kind][k] or 0) * ep["ms"][kind]["steps"] for ep in served) / n if n else 0
            for k in ("policy", "supervisor", "fpc", "server")}
    print(f"fpc serve, {kind} steps ({n}): " + ", ".join(f"{k} {v:.2f} ms" for k, v in mean.items()))
EOF
