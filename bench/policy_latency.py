#!/usr/bin/env python3
"""Latency of fpc's policy protocols on this machine, side by side in one run, against the real
peers (openpi's client from requirements.txt, its server module from ../shared/peers or
$FPC_PEERS; OpenVLA's and CogACT's encodings as their deploy scripts serve and call them).
Usage: .venv/bin/python bench/policy_latency.py [BUILD_DIR=build] [--busy] [--rounds N]
  client: fpc's clients (build/bench/bench_policy_client: what `fpc eval --policy URL` does each
          step) against the Python ones their projects document, calling the same server with
          the same observation (a scene of fpc's sim as its cameras draw it), in alternating
          blocks of 20 calls: p50 and p99 of each, and the paired difference of the blocks'
          medians with its 95% interval. openpi: its own WebsocketPolicyServer (a replay policy,
          so the model costs nothing) and WebsocketClientPolicy, two 128x128 images; OpenVLA:
          FastAPI + json_numpy as vla-scripts/deploy.py, requests.post(json=...) as its docstring;
          CogACT: Flask + multipart as scripts/deploy.py, requests.post(files=...) with a PNG
          written by PIL, one 256x256 image (padded to 258 wide, as fpc's cogact spec does); the
          supervisor: fpc's OpenAI-compatible client (fpc.Supervisor.openai) against the official
          OpenAI SDK (the JPEG data URL made with PIL), both asking `fpc serve-supervisor`.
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
import fpc.sim  # noqa: E402


def pct(v, q):
    return float(np.percentile(np.array(v), q))


def paired(a, b):
    """Mean and 95% interval (normal) of per-block differences a - b."""
    d = np.array(a) - np.array(b)
    half = 1.96 * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return d.mean(), d.mean() - half, d.mean() + half


def timed(call):
    """A block of n calls of `call`: their latencies, ms."""
    def block(n):
        out = []
        for _ in range(n):
            t = time.perf_counter()
            call()
            out.append(1000 * (time.perf_counter() - t))
        return out
    return block


def side_by_side_blocks(title, fpc_block, py_block, fpc_name, py_name):
    """fpc's client and the Python one in alternating blocks of 20 calls (who goes first alternates
    too): p50 and p99 of each, the paired difference of the blocks' medians."""
    fpc_block(20), py_block(20)  # warm-up
    fp, py, fp_med, py_med = [], [], [], []
    for r in range(ROUNDS):
        if r % 2 == 0:
            f, p = fpc_block(20), py_block(20)
        else:
            p, f = py_block(20), fpc_block(20)
        fp += f
        py += p
        fp_med.append(np.median(f))
        py_med.append(np.median(p))
    d = paired(fp_med, py_med)
    print(f"client, {title}, {len(fp)} calls each:\n"
          f"  {fpc_name:<38} p50 {pct(fp, 50):.3f} ms, p99 {pct(fp, 99):.3f} ms\n"
          f"  {py_name:<38} p50 {pct(py, 50):.3f} ms, p99 {pct(py, 99):.3f} ms\n"
          f"  fpc - Python, per block of 20: {d[0]:+.3f} ms [{d[1]:+.3f}, {d[2]:+.3f}]  "
          f"(Python / fpc at p50: {pct(py, 50) / pct(fp, 50):.2f}x)", flush=True)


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
    # 1. fpc's clients against the Python ones, the same server and observation, block by block.
    env = fpc.sim.make("pick_place", seed=0, image_size=256)
    frame, _ = env.reset()
    scene256 = np.ascontiguousarray(frame["image_0"])
    env = fpc.sim.make("pick_place", seed=0)
    frame, _ = env.reset()
    scene128 = np.ascontiguousarray(frame["image_0"])

    def side_by_side(title, kind, path, spec, size, image, py_call):
        port = free_port()
        srv = subprocess.Popen([sys.executable, os.path.join(SRC, "tests", "peer_servers.py"), kind, str(port),
                                os.devnull], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(srv)
        wait_port(port)
        url = f"{'ws' if kind.startswith('openpi') else 'http'}://127.0.0.1:{port}{path}"
        raw = os.path.join(tmp, f"{kind}.rgb")
        with open(raw, "wb") as f:
            f.write(image.tobytes())
        client = subprocess.Popen([CLIENT, url, spec, str(size), raw], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True)
        procs.append(client)
        py_block = timed(py_call(url))

        def fpc_block(n):
            client.stdin.write(f"{n}\n")
            client.stdin.flush()
            return [float(x) for x in client.stdout.readline().split()]

        side_by_side_blocks(title, fpc_block, py_block, "fpc's client", "the Python one")
        client.stdin.close()
        srv.kill()

    obs = {"observation/image": scene128, "observation/wrist_image": scene128,
           "observation/state": np.zeros(7), "prompt": "put the blue block on the cyan plate",
           "fpc/noise_seed": 1, "fpc/gripper_command": 0.0}

    def openpi_call(url):
        host, port = url[len("ws://"):].split(":")
        c = websocket_client_policy.WebsocketClientPolicy(host, int(port))
        return lambda: c.infer(obs)

    def openvla_call(url):
        import json_numpy
        import requests
        json_numpy.patch()
        body = {"image": scene256, "instruction": "put the blue block on the cyan plate", "unnorm_key": "bridge_orig"}
        return lambda: requests.post(url, json=body).json()

    padded = np.zeros((256, 258, 3), np.uint8)
    padded[:, 1:257] = scene256

    def cogact_call(url):
        import io
        import json
        import requests
        from PIL import Image
        query = json.dumps({"task_description": "put the blue block on the cyan plate"}).encode()

        def call():
            png = io.BytesIO()
            Image.fromarray(padded).save(png, format="PNG")
            png.seek(0)
            files = [("images", ("image.png", png, "image/png")),
                     ("json", ("data.json", io.BytesIO(query), "application/json"))]
            return requests.post(url, files=files).json()
        return call

    side_by_side("openpi's WebsocketPolicyServer (replay policy), two 128x128 images", "openpi-replay", "", "fpc",
                 128, scene128, openpi_call)
    side_by_side("OpenVLA's /act (FastAPI, json_numpy), one 256x256 image", "openvla", "/act", "openvla-bridge", 256,
                 scene256, openvla_call)
    side_by_side("CogACT's /api/inference (Flask, multipart PNG), one 256x256 image padded to 258", "cogact",
                 "/api/inference", "cogact-bridge", 256, scene256, cogact_call)

    # The supervisor's wire: fpc's OpenAI-compatible client (through its Python module, as a
    # harness calls it) against the official OpenAI SDK, both asking `fpc serve-supervisor`.
    sup = subprocess.Popen([FPC, "serve-supervisor", "--port", "0", "--threads", "1"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True, cwd=SRC)
    procs.append(sup)
    base = re.search(r"(http://127\.0\.0\.1:\d+/v1)", sup.stdout.readline()).group(1)
    try:
        import base64
        import io
        import openai
        from PIL import Image
        sdk = openai.OpenAI(base_url=base, api_key="unused", max_retries=0)
        ours = fpc.Supervisor.openai(base, model="fpc-supervisor", api_key_env="")
        instruction = "put the blue block on the cyan plate"
        question = fpc.prompt(instruction, "close")

        def sdk_call():
            jpeg = io.BytesIO()
            Image.fromarray(scene128).save(jpeg, format="JPEG", quality=90)
            url = "data:image/jpeg;base64," + base64.b64encode(jpeg.getvalue()).decode()
            return sdk.chat.completions.create(model="fpc-supervisor", temperature=0, max_tokens=64, messages=[
                {"role": "user", "content": [{"type": "image_url", "image_url": {"url": url}},
                                             {"type": "text", "text": question}]}]).choices[0].message.content

        def fpc_call():
            return ours.ask_text(scene128, instruction, "close")

        assert fpc_call() == sdk_call(), "the two clients got different answers"
        side_by_side_blocks("fpc serve-supervisor (embedded supervisor, --threads 1), one 128x128 image as a JPEG "
                            "data URL", timed(fpc_call), timed(sdk_call), "fpc's client (fpc.Supervisor.openai)",
                            "the OpenAI Python SDK")
    finally:
        sup.kill()

    # 2. fpc serve against the same steps in-process.
    p = subprocess.Popen([FPC, "serve", "--port", "0", "--workers", "2"], stdout=subprocess.PIPE, text=True, cwd=SRC)
    procs.append(p)
    sport = int(re.search(r":(\d+)", p.stdout.readline()).group(1))
    prompt = "pick up the red block"
    state0 = np.array([0.5, 0.0, 0.25, 0, 0, 0, 0.0])
    rng = np.random.default_rng(0)
    images = {"observation/image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
              "observation/wrist_image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8)}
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
          f"(inside the server: p50 {pct(infer, 50):.2f} ms; round trip - inside: "
          f"p50 {np.median(np.array(served) - np.array(infer)):.2f} ms)\n"
          f"  in-process             p50 {pct(local, 50):.2f} ms, p99 {pct(local, 99):.2f} ms\n"
          f"  serve - in-process, step by step: p50 {np.median(d):+.2f} ms", flush=True)
    in_process_rate = 1000 / pct(local, 50)

    # The same client's floor: openpi's own server with a policy that keeps the CPU busy as long
    # as fpc's step (its server_timing.infer_ms times policy.infer alone).
    bport = free_port()
    busy_ms = pct(local, 50)
    bsrv = subprocess.Popen([sys.executable, os.path.join(SRC, "tests", "peer_servers.py"), "openpi-busy", str(bport),
                             os.devnull], stderr=subprocess.DEVNULL, env=dict(os.environ, FPC_BUSY_MS=str(busy_ms)))
    procs.append(bsrv)
    wait_port(bport)
    bclient = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", bport)
    bt, bi = [], []
    for i in range(len(served)):
        t = time.perf_counter()
        reply = bclient.infer(dict(images, **{"observation/state": state0, "prompt": prompt}))
        bt.append(1000 * (time.perf_counter() - t))
        bi.append(reply["server_timing"]["infer_ms"])
    bsrv.kill()
    print(f"  openpi's own server, a policy busy {busy_ms:.1f} ms a call, the same client: round trip p50 "
          f"{pct(bt, 50):.2f} ms, round trip - policy.infer p50 {np.median(np.array(bt) - np.array(bi)):.2f} ms",
          flush=True)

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
