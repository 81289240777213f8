#!/usr/bin/env python3
"""What a LIBERO step costs on this machine, and what fpc adds to it. Run on .venv's python:

  MUJOCO_GL=egl .venv/bin/python bench/libero_step.py build/fpc [--episodes N] [--busy]

1. LIBERO alone (libero_spatial task 0): env.step with physics only, and with LIBERO's two
   cameras at 128x128 and 256x256; reset(); set_init_state (ms, mean over 30 steps).
2. openpi's LIBERO harness (examples/libero/main.py, unchanged, from ../shared/peers) over N
   episodes of the scripted expert's replay (openpi's WebsocketPolicyServer, as in
   tests/libero_harness_test.py): straight to the policy server, then through `fpc serve`
   (--supervisor none, latest fusion; and FPC itself: dual-stream fusion + the embedded supervisor
   at keyframes). Per step: the harness's wall time over its steps; the difference to the direct
   run is what fpc adds (its fusion, trigger, supervisor calls and one more websocket hop).
--busy runs a CPU-bound process beside it (the machine is never idle in real use)."""
import json
import os
import re
import subprocess
import sys
import tempfile
import time

FPC = sys.argv[1]
EPISODES = int(sys.argv[sys.argv.index("--episodes") + 1]) if "--episodes" in sys.argv else 2
SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(SRC, "tests"))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
import numpy as np  # noqa: E402
import peer_harness  # noqa: E402

import importlib.util  # noqa: E402

spec = importlib.util.spec_from_file_location("fpc_libero", os.path.join(SRC, "python", "fpc", "libero.py"))
L = importlib.util.module_from_spec(spec)
spec.loader.exec_module(L)
from libero.libero import benchmark  # noqa: E402

procs = []
if "--busy" in sys.argv:
    procs.append(subprocess.Popen([sys.executable, "-c", "while True: pass"]))


def ms(f, n=1):
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n * 1000


suite = benchmark.get_benchmark_dict()["libero_spatial"]()
init = suite.get_task_init_states(0)
rows = []
for render in (0, 128, 256):
    env, _ = L.make_env(suite, 0, render)
    reset = ms(env.reset)
    set_init = ms(lambda: env.set_init_state(init[0]))
    step = ms(lambda: env.step(L.DUMMY_ACTION), 30)
    env.close()
    rows.append((("physics only" if not render else f"both cameras {render}x{render}"), reset, set_init, step))
print("| LIBERO alone (libero_spatial task 0) | reset ms | set_init_state ms | step ms |")
print("| --- | ---: | ---: | ---: |")
for r in rows:
    print(f"| {r[0]} | {r[1]:.0f} | {r[2]:.0f} | {r[3]:.1f} |", flush=True)

harness = peer_harness.shared_peer(os.path.join("openpi", "examples", "libero", "main.py"))
peer_harness.shared_peer(peer_harness.OPENPI_SERVER)
tmp = tempfile.mkdtemp(prefix="fpc_libero_bench_")
env, _ = L.make_env(suite, 0, 0)
episodes = [L.run_episode(env, init[i], L.MAX_STEPS["libero_spatial"]) for i in range(EPISODES)]
env.close()
replay = os.path.join(tmp, "replay.json")
json.dump([e["actions"] for e in episodes], open(replay, "w"))
os.environ["FPC_LIBERO_REPLAY"] = replay


def run_harness(port):
    t0 = time.time()
    h = subprocess.run([sys.executable, os.path.join(SRC, "tests", "libero_harness.py"), harness, "libero_spatial", "0",
                        "--args.host", "127.0.0.1", "--args.port", str(port), "--args.replan-steps", "1",
                        "--args.num-trials-per-task", str(EPISODES), "--args.video-out-path", os.path.join(tmp, "v")],
                       capture_output=True, text=True, timeout=3600, cwd=tmp)
    took = time.time() - t0
    ok = re.findall(r"Success: (True|False)", h.stdout + h.stderr)
    return took, ok.count("True"), len(ok)


def serve(*args):
    return peer_harness.start_fpc(FPC, ["serve", "--port", "0"] + list(args), r" on ws://127\.0\.0\.1:(\d+)", procs)


try:
    results = []
    for name, fpc_args in [("direct (no fpc)", None), ("fpc serve: latest, no supervisor", ["--fusion", "latest",
                           "--supervisor", "none"]), ("fpc serve: FPC (dual-stream + embedded supervisor)",
                                                      ["--supervisor", "embedded"])]:
        up, uport = peer_harness.peer("openpi-libero-replay", os.path.join(tmp, "log.jsonl"), procs)
        if fpc_args is None:
            took, k, n = run_harness(uport)
        else:
            srv, port = serve("--policy", f"ws://127.0.0.1:{uport}", "--policy-spec", "openpi-libero", "--spec",
                              "openpi-libero", *fpc_args)
            took, k, n = run_harness(port)
            peer_harness.stop(srv)
        calls = sum(1 for _ in open(os.path.join(tmp, "log.jsonl")))
        os.remove(os.path.join(tmp, "log.jsonl"))
        peer_harness.stop(up)
        results.append((name, took, calls, k, n))
    steps = sum(e["steps"] for e in episodes)
    base = results[0][1] / max(results[0][2], 1) * 1000
    print(f"\n| openpi's harness, {EPISODES} episodes, 256x256 | seconds | policy calls | success | ms per step | "
          "vs direct ms |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, took, calls, k, n in results:
        print(f"| {name} | {took:.1f} | {calls} | {k}/{n} | {took / max(calls, 1) * 1000:.0f} | "
              f"{took / max(calls, 1) * 1000 - base:+.0f} |", flush=True)
    print(f"(the expert's {steps} steps; harness time includes its env creation, resets and 10 warm-up steps "
          "an episode)")
finally:
    peer_harness.kill_all(procs)
