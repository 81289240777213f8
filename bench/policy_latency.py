#!/usr/bin/env python3
"""Latency of fpc's policy protocols on this machine, side by side in one run, against the real
peers (openpi's client from requirements.txt, its server module from ../shared/peers or
$FPC_PEERS). Usage: .venv/bin/python bench/policy_latency.py [BUILD_DIR=build] [--busy] [--rounds N]
  client: fpc's openpi websocket client (build/bench/bench_policy_client: what `fpc eval --policy
          ws://` does each step) against openpi's own Python client, both calling openpi's own
          WebsocketPolicyServer (a replay policy, so the model costs nothing) with the same
          observation (two 128x128 images), in alternating blocks of 20 calls: p50 and p99 of
          each, and the paired difference of the blocks' medians with its 95% interval.
  server: openpi's Python client calling `fpc serve` (the shipped policy and supervisor, the full
          FPC step) against the same steps in-process (fpc's Python module, the same models and
          observations, one step of each in turn): p50 and p99 of the steps that are not
          keyframes, and what the server itself measured (server_timing.infer_ms); then 8 clients
          at once, steps/s against the in-process rate times the cores.
--busy runs a CPU-bound process beside it (the machine is never idle in real use)."""
import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
parser = argparse.ArgumentParser(description="fpc's policy protocols against openpi's, side by side")
parser.add_argument("build", nargs="?", default=os.path.join(SRC, "build"), help="the build folder (build)")
parser.add_argument("--busy", action="store_true", help="a CPU-bound process beside the run")
parser.add_argument("--rounds", type=int, default=15, help="blocks of 20 calls (steps) per measure (15)")
opts = parser.parse_args()
BUILD, BUSY, ROUNDS = os.path.abspath(opts.build), opts.busy, opts.rounds
FPC = os.path.join(BUILD, "fpc")
CLIENT = os.path.join(BUILD, "bench", "bench_policy_client")
os.environ.setdefault("FPC_PEERS", os.path.join(SRC, "..", "shared", "peers"))  # openpi's server module
sys.path.insert(0, os.path.join(BUILD, "python"))
import numpy as np  # noqa: E402
from openpi_client import websocket_client_policy  # noqa: E402

import fpc  # noqa: E402


def pct(v, q):
    return float(np.percentile(np.array(v), q))


def paired(a, b):
    """Mean and 95% interval (normal) of per-block differences a - b."""
    d = np.array(a) - np.array(b)
    half = 1.96 * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return d.mean(), d.mean() - half, d.mean() + half


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port):
    for _ in range(200):
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"nothing listens on port {port}")


procs = []
if BUSY:
    procs.append(subprocess.Popen(["/usr/bin/python3", "-c", "while True: pass"]))
tmp = tempfile.mkdtemp(prefix="fpc_latency_")
print(f"machine: {os.cpu_count()} cores, "
      f"{open('/proc/cpuinfo').read().split('model name')[1].split(':')[1].splitlines()[0].strip()}"
      f"{', one more process keeping a core busy' if BUSY else ''}")
try:
    # 1. fpc's client against openpi's, the same server and observation, block by block.
    port = free_port()
    srv = subprocess.Popen([sys.executable, os.path.join(SRC, "tests", "peer_servers.py"), "openpi-replay", str(port),
                            os.devnull], stderr=subprocess.DEVNULL)
    procs.append(srv)
    wait_port(port)
    rng = np.random.default_rng(0)
    obs = {"observation/image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
           "observation/wrist_image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
           "observation/state": np.zeros(7), "prompt": "put the blue block on the cyan plate",
           "fpc/noise_seed": 1, "fpc/gripper_command": 0.0}
    py_client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)
    fpc_client = subprocess.Popen([CLIENT, f"ws://127.0.0.1:{port}"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True)
    procs.append(fpc_client)

    def fpc_block(n):
        fpc_client.stdin.write(f"{n}\n")
        fpc_client.stdin.flush()
        return [float(x) for x in fpc_client.stdout.readline().split()]

    def py_block(n):
        out = []
        for _ in range(n):
            t = time.perf_counter()
            py_client.infer(obs)
            out.append(1000 * (time.perf_counter() - t))
        return out

    fpc_block(20), py_block(20)  # warm-up
    py, fp, py_med, fp_med = [], [], [], []
    for r in range(ROUNDS):
        first, second = (fpc_block, py_block) if r % 2 == 0 else (py_block, fpc_block)
        a, b = first(20), second(20)
        f, p = (a, b) if first is fpc_block else (b, a)
        fp += f
        py += p
        fp_med.append(np.median(f))
        py_med.append(np.median(p))
    d = paired(fp_med, py_med)
    print(f"client, openpi WebsocketPolicyServer (replay policy), two 128x128 images, {len(fp)} calls each:\n"
          f"  fpc's client       p50 {pct(fp, 50):.3f} ms, p99 {pct(fp, 99):.3f} ms\n"
          f"  openpi's Python    p50 {pct(py, 50):.3f} ms, p99 {pct(py, 99):.3f} ms\n"
          f"  fpc - openpi, per block of 20: {d[0]:+.3f} ms [{d[1]:+.3f}, {d[2]:+.3f}]  "
          f"(openpi / fpc at p50: {pct(py, 50) / pct(fp, 50):.2f}x)")
    fpc_client.stdin.close()
    srv.kill()

    # 2. fpc serve against the same steps in-process.
    p = subprocess.Popen([FPC, "serve", "--port", "0", "--workers", "2"], stdout=subprocess.PIPE, text=True, cwd=SRC)
    procs.append(p)
    sport = int(re.search(r":(\d+)", p.stdout.readline()).group(1))
    prompt = "pick up the red block"
    state0 = np.array([0.5, 0.0, 0.25, 0, 0, 0, 0.0])
    images = {"observation/image": obs["observation/image"], "observation/wrist_image": obs["observation/wrist_image"]}
    controller = fpc.Controller(os.path.join(SRC, "models", "policy"),
                                supervisor=fpc.Supervisor.embedded(os.path.join(SRC, "models", "supervisor")))
    client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", sport)
    served, local, infer = [], [], []
    steps = 20 * ROUNDS
    for i in range(steps):
        if i % 100 == 0:  # a new episode on both sides, the same seed
            controller.reset(prompt, seed=i)
        # the hand moves a little each step: the policy changes the gripper now and then
        state = state0 + np.array([0.001 * (i % 100), 0, 0, 0, 0, 0, 0])
        request = dict(images, **{"observation/state": state, "prompt": prompt})
        if i % 100 == 0:
            request["fpc/seed"] = i
            request["fpc/reset"] = 1
        t = time.perf_counter()
        reply = client.infer(request)
        s_ms = 1000 * (time.perf_counter() - t)
        t = time.perf_counter()
        controller.step({"image_0": images["observation/image"], "image_1": images["observation/wrist_image"],
                         "state": state})
        l_ms = 1000 * (time.perf_counter() - t)
        keyframe = reply["fpc"]["keyframe"] or "supervisor_text" in reply["fpc"] or controller.info["keyframe"]
        if i % 100 >= 5 and not keyframe:
            served.append(s_ms)
            local.append(l_ms)
            infer.append(reply["server_timing"]["infer_ms"])
    d = np.array(served) - np.array(local)
    print(f"server, fpc serve (shipped policy + embedded supervisor, --workers 2) for openpi's Python client, against\n"
          f"  the same steps in-process (fpc's Python module), {len(served)} steps that are not keyframes:\n"
          f"  fpc serve, round trip  p50 {pct(served, 50):.2f} ms, p99 {pct(served, 99):.2f} ms "
          f"(inside the server: p50 {pct(infer, 50):.2f} ms)\n"
          f"  in-process             p50 {pct(local, 50):.2f} ms, p99 {pct(local, 99):.2f} ms\n"
          f"  serve - in-process, step by step: p50 {np.median(d):+.2f} ms")
    in_process_rate = 1000 / pct(local, 50)

    clients = 8
    times, lock = [], threading.Lock()

    def run(k):
        cl = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", sport)
        mine = []
        for i in range(40):
            state = state0 + np.array([0.001 * i, 0.01 * k, 0, 0, 0, 0, 0])
            t = time.perf_counter()
            cl.infer(dict(images, **{"observation/state": state, "prompt": prompt}))
            mine.append(1000 * (time.perf_counter() - t))
        with lock:
            times.extend(mine[5:])

    th = [threading.Thread(target=run, args=(k,)) for k in range(clients)]
    t0 = time.perf_counter()
    [t.start() for t in th]
    [t.join() for t in th]
    wall = time.perf_counter() - t0
    rate = clients * 40 / wall
    cores = os.cpu_count()
    print(f"  {clients} clients at once: {rate:.0f} steps/s, p50 {pct(times, 50):.1f} ms, p99 {pct(times, 99):.1f} ms "
          f"(in-process {in_process_rate:.0f} steps/s x {cores} cores = {in_process_rate * cores:.0f}; "
          f"{rate / (in_process_rate * cores):.0%} of it)")
finally:
    for q in procs:
        q.kill()
