#!/usr/bin/env python3
"""Reliability, round 2: fpc's servers, clients and safety layer against an attacker on loopback,
over real sockets with the real peer code (websockets, openpi's msgpack-numpy, FastAPI and Flask
for the REST protocols from requirements.txt; openpi's WebsocketPolicyServer from ../shared/peers). Each check is a finding
that crashed or misled the Release build before it was fixed:
  1. a 50,000-character instruction (serve-supervisor, and fpc serve's embedded supervisor at a
     keyframe) overflowed the stack in the prompt parser;
  2. fpc/commanded_position and fpc/workspace got past the safety layer (inf, NaN, 1e300, an
     inverted workspace, a workspace far from the arm);
  3. a REST policy answer nested 1,000,000 deep crashed fpc eval (OpenVLA's and CogACT's protocols);
  4. fpc eval merge wrote outside --out (a configuration, task or trial from a shard's
     episodes.jsonl became a path), and a symlink loop in a shard (eval merge, gen-data merge)
     gave a raw filesystem error;
  5. an image shape whose product wraps crashed fpc serve;
  6. a chunk of 1,000,000 rows (openpi) or 200,000 rows (OpenVLA's JSON) kept fpc eval busy for
     minutes, each call under --policy-timeout;
and the smaller ones: fpc/workspace as a nested list, a '<U1' actions array, a 70 MB answer's
message naming the server (and in serve_limits_test.py: /healthz while the connection table is
full, a PNG bomb).
Usage: attack_test.py PATH_TO_FPC SOURCE_DIR, on .venv's python. Exit 77 (skipped) when peers are
missing, 1 under CI (peer_harness)."""
import base64
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

FPC, SRC = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from peer_harness import stop, use_peers  # noqa: E402
import peer_harness  # noqa: E402

use_peers()
import msgpack  # noqa: E402
import numpy as np  # noqa: E402
from openpi_client import msgpack_numpy  # noqa: E402
from PIL import Image  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

failures, procs = [], []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[:3000]}")


def start(args, pattern):
    return peer_harness.start_fpc(FPC, args, pattern, procs)


def peer(kind, log):
    return peer_harness.peer(kind, log, procs)


def alive(proc, port, path="/healthz"):
    if proc.poll() is not None:
        return False
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.sendall(f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
            return s.recv(100).startswith(b"HTTP/1.1 200")
    except OSError:
        return False


class Ws:
    """One openpi connection: the metadata frame, then one reply per observation (msgpack-numpy as
    openpi's client packs it; error replies are text frames, as openpi's server sends them)."""

    def __init__(self, port):
        self.c = connect(f"ws://127.0.0.1:{port}", compression=None, max_size=None, open_timeout=30)
        self.meta = msgpack_numpy.unpackb(self.c.recv(timeout=30))

    def send(self, obs, raw=False):
        self.c.send(obs if raw else msgpack_numpy.packb(obs))
        reply = self.c.recv(timeout=60)
        return reply if isinstance(reply, str) else msgpack_numpy.unpackb(reply)

    def close(self):
        self.c.close()


def fpc_obs(prompt="pick up the red block", state=None, **extra):
    img = np.full((128, 128, 3), 90, np.uint8)
    obs = {"observation/image": img, "observation/wrist_image": img,
           "observation/state": np.zeros(7) if state is None else np.asarray(state, np.float64), "prompt": prompt}
    obs.update(extra)
    return obs


def step_bounds(actions, limit=0.1, rot=0.5):
    a = np.asarray(actions, np.float64).reshape(-1, 7)
    return bool(np.isfinite(a).all() and (np.abs(a[:, :3]) <= limit + 1e-9).all() and
                (np.abs(a[:, 3:6]) <= rot + 1e-9).all() and np.isin(a[:, 6], [0.0, 1.0]).all())


def run_fpc(*args, timeout=300):
    t0 = time.time()
    try:
        r = subprocess.run([FPC] + [str(a) for a in args], capture_output=True, text=True, timeout=timeout)
        return r.returncode, r.stderr, time.time() - t0
    except subprocess.TimeoutExpired as e:
        return "timeout", (e.stderr or b"").decode("utf-8", "replace") if isinstance(e.stderr, bytes) else str(e.stderr), \
            time.time() - t0


tmp = tempfile.mkdtemp(prefix="fpc_attack_")
long_task = "pick up the red block " + "and then " * 5554  # 50,000 characters


def long_prompts_serve_supervisor():
    # 1. Long instructions: serve-supervisor answers them (it crashed at 50,000 characters).
    buf = io.BytesIO()
    Image.new("RGB", (128, 128), (90, 60, 30)).save(buf, "JPEG")
    url = "data:image/jpeg;base64," + base64.b64encode(buf.getvalue()).decode()
    sup, sport = start(["serve-supervisor", "--port", "0", "--threads", "1"], r"http://127\.0\.0\.1:(\d+)/v1")
    for n, prompt in [(50000, "My task is to " + long_task + ". Should the robot arm close its gripper in the next step?"),
                      (1000000, "My task is to " + "x" * 1000000 + ". Should the robot arm open its gripper?"),
                      (200000, ("My task is to . Should the robot arm " * 6000)[:200000])]:
        body = json.dumps({"model": "fpc-supervisor", "messages": [{"role": "user", "content": [
            {"type": "image_url", "image_url": {"url": url}}, {"type": "text", "text": prompt}]}]}).encode()
        with socket.create_connection(("127.0.0.1", sport), timeout=60) as s:
            s.sendall(b"POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body)
            got = b""
            while True:
                b = s.recv(65536)
                if not b:
                    break
                got += b
        status = int(got[9:12]) if got.startswith(b"HTTP/1.1") else 0
        check(f"serve-supervisor: a {n}-character prompt is answered ({status}), the server lives",
              status in (200, 400) and alive(sup, sport, "/health"), got[:300])
    stop(sup)


def long_prompt_fpc_serve():
    # fpc serve with the embedded supervisor: a 50,000-character instruction at a keyframe. The
    # policy is openpi's real server around a chunk that closes the gripper from call 6 on.
    _, pport = peer("openpi-replay", os.path.join(tmp, "replay.jsonl"))
    serve, port = start(["serve", "--port", "0", "--policy", f"ws://127.0.0.1:{pport}", "--policy-spec", "fpc"],
                        r" on ws://127\.0\.0\.1:(\d+)")
    ws = Ws(port)
    kinds, errors = [], []
    for t in range(16):
        r = ws.send(fpc_obs(long_task))
        if isinstance(r, str):
            errors.append(r)
            break
        if r["fpc"].get("supervisor_kind"):
            kinds.append(r["fpc"]["supervisor_kind"])
    ws.close()
    check(f"fpc serve: a 50,000-character instruction reaches the supervisor at a keyframe ({kinds})",
          not errors and kinds and alive(serve, port), errors)
    stop(serve)


def serve_safety_and_shapes():
    # 2 and 5. fpc serve's safety layer and decoder against the client's own keys (no supervisor:
    # the embedded policy, the default 0.1 m per-step limit).
    serve, port = start(["serve", "--port", "0", "--supervisor", "none"], r" on ws://127\.0\.0\.1:(\d+)")
    bad = [("commanded [inf]*3", {"fpc/commanded_position": np.full(3, np.inf)}, "fpc/commanded_position"),
           ("commanded NaN", {"fpc/commanded_position": np.array([np.nan, 0.0, 0.0])}, "fpc/commanded_position"),
           ("an inverted workspace", {"fpc/workspace": np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]])},
            "fpc/workspace"),
           ("a NaN workspace", {"fpc/workspace": np.array([[np.nan, 0, 0], [1.0, 1.0, 1.0]])}, "fpc/workspace"),
           ("a workspace of 5 values", {"fpc/workspace": np.zeros(5)}, "fpc/workspace")]
    for name, extra, key in bad:
        ws = Ws(port)
        r = ws.send(fpc_obs(**extra))
        ws.close()
        check(f"fpc serve: {name} is refused naming {key}", isinstance(r, str) and key in r, r)
    good = [("commanded 1e300", {"fpc/commanded_position": np.full(3, 1e300)}),
            ("workspace [[5,5,5],[6,6,6]] with the arm at the origin",
             {"fpc/workspace": np.array([[5.0, 5, 5], [6.0, 6, 6]])}),
            ("workspace as a nested list", {"fpc/workspace": [[-0.5, -0.5, 0.0], [0.5, 0.5, 0.5]]}),
            ("workspace as a flat list of 6", {"fpc/workspace": [-0.5, -0.5, 0.0, 0.5, 0.5, 0.5]}),
            ("commanded far outside a workspace",
             {"fpc/commanded_position": [-40.0, 3.0, 1e6], "fpc/workspace": [[0, 0, 0], [0.1, 0.1, 0.1]]})]
    for name, extra in good:
        ws = Ws(port)
        acts = []
        for _ in range(3):
            r = ws.send(fpc_obs(**extra))
            if isinstance(r, str):
                acts = r
                break
            acts.append(r["actions"])
        ws.close()
        check(f"fpc serve: {name}: every step finite and within 0.1 m / 0.5 rad",
              not isinstance(acts, str) and step_bounds(acts), acts)
    # A wrapping shape: 6740668386130740806 x 3003 x 3 elements "hold" 1,382 bytes modulo 2^64.
    wrap = {"observation/image": {b"__ndarray__": True, b"data": bytes(1382), b"dtype": "|u1",
                                  b"shape": [6740668386130740806, 3003, 3]}}
    for name, arr in [("a wrapping image shape", wrap["observation/image"]),
                      ("an image of 2^31 rows", {b"__ndarray__": True, b"data": b"", b"dtype": "|u1",
                                                b"shape": [1 << 31, 0, 3]}),
                      ("a '<U1' image", {b"__ndarray__": True, b"data": bytes(4 * 12), b"dtype": "<U1",
                                         b"shape": [2, 2, 3]})]:
        obs = fpc_obs()
        frame = {k: v for k, v in obs.items()}
        raw = msgpack.packb({**{k: msgpack_numpy.pack_array(v) if isinstance(v, np.ndarray) else v
                                for k, v in frame.items()}, "observation/image": arr, "observation/wrist_image": arr})
        ws = Ws(port)
        r = ws.send(raw, raw=True)
        ws.close()
        check(f"fpc serve: {name} is an error frame, and the server lives ({str(r)[:120]})",
              isinstance(r, str) and alive(serve, port), r)
    stop(serve)


def hostile_policy_servers():
    # 3 and 6. Hostile policy servers: fpc eval stops at once with a clear error naming the server
    # (never a signal, never minutes).
    episode = ["--tasks", "drawer", "--trials", "1", "--configs", "no-supervisor", "--policy-retries", "0"]
    for kind, url, expect in [("openvla-deep", "http://127.0.0.1:{}/act", "deeper"),
                              ("cogact-deep", "http://127.0.0.1:{}/api/inference", "deeper"),
                              ("openvla-rows", "http://127.0.0.1:{}/act", "rows"),
                              ("openvla-big", "http://127.0.0.1:{}/act", "larger than"),
                              ("openpi-rows", "ws://127.0.0.1:{}", "rows"),
                              ("openpi-unicode", "ws://127.0.0.1:{}", "not a number type")]:
        try:
            p, port = peer(kind, os.path.join(tmp, kind + ".jsonl"))
        except peer_harness.MissingPeer as e:
            peer_harness.skip(f"fpc eval against {kind}", str(e))
            continue
        spec = ["--policy-spec", "fpc"] if kind.startswith("openpi") else []
        rc, err, secs = run_fpc("eval", "--policy", url.format(port), *spec, *episode, "--out",
                                os.path.join(tmp, kind), timeout=120)
        check(f"fpc eval against {kind}: exit {rc} in {secs:.1f} s, naming the server ({err.strip()[-160:]!r})",
              isinstance(rc, int) and rc > 0 and secs < 60 and f"127.0.0.1:{port}" in err and expect in err, err[-2000:])
        stop(p)


def eval_merge_paths():
    # 4. eval merge: names from a shard's episodes.jsonl never become paths outside --out.
    grid = ["--policy", "expert", "--tasks", "drawer", "--trials", "2", "--configs", "no-supervisor", "--sheets", "3"]
    shards = []
    for i in range(2):
        d = os.path.join(tmp, "merge", f"shard{i}")
        rc, err, _ = run_fpc("eval", *grid, "--shard", f"{i}/2", "--out", d)
        check(f"eval shard {i}/2 ran", rc == 0, err)
        shards.append(d)
    rows = [json.loads(x) for x in open(os.path.join(shards[0], "episodes.jsonl"))]
    sheet = os.path.join(shards[0], "sheets", f"{rows[0]['config']}_{rows[0]['task']}_trial{rows[0]['trial']}.png")
    for field, value in [("config", "../../../esc/"), ("task", "../../esc"), ("trial", -1), ("trial", 99),
                         ("config", "no-supervisor/../../x")]:
        work = os.path.join(tmp, "merge", f"try_{field}_{abs(hash(str(value)))}")
        a, b = os.path.join(work, "a"), os.path.join(work, "b")
        shutil.copytree(shards[0], a)
        shutil.copytree(shards[1], b)
        row = dict(rows[0], **{field: value})
        lines = open(os.path.join(a, "episodes.jsonl")).read().splitlines()
        lines[0] = json.dumps(row)
        open(os.path.join(a, "episodes.jsonl"), "w").write("\n".join(lines) + "\n")
        evil = os.path.join(a, f"sheets/{row['config']}_{row['task']}_trial{row['trial']}.png")
        os.makedirs(os.path.dirname(os.path.normpath(evil)), exist_ok=True)
        if os.path.isfile(sheet):
            shutil.copy(sheet, os.path.normpath(evil))
        out = os.path.join(work, "o1", "o2", "out")  # so that a path escaping --out is not the shard's own
        rel = f"sheets/{row['config']}_{row['task']}_trial{row['trial']}.png"
        os.makedirs(os.path.dirname(os.path.normpath(os.path.join(out, rel))), exist_ok=True)  # the target exists
        before = {os.path.join(r, f) for r, _, fs in os.walk(tmp) for f in fs}
        rc, err, _ = run_fpc("eval", "merge", a, b, "--out", out)
        after = {os.path.join(r, f) for r, _, fs in os.walk(tmp) for f in fs}
        outside = [f for f in after - before if not f.startswith(out + os.sep)]
        check(f"eval merge: a shard's {field} {value!r} is refused naming the file, line and field, nothing "
              f"written outside --out", rc not in (0, "timeout") and "episodes.jsonl" in err and "line 1" in err and
              f"'{field}'" in err and not outside, (rc, err[-600:], outside))
    # A symlink loop in a shard: a clear error naming the file.
    loop = os.path.join(tmp, "merge", "loop")
    shutil.copytree(shards[0], loop)
    os.remove(os.path.join(loop, "results.json"))
    os.symlink("results.json", os.path.join(loop, "results.json"))
    rc, err, _ = run_fpc("eval", "merge", loop, shards[1], "--out", os.path.join(tmp, "merge", "loop_out"))
    check(f"eval merge: a symlink loop in a shard is a clear error ({err.strip()[-160:]!r})",
          rc not in (0, "timeout") and "results.json" in err and "symbolic links" in err and
          "filesystem error" not in err, err[-600:])
    # gen-data merge likewise.
    gloop = os.path.join(tmp, "merge", "gen_loop")
    os.makedirs(gloop)
    os.symlink("fpc_failure.jsonl", os.path.join(gloop, "fpc_failure.jsonl"))
    rc, err, _ = run_fpc("gen-data", "merge", gloop, "--out", os.path.join(tmp, "merge", "gen_loop_out"))
    check(f"gen-data merge: a symlink loop in a shard is a clear error ({err.strip()[-160:]!r})",
          rc not in (0, "timeout") and "fpc_failure.jsonl" in err and "symbolic links" in err and
          "filesystem error" not in err, err[-600:])


def run(section):
    """One section; a crash of the server under test (or anything else) fails it, not the others."""
    try:
        section()
    except peer_harness.MissingPeer as e:
        peer_harness.skip(section.__name__, str(e))
    except Exception as e:  # noqa: BLE001
        check(f"{section.__name__}: ran to its end", False, repr(e))
    finally:
        peer_harness.kill_all(procs)


try:
    only = [x for x in os.environ.get("FPC_ATTACK_ONLY", "").split(",") if x]  # to rerun some sections
    for section in [long_prompts_serve_supervisor, long_prompt_fpc_serve, serve_safety_and_shapes,
                    hostile_policy_servers, eval_merge_paths]:
        if not only or section.__name__ in only:
            run(section)
finally:
    peer_harness.kill_all(procs)
    shutil.rmtree(tmp, ignore_errors=True)

peer_harness.finish(failures, "attack tests passed")
