#!/usr/bin/env python3
"""A load test of fpc's servers on loopback, bounded in requests and time: throughput and p50/p99
latency at 1 and 8 clients, then 8 clients with hostile ones mixed in (4 slow clients trickling a
byte a second, a client sending 52 MB bodies, one sending pixel-bomb JPEGs; for `fpc serve`,
oversized frames and never-finished upgrades), with the server's RSS before, after and its peak.
  serve-supervisor: POST /v1/chat/completions with a 128x128 JPEG (the shipped supervisor).
  serve:            openpi's own websocket client (requirements.txt; run on .venv/bin/python) calling `fpc serve --chunk`.
Usage: bench/load_servers.py build/fpc [--requests N] [--busy]"""
import base64
import http.client
import io
import json
import os
import re
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from PIL import Image

FPC = sys.argv[1]
N = int(sys.argv[sys.argv.index("--requests") + 1]) if "--requests" in sys.argv else 200
BUSY = "--busy" in sys.argv
SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
os.environ.setdefault("FPC_PEERS", os.path.join(SRC, "..", "shared", "peers"))  # openpi's server module
from openpi_client import websocket_client_policy  # noqa: E402

procs = []


def start(args, pattern):
    p = subprocess.Popen([FPC] + args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    procs.append(p)
    return p, int(re.search(pattern, p.stdout.readline()).group(1))


def mem(p):
    f = {line.split(":")[0]: int(line.split()[1]) // 1024 for line in open(f"/proc/{p.pid}/status")
         if line.startswith(("VmRSS", "VmHWM"))}
    return f["VmRSS"], f["VmHWM"]


def run_clients(n_clients, per_client, call, min_s=0.0):
    lat, errors = [], []
    lock = threading.Lock()

    start = time.perf_counter()

    def worker(i):
        k = 0
        while k < per_client or time.perf_counter() - start < min_s:
            k += 1
            t0 = time.perf_counter()
            try:
                call(i, k)
                with lock:
                    lat.append(time.perf_counter() - t0)
            except Exception as e:  # noqa: BLE001 - counted and reported
                with lock:
                    errors.append(repr(e)[:120])

    t0 = time.perf_counter()
    ts = [threading.Thread(target=worker, args=(i,)) for i in range(n_clients)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wall = time.perf_counter() - t0
    ms = np.array(lat) * 1000
    return {"clients": n_clients, "requests": len(lat), "errors": len(errors), "req_per_s": len(lat) / wall,
            "p50_ms": float(np.percentile(ms, 50)) if len(ms) else None,
            "p99_ms": float(np.percentile(ms, 99)) if len(ms) else None, "first_errors": errors[:3]}


class Hostile:
    """Slow and oversized clients beside the measured ones, in a process of their own (so they
    never take the measuring process's GIL), until stop()."""

    def __init__(self, port, kinds):
        self.proc = subprocess.Popen([sys.executable, __file__, FPC, "--hostile", str(port), ",".join(kinds)],
                                     stdout=subprocess.PIPE, text=True)
        self.proc.stdout.readline()  # started

    def stop(self):
        self.proc.send_signal(2)
        out = self.proc.communicate(timeout=30)[0]
        self.counts = json.loads(out.strip().splitlines()[-1])

    @staticmethod
    def main(port, kinds):
        h = Hostile.__new__(Hostile)
        h.port, h.done, h.counts = port, threading.Event(), {k: 0 for k in kinds}
        threads = [threading.Thread(target=getattr(h, k), daemon=True) for k in kinds for _ in
                   range(4 if k == "slow" else 1)]
        for t in threads:
            t.start()
        print("started", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            h.done.set()
        print(json.dumps(h.counts), flush=True)

    def slow(self):  # a byte a second, again and again
        while not self.done.is_set():
            try:
                s = socket.create_connection(("127.0.0.1", self.port))
                s.sendall(b"POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\nContent-Length: 99999\r\n\r\n")
                while not self.done.is_set():
                    s.sendall(b"x")
                    time.sleep(1)
            except OSError:
                self.counts["slow"] += 1  # dropped by the server
            finally:
                s.close()

    def oversized(self):  # a 52 MB body announced, as much sent as the server takes
        while not self.done.is_set():
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=5) as s:
                    s.sendall(b"POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\nContent-Length: 54525952\r\n\r\n")
                    s.sendall(b"{" * (1 << 20))
                    s.recv(100)
            except OSError:
                pass
            self.counts["oversized"] += 1
            time.sleep(0.05)

    def bomb(self):  # a 20000 x 20000 header on a small JPEG
        body = json.dumps(chat_body(BOMB)).encode()
        while not self.done.is_set():
            try:
                c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
                c.request("POST", "/v1/chat/completions", body, {"Content-Type": "application/json"})
                c.getresponse().read()
                c.close()
            except OSError:
                pass
            self.counts["bomb"] += 1
            time.sleep(0.05)

    def ws_slow(self):  # a websocket upgrade never finished
        while not self.done.is_set():
            try:
                s = socket.create_connection(("127.0.0.1", self.port))
                s.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n")
                s.settimeout(30)
                s.recv(10)
            except OSError:
                pass
            self.counts["ws_slow"] += 1

    def ws_oversized(self):  # a 70 MB frame (the limit is 64 MB)
        while not self.done.is_set():
            try:
                c = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", self.port)
                c.infer({"observation/image": np.zeros((70 << 20,), np.uint8)})
            except Exception:  # noqa: BLE001 - refused, as it should be
                pass
            self.counts["ws_oversized"] += 1
            time.sleep(0.2)


def jpeg(size=128, seed=0):
    rng = np.random.default_rng(seed)
    out = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (size, size, 3), dtype=np.uint8)).save(out, "JPEG", quality=90)
    return out.getvalue()


def chat_body(img):
    return {"model": "fpc-supervisor", "messages": [{"role": "user", "content": [
        {"type": "image_url", "image_url": {"url": "data:image/jpeg;base64," + base64.b64encode(img).decode()}},
        {"type": "text", "text": "The task is put the red block in the bowl. Should the gripper close now?"}]}]}


GOOD = jpeg()
b = bytearray(GOOD)
at = b.find(b"\xff\xc0")
b[at + 5:at + 9] = (20000).to_bytes(2, "big") * 2
BOMB = bytes(b)


def report(name, rows, before, after):
    print(f"\n{name}: RSS {before[0]} MB before, {after[0]} MB after, peak {after[1]} MB")
    print(f"{'load':<44} {'ok':>6} {'err':>4} {'req/s':>8} {'p50 ms':>8} {'p99 ms':>8}")
    for label, r in rows:
        print(f"{label:<44} {r['requests']:>6} {r['errors']:>4} {r['req_per_s']:>8.1f} {r['p50_ms']:>8.2f} "
              f"{r['p99_ms']:>8.2f}" + (f"  {r['first_errors']}" if r["errors"] else ""))


if "--hostile" in sys.argv:
    import logging
    logging.disable(logging.CRITICAL)
    at = sys.argv.index("--hostile")
    Hostile.main(int(sys.argv[at + 1]), sys.argv[at + 2].split(","))
    sys.exit(0)

try:
    if BUSY:
        procs.append(subprocess.Popen(["/usr/bin/python3", "-c", "while True: pass"]))
    # serve-supervisor
    p, port = start(["serve-supervisor", "--port", "0", "--threads", "1", "--request-timeout", "5"],
                    r"http://127\.0\.0\.1:(\d+)/v1")
    body = json.dumps(chat_body(GOOD)).encode()

    def ask(i, k):
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        c.request("POST", "/v1/chat/completions", body, {"Content-Type": "application/json"})
        r = c.getresponse()
        data = r.read()
        c.close()
        if r.status != 200:
            raise RuntimeError(f"HTTP {r.status}: {data[:80]}")

    ask(0, 0)
    before = mem(p)
    rows = [("1 client", run_clients(1, N, ask)), ("8 clients", run_clients(8, N // 8, ask))]
    h = Hostile(port, ["slow", "oversized", "bomb"])
    rows.append(("8 clients + 4 slow, 52 MB bodies, pixel bombs", run_clients(8, N // 8, ask, min_s=12)))
    h.stop()
    report("fpc serve-supervisor", rows, before, mem(p))
    print(f"hostile requests refused or dropped meanwhile: {h.counts}")
    p.terminate()
    p.wait()

    # fpc serve --chunk (openpi's protocol)
    p, port = start(["serve", "--chunk", "--port", "0", "--workers", "2", "--max-connections", "32",
                     "--request-timeout", "5"], r"ws://127\.0\.0\.1:(\d+)")
    rng = np.random.default_rng(0)
    obs = {"observation/image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
           "observation/wrist_image": rng.integers(0, 255, (128, 128, 3), dtype=np.uint8),
           "observation/state": np.zeros(7), "prompt": "put the red block in the bowl"}
    clients = {}

    def infer(i, k):
        if i not in clients:
            clients[i] = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)
        clients[i].infer(obs)

    infer(99, 0)
    before = mem(p)
    rows = [("1 client", run_clients(1, N, infer))]
    clients.clear()
    rows.append(("8 clients", run_clients(8, N // 8, infer)))
    clients.clear()
    h = Hostile(port, ["ws_slow", "ws_oversized"])
    rows.append(("8 clients + slow upgrades, 70 MB frames", run_clients(8, N // 8, infer, min_s=12)))
    h.stop()
    report("fpc serve --chunk", rows, before, mem(p))
    print(f"hostile connections refused or dropped meanwhile: {h.counts}")
finally:
    for q in procs:
        if q.poll() is None:
            q.kill()
            q.wait()
