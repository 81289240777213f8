#!/usr/bin/env python3
"""Latency of fpc's policy protocols on this machine, with openpi's real client (requirements.txt)
and server (../shared/peers or $FPC_PEERS). Usage: .venv/bin/python bench/policy_latency.py build/fpc [--busy]
  client: per-step policy latency of `fpc eval --policy ws://` against openpi's own
          WebsocketPolicyServer (a replay policy, so the model costs nothing), vs openpi's own
          Python client calling the same server with the same observation.
  server: round trips of openpi's client to `fpc serve` (the shipped policy and supervisor,
          full FPC step), p50 / p99, with 1 and 8 concurrent clients, beside the same step
          in-process (fpc eval's latency table).
--busy runs a CPU-bound process beside it (the machine is never idle in real use)."""
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
import json

FPC = sys.argv[1]
BUSY = "--busy" in sys.argv
SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
os.environ.setdefault("FPC_PEERS", os.path.join(SRC, "..", "shared", "peers"))  # openpi's server module
import numpy as np  # noqa: E402
from openpi_client import websocket_client_policy  # noqa: E402


def pct(v, q):
    return float(np.percentile(np.array(v) * 1000, q))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


procs = []
if BUSY:
    procs.append(subprocess.Popen(["/usr/bin/python3", "-c", "while True: pass"]))
tmp = tempfile.mkdtemp(prefix="fpc_latency_")
try:
    port = free_port()
    log = os.path.join(tmp, "log.jsonl")
    srv = subprocess.Popen([sys.executable, os.path.join(SRC, "tests", "peer_servers.py"), "openpi-replay", str(port), log],
                           stderr=subprocess.DEVNULL)
    procs.append(srv)
    for _ in range(100):
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            break
        except OSError:
            time.sleep(0.1)
    rng = np.random.default_rng(0)
    obs = {"observation/image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
           "observation/wrist_image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
           "observation/state": np.zeros(7), "prompt": "put the blue block on the cyan plate",
           "fpc/noise_seed": 1, "fpc/gripper_command": 0.0}
    c = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)
    for _ in range(20):
        c.infer(obs)
    py = []
    for _ in range(300):
        t = time.perf_counter()
        c.infer(obs)
        py.append(time.perf_counter() - t)
    out = os.path.join(tmp, "eval")
    subprocess.run([FPC, "eval", "--policy", f"ws://127.0.0.1:{port}", "--policy-spec", "fpc", "--fusion", "latest",
                    "--tasks", "pick_place,put_in", "--trials", "2", "--configs", "no-supervisor", "--out", out],
                   check=True, capture_output=True)
    rows = [json.loads(line) for line in open(os.path.join(out, "episodes.jsonl"))]
    fpc_ms = sum(r["policy_ms_per_step"] * r["steps"] for r in rows) / sum(r["steps"] for r in rows)
    print(f"client, openpi WebsocketPolicyServer (replay policy), two 128x128 images: "
          f"openpi's Python client p50 {pct(py, 50):.2f} ms (mean {np.mean(py) * 1000:.2f}), "
          f"fpc eval's client mean {fpc_ms:.2f} ms per step over {sum(r['steps'] for r in rows)} steps")
    srv.kill()

    local = os.path.join(tmp, "local")
    subprocess.run([FPC, "eval", "--tasks", "pick_place,put_in", "--trials", "2", "--configs", "fpc", "--out", local],
                   check=True, capture_output=True)
    lat = json.load(open(os.path.join(local, "results.json")))["configs"]["fpc"]["latency"]["non_keyframe"]
    print(f"in-process, fpc eval (the same models, full FPC step), non-keyframe steps: p50 {lat['p50_ms']:.1f} ms, "
          f"p95 {lat['p95_ms']:.1f} ms")

    p = subprocess.Popen([FPC, "serve", "--port", "0", "--workers", "2"], stdout=subprocess.PIPE, text=True)
    procs.append(p)
    sport = int(re.search(r":(\d+)", p.stdout.readline()).group(1))
    base = {"observation/image": obs["observation/image"], "observation/wrist_image": obs["observation/wrist_image"],
            "observation/state": np.array([0.5, 0.0, 0.25, 0, 0, 0, 0.0]), "prompt": "pick up the red block"}
    for clients in (1, 8):
        times, lock = [], threading.Lock()

        def run(k):
            cl = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", sport)
            mine = []
            for i in range(60 if clients == 1 else 30):
                o = dict(base)
                # every 15th step a gripper change is likely: the observation state moves a little
                o["observation/state"] = base["observation/state"] + np.array([0.001 * i, 0, 0, 0, 0, 0, 0])
                t = time.perf_counter()
                cl.infer(o)
                mine.append(time.perf_counter() - t)
            with lock:
                times.extend(mine[5:])

        th = [threading.Thread(target=run, args=(k,)) for k in range(clients)]
        t0 = time.perf_counter()
        [t.start() for t in th]
        [t.join() for t in th]
        wall = time.perf_counter() - t0
        print(f"server, fpc serve (shipped policy + embedded supervisor, --workers 2), {clients} client(s): "
              f"p50 {pct(times, 50):.1f} ms, p99 {pct(times, 99):.1f} ms, {len(times) / wall:.0f} steps/s")
finally:
    for q in procs:
        q.kill()
