#!/usr/bin/env python3
"""fpc between real models and real harnesses, against the real peer code (requirements.txt's
published peers, on .venv's python; openpi's server module from $FPC_PEERS or ../shared/peers): openpi's own websocket client driving `fpc serve` through recorded episodes,
the closed loop through the socket (fpc eval -> fpc serve), fpc eval against openpi's own
WebsocketPolicyServer, the OpenVLA (json_numpy) and CogACT (multipart) REST protocols, and the
faults (server down, killed mid-episode, too slow, error frame, wrong shapes, NaN actions).
Usage: policy_protocol_test.py PATH_TO_FPC SOURCE_DIR. Exit 77 (skipped) when peers are missing,
1 under CI (peer_harness)."""
import glob
import io
import json
import os
import re
import subprocess
import sys
import tempfile
import time

FPC, SRC = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from peer_harness import free_port, stop, use_peers, wait_port  # noqa: E402
import peer_harness  # noqa: E402

use_peers()
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402
from openpi_client import websocket_client_policy  # noqa: E402

import tfrecord_read  # noqa: E402

failures = []
procs = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[:3000]}")


def fpc(*args, timeout=600, env=None):
    return subprocess.run([FPC] + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def wait_client(port, timeout=120, exclude=()):
    """Waits until some process holds an established TCP connection to `port` (a client that
    started: under ASan on a busy machine fpc eval takes seconds to reach its first step), from a
    client port not in `exclude`; returns that client port, or None at the timeout."""
    end = time.time() + timeout
    while time.time() < end:
        for table in ("/proc/net/tcp", "/proc/net/tcp6"):
            try:
                rows = open(table).read().splitlines()[1:]
            except OSError:
                continue
            for row in rows:
                f = row.split()
                local, remote = int(f[1].rsplit(":", 1)[1], 16), int(f[2].rsplit(":", 1)[1], 16)
                if f[3] == "01" and local == port and remote not in exclude:
                    return remote
        time.sleep(0.05)
    return None


def serve(*args):
    """Starts `fpc serve ... --port 0` and returns (process, port)."""
    p = subprocess.Popen([FPC, "serve", "--port", "0"] + [str(a) for a in args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    procs.append(p)
    line = p.stdout.readline()
    m = re.search(r" on ws://127\.0\.0\.1:(\d+)", line)
    if not m:
        raise RuntimeError("fpc serve did not start: " + line + p.stderr.read())
    return p, int(m.group(1))


def peer(kind, log):
    return peer_harness.peer(kind, log, procs)


def log_lines(path):
    return [json.loads(line) for line in open(path)] if os.path.exists(path) else []


def rlds_episodes(directory):
    """The episodes of an RLDS directory fpc wrote, with PNG/JPEG images decoded."""
    with tempfile.TemporaryDirectory() as tmp:
        proto = os.path.join(SRC, "src", "data", "proto", "example.proto")
        subprocess.run(["protoc", f"--proto_path={os.path.dirname(proto)}", f"--python_out={tmp}", proto], check=True)
        sys.path.insert(0, tmp)
        import example_pb2
        out = []
        for path in sorted(glob.glob(os.path.join(directory, "*.tfrecord*"))):
            for body in tfrecord_read.records(path):
                ex = example_pb2.Example()
                ex.ParseFromString(body)
                f = ex.features.feature
                n = len(f["steps/action"].float_list.value) // 7
                ep = {"seed": f["episode_metadata/seed"].int64_list.value[0],
                      "task": f["episode_metadata/task"].bytes_list.value[0].decode(),
                      "instruction": f["steps/language_instruction"].bytes_list.value[0].decode(),
                      "state": np.array(f["steps/observation/state"].float_list.value, np.float32).reshape(n, 7),
                      "action": np.array(f["steps/action"].float_list.value, np.float32).reshape(n, 7)}
                for cam in ("image_0", "image_1"):
                    ep[cam] = [np.asarray(Image.open(io.BytesIO(b)).convert("RGB"))
                               for b in f[f"steps/observation/{cam}"].bytes_list.value]
                out.append(ep)
        sys.path.remove(tmp)
        return out


def episodes(out):
    return [json.loads(line) for line in open(os.path.join(out, "episodes.jsonl"))]


tmp = tempfile.mkdtemp(prefix="fpc_policy_protocol_")
try:
    # 1. openpi's own client drives `fpc serve` through recorded episodes, as a harness would:
    # the answers equal, step for step, the actions the in-process loop executed.
    rec = os.path.join(tmp, "recorded")
    r = fpc("eval", "--tasks", "pick_place,put_in,drawer", "--trials", "1", "--configs", "fpc", "--record",
            "--record-format", "png", "--jobs", "2", "--out", rec)
    check("eval --record --record-format png", r.returncode == 0, r.stdout + r.stderr)
    ran = episodes(rec) if r.returncode == 0 else []
    # The workspace bound acts on the commanded target, which a recording does not carry (a
    # harness may send it as fpc/commanded_position): replay the episodes that never reached it.
    inside = {(e["task"], e["seed"]) for e in ran if e["safety"]["workspace"] == 0}
    check("at least two recorded episodes stay inside the workspace and ask the supervisor",
          len(inside) >= 2 and sum(e["supervisor_calls"] for e in ran if (e["task"], e["seed"]) in inside) > 0,
          [(e["task"], e["safety"], e["supervisor_calls"]) for e in ran])
    serve_log = os.path.join(tmp, "serve_episodes.jsonl")
    server, port = serve("--workers", "2", "--log", serve_log)
    meta = None
    import threading
    replays = {}

    def replay(ep):
        """One recorded episode through its own connection, as a harness sends it."""
        client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)  # one episode per connection
        answers, supervisor = [], 0
        for t in range(len(ep["action"])):
            obs = {"observation/image": ep["image_0"][t], "observation/wrist_image": ep["image_1"][t],
                   "observation/state": ep["state"][t].astype(np.float64), "prompt": ep["instruction"]}
            if t == 0:
                obs["fpc/seed"] = int(ep["seed"])
            out = client.infer(obs)
            answers.append(out["actions"][0])
            supervisor += "supervisor_kind" in out["fpc"]
        replays[ep["task"]] = (np.array(answers), supervisor, client.get_server_metadata())

    chosen = [ep for ep in (rlds_episodes(os.path.join(rec, "rlds", "fpc")) if r.returncode == 0 else [])
              if (ep["task"], ep["seed"]) in inside]
    threads = [threading.Thread(target=replay, args=(ep,)) for ep in chosen]  # concurrent connections
    [t.start() for t in threads]
    [t.join() for t in threads]
    for ep in chosen:
        answers, supervisor, meta = replays.get(ep["task"], (np.zeros((0, 7)), 0, None))
        err = float(np.max(np.abs(answers - ep["action"].astype(np.float64)))) if len(answers) else float("inf")
        check(f"fpc serve replays the in-process {ep['task']} episode ({len(answers)} steps, {supervisor} supervisor "
              f"calls; {len(chosen)} connections at once): max |difference| {err:.2g}",
              err < 1e-6 and answers.shape == ep["action"].shape, err)
    check("metadata: mode, spec and cameras", meta is not None and meta["mode"] == "fpc" and
          meta["policy_spec"]["name"] == "fpc" and meta["cameras"] == ["image_1"], meta)

    # Healthz, bad observations as text error frames (the connection survives to say why).
    import urllib.request
    check("GET /healthz", urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz").read() == b"OK\n")
    client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)
    try:
        client.infer({"prompt": "pick up the red block", "observation/wrist_image": np.zeros((8, 8), np.float32)})
        check("a bad observation is an error frame", False)
    except RuntimeError as e:
        check("a bad observation is an error frame naming the key", "observation/wrist_image" in str(e), e)
    stop(server)
    # --log: one line per episode, its supervisor answers those of the in-process loop.
    logged = {(x["prompt"], x["seed"]): x for x in log_lines(serve_log)}
    ran_by = {(e["instruction"], e["seed"]): e for e in ran}
    want = {(ep["instruction"], int(ep["seed"])) for ep in chosen}
    check(f"serve --log: one line per episode ({len(logged)} of {len(want)}), each its steps, its answers and "
          f"the loop's ms a step", set(logged) == want and all(
              x["end"] == "connection closed" and x["steps"] == ran_by[k]["steps"] and
              [(c["step"], c["kind"], c["text"]) for c in x["calls"]] ==
              [(c["step"], c["kind"], c["text"]) for c in ran_by[k]["calls"]] and
              x["ms"]["other"]["steps"] + x["ms"]["keyframe"]["steps"] == x["steps"] and
              x["ms"]["other"]["server"] >= x["ms"]["other"]["policy"] > 0 for k, x in logged.items()),
          (list(logged.values())[:1], [ran_by.get(k, {}).get("calls") for k in want]))

    # An API key: refused without it, served with it.
    env = dict(os.environ, FPC_SERVE_API_KEY="s3cret")
    p = subprocess.Popen([FPC, "serve", "--chunk", "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    procs.append(p)
    kport = int(re.search(r":(\d+)", p.stdout.readline()).group(1))
    try:
        websocket_client_policy.WebsocketClientPolicy("127.0.0.1", kport)
        check("no API key: refused", False)
    except Exception as e:  # websockets' InvalidStatus (HTTP 401)
        check("no API key: refused with 401", "401" in str(e), e)
    c = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", kport, api_key="s3cret")
    check("API key: served", c.get_server_metadata()["mode"] == "chunk")
    keyed = ["eval", "--policy", f"ws://127.0.0.1:{kport}", "--tasks", "drawer", "--trials", "1", "--configs",
             "no-supervisor", "--policy-retries", "0", "--out", os.path.join(tmp, "keyed")]
    r = fpc(*keyed, env=dict(os.environ, FPC_POLICY_API_KEY="wrong"))
    check("fpc's client with a wrong key: a clear error", r.returncode != 0 and "401" in r.stderr, r.stderr)
    r = fpc(*keyed, env=dict(os.environ, FPC_POLICY_API_KEY="s3cret"))
    check("fpc's client sends Authorization: Api-Key", r.returncode == 0, r.stderr)
    stop(p)

    # 2. The closed loop through the socket: fpc eval -> fpc serve --chunk gives the in-process table.
    server, port = serve("--chunk", "--workers", "2")
    common = ["--tasks", "pick_place,drawer", "--trials", "2", "--configs", "fpc,no-supervisor", "--jobs", "2"]
    local, remote = os.path.join(tmp, "local"), os.path.join(tmp, "remote")
    r1 = fpc("eval", *common, "--out", local)
    r2 = fpc("eval", *common, "--policy", f"ws://127.0.0.1:{port}", "--out", remote)
    check("eval in-process and through the socket", r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr)
    if r1.returncode == 0 and r2.returncode == 0:
        key = lambda e: (e["config"], e["task"], e["trial"], e["success"], e["grasped"], e["steps"],
                         [(c["step"], c["kind"], c["text"]) for c in e["calls"]])
        a, b = [key(e) for e in episodes(local)], [key(e) for e in episodes(remote)]
        check("the same episodes, step counts and supervisor answers through the socket", a == b, (a, b))
        ta = [ln for ln in r1.stdout.splitlines() if ln.startswith("| fpc") or ln.startswith("| no-supervisor")][:2]
        tb = [ln for ln in r2.stdout.splitlines() if ln.startswith("| fpc") or ln.startswith("| no-supervisor")][:2]
        check("the same success table", ta == tb and len(ta) == 2, (ta, tb))

    # Killed mid-episode: fail-safe stops the episodes in bounded time, and eval still reports.
    t0 = time.time()
    killed = os.path.join(tmp, "killed")
    ev = subprocess.Popen([FPC, "eval", "--policy", f"ws://127.0.0.1:{port}", "--tasks", "pick_place", "--trials", "2",
                           "--configs", "no-supervisor", "--policy-timeout", "1", "--policy-retries", "1", "--out",
                           killed], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # eval first connects once to check the policy, then once per worker: kill the server once an
    # episode runs (a second connection), not while eval is still starting (a start-up error).
    wait_client(port, exclude=(wait_client(port),))
    time.sleep(1.0)
    server.kill()
    out, err = ev.communicate(timeout=120)
    rows = episodes(killed) if ev.returncode == 0 else []
    check(f"server killed mid-episode: eval ends ({time.time() - t0:.1f} s) with the episodes stopped",
          ev.returncode == 0 and any(e["stopped"] and e["policy_failures"] > 0 for e in rows), out + err)
    check("the policy error is recorded", any("refused" in e["policy_error"] or "closed" in e["policy_error"]
                                              for e in rows), [e["policy_error"] for e in rows])

    # Restarted mid-episode: the client reconnects within its retries and the episodes are the
    # in-process ones, step for step.
    fixed = free_port()
    args = ["serve", "--chunk", "--port", str(fixed)]
    first = subprocess.Popen([FPC] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    procs.append(first)
    first.stdout.readline()
    back = os.path.join(tmp, "reconnect")
    ev = subprocess.Popen([FPC, "eval", "--policy", f"ws://127.0.0.1:{fixed}", "--tasks", "pick_place", "--trials", "2",
                           "--configs", "no-supervisor", "--policy-timeout", "2", "--policy-retries", "5", "--out", back],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_client(fixed)
    time.sleep(1.0)
    first.kill()
    first.wait()
    second = subprocess.Popen([FPC] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    procs.append(second)
    out, err = ev.communicate(timeout=300)
    rows = episodes(back) if ev.returncode == 0 else []
    ref = [e for e in (episodes(local) if os.path.exists(os.path.join(local, "episodes.jsonl")) else [])
           if e["config"] == "no-supervisor" and e["task"] == "pick_place"]
    check("server restarted mid-episode: reconnected, no policy failure, the in-process episodes",
          ev.returncode == 0 and len(rows) == 2 and all(e["policy_failures"] == 0 for e in rows) and
          [(e["success"], e["steps"]) for e in rows] == [(e["success"], e["steps"]) for e in ref], out + err)
    stop(second)

    # Server down at start: a clear error, fast.
    dead = free_port()
    t0 = time.time()
    r = fpc("eval", "--policy", f"ws://127.0.0.1:{dead}", "--tasks", "drawer", "--trials", "1", "--configs",
            "no-supervisor", "--policy-timeout", "1", "--policy-retries", "1", "--out", os.path.join(tmp, "down"))
    check(f"server down at start: clear error in {time.time() - t0:.1f} s",
          r.returncode != 0 and f"ws://127.0.0.1:{dead}" in r.stderr and "refused" in r.stderr.lower(), r.stderr)

    # 3.-3b. need openpi's server module, which is on no registry.
    try:
        peer_harness.shared_peer(peer_harness.OPENPI_SERVER)
        have_openpi_server = True
    except peer_harness.MissingPeer as e:
        peer_harness.skip("fpc eval and fpc serve against openpi's WebsocketPolicyServer", str(e))
        have_openpi_server = False
    if have_openpi_server:
        # 3. fpc eval against openpi's own WebsocketPolicyServer: what it sent is what ran.
        log = os.path.join(tmp, "openpi.jsonl")
        srv, port = peer("openpi-replay", log)
        out = os.path.join(tmp, "openpi")
        r = fpc("eval", "--policy", f"ws://127.0.0.1:{port}", "--policy-spec", "fpc", "--fusion", "latest", "--tasks",
                "pick_place", "--trials", "1", "--configs", "no-supervisor", "--record", "--out", out)
        check("eval against openpi's WebsocketPolicyServer", r.returncode == 0, r.stdout + r.stderr)
        if r.returncode == 0:
            lines = log_lines(log)
            sent = [np.array(x["sent"]) for x in lines if "sent" in x]
            obs = [x["obs"] for x in lines if "obs" in x]
            executed = rlds_episodes(os.path.join(out, "rlds", "no-supervisor"))[0]["action"]
            n = len(executed)
            rows = np.array([s[0] for s in sent[:n]])
            check(f"executed actions are the rows the server sent ({n} steps)",
                  len(sent) == n and np.allclose(executed, rows, atol=1e-7), (executed[:3], rows[:3]))
            o0 = obs[0]
            check("the observation openpi's server received", o0["observation/wrist_image"]["dtype"] == "|u1" and
                  o0["observation/wrist_image"]["shape"] == [128, 128, 3] and o0["observation/state"]["shape"] == [7] and
                  isinstance(o0["prompt"], str) and o0["fpc/noise_seed"] == 200000 * 1000003, o0)  # --split test
        stop(srv)

        # Faults through openpi's server: too slow, an error frame, wrong shapes, NaN actions.
        for kind, args, want in [
            ("openpi-slow", ["--policy-timeout", "0.5", "--policy-retries", "0"], "stopped"),
            ("openpi-raise", [], "boom: the model ran out of memory"),
            ("openpi-shape", [], "shape [16, 3]"),
            ("openpi-nan", ["--fusion", "latest"], "non_finite"),
        ]:
            log = os.path.join(tmp, kind + ".jsonl")
            srv, port = peer(kind, log)
            out = os.path.join(tmp, kind)
            t0 = time.time()
            r = fpc("eval", "--policy", f"ws://127.0.0.1:{port}", "--policy-spec", "fpc", "--tasks", "drawer", "--trials",
                    "1", "--configs", "no-supervisor", "--out", out, *args, timeout=120)
            took = time.time() - t0
            if want == "stopped":
                rows = episodes(out) if r.returncode == 0 else []
                check(f"{kind}: fail-safe stops the episode in {took:.1f} s", r.returncode == 0 and rows and
                      rows[0]["stopped"] and rows[0]["steps"] == 1 and "deadline" in rows[0]["policy_error"], r.stderr)
            elif want == "non_finite":
                rows = episodes(out) if r.returncode == 0 else []
                check(f"{kind}: NaN actions are held by the safety layer", r.returncode == 0 and rows and
                      rows[0]["safety"]["non_finite"] > 0 and rows[0]["steps"] > 1, r.stderr)
            else:
                check(f"{kind}: a clear error ({took:.1f} s)", r.returncode != 0 and want in r.stderr and
                      f"ws://127.0.0.1:{port}" in r.stderr, r.stderr)
            stop(srv)

        # fpc serve between a LIBERO-style harness (openpi's client, LIBERO's keys and units) and a
        # remote policy (openpi's server): conventions converted on both sides.
        log = os.path.join(tmp, "chain.jsonl")
        srv, uport = peer("openpi-replay", log)
        server, port = serve("--policy", f"ws://127.0.0.1:{uport}", "--policy-spec", "fpc", "--spec", "openpi-libero",
                             "--supervisor", "none", "--fusion", "latest")
        client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)
        got = []
        for t in range(8):
            img = np.full((224, 224, 3), 40 + t, np.uint8)
            state = np.array([0.1 * t, -0.2, 0.9, 3.1, 0.05, -0.02, 0.04, -0.04])  # eef pos, rotation vector, fingers
            got.append(client.infer({"observation/image": img, "observation/wrist_image": img, "observation/state": state,
                                     "prompt": "put the bowl on the plate"})["actions"])
        sent = [np.array(x["sent"]) for x in log_lines(log) if "sent" in x]
        upstream = [x["obs"] for x in log_lines(log) if "obs" in x]
        a = np.array([g[0] for g in got])
        want_x = np.array([s[0][0] for s in sent]) / 0.05  # LIBERO's OSC: 0.05 m per unit
        want_g = np.array([1.0 if s[0][6] > 0.5 else -1.0 for s in sent])  # LIBERO: -1 open, +1 closed
        check("serve between LIBERO conventions and an openpi policy: actions converted",
              a.shape == (8, 7) and np.allclose(a[:, 0], want_x, atol=1e-5) and np.array_equal(a[:, 6], want_g),
              (a[:, [0, 6]], want_x, want_g))
        st = upstream[1]["observation/state"]["values"] if len(upstream) > 1 else None
        check("serve between LIBERO conventions and an openpi policy: state converted (x, closure)",
              st is not None and abs(st[0] - 0.1) < 1e-9 and abs(st[6]) < 1e-9 and
              upstream[1]["observation/wrist_image"]["shape"] == [224, 224, 3], upstream[1] if upstream else None)
        stop(server)
        stop(srv)

    # 4. REST: OpenVLA (json_numpy) and CogACT (multipart; one action or a chunk).
    for kind, path, spec, rows_per_call in [("openvla", "/act", "openvla-bridge", 1),
                                            ("cogact", "/api/inference", "cogact-bridge", 1),
                                            ("cogact-chunk", "/api/inference", "cogact-fractal", 5)]:
        log = os.path.join(tmp, kind + ".jsonl")
        srv, port = peer(kind, log)
        out = os.path.join(tmp, kind)
        r = fpc("eval", "--policy", f"http://127.0.0.1:{port}{path}", "--policy-spec", spec, "--fusion", "latest",
                "--tasks", "drawer", "--trials", "1", "--configs", "no-supervisor", "--record", "--out", out)
        check(f"{kind}: eval against the REST server", r.returncode == 0, r.stdout + r.stderr)
        if r.returncode == 0:
            lines = log_lines(log)
            sent = [np.array(x["sent"], dtype=np.float64).reshape(-1, 7) for x in lines if "sent" in x]
            obs = [x["obs"] for x in lines if "obs" in x]
            executed = rlds_episodes(os.path.join(out, "rlds", "no-supervisor"))[0]["action"].astype(np.float64)
            want = np.array([s[0] for s in sent[:len(executed)]])
            want[:, 6] = 1.0 - (want[:, 6] > 0.5)  # Bridge / OXE: 1 = open; fpc: 1 = closed
            check(f"{kind}: executed = sent, gripper converted ({len(executed)} steps)",
                  len(sent) == len(executed) and np.allclose(executed, want, atol=1e-6), (executed[:8], want[:8]))
            if kind == "openvla":
                check("openvla: the request", obs[0]["image"] == {"dtype": "|u1", "shape": [256, 256, 3]} and
                      obs[0]["unnorm_key"] == "bridge_orig" and obs[0]["instruction"].startswith("open"), obs[0])
            else:
                check(f"{kind}: a wider-than-tall PNG whose centre square is the camera image",
                      obs[0]["size"] == [130, 128] and obs[0]["centre"] == [128, 128, 3] and
                      "task_description" in obs[0]["query"], obs[0])
        stop(srv)
finally:
    peer_harness.kill_all(procs)

peer_harness.finish(failures, "policy protocol tests passed")
