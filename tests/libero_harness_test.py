#!/usr/bin/env python3
"""fpc serve inside real LIBERO, driven by openpi's own LIBERO harness (examples/libero/main.py from
../shared/peers, unchanged; tests/libero_harness.py only cuts its suite to one task), on LIBERO
from PyPI (requirements.txt), rendering headless through Mesa EGL:

  openpi's harness --(openpi protocol, LIBERO conventions)--> fpc serve --spec openpi-libero
      --(openpi protocol)--> openpi's WebsocketPolicyServer replaying the scripted expert's actions

1. The scripted expert (`python -m fpc.libero expert`, physics only, run as python/fpc/libero.py) finishes libero_spatial task 0
   from init states 0 and 1; its actions are recorded.
2. Those actions, served by openpi's server through `fpc serve --supervisor none --fusion latest`,
   succeed in the harness's own loop (its env at 256x256, 10 warm-up steps, image flips,
   axis-angle state, 220-step limit, its success rule), every step asked of the policy once.
3. The same replay through dual-stream and mean fusion: what fusion does to a replayed expert is
   measured and printed (not required to succeed: fusion blends the chunks of earlier steps).
4. The expert's episode recorded as a demo in LIBERO's own HDF5 layout (as released, and with
   OpenVLA's preprocessing), and read by `fpc inspect` and `fpc gen-data --spec libero`.
5. The same demo in openpi's LeRobot layout (`record --lerobot`, lerobot's own writer), whose
   gen-data records are those of the OpenVLA-preprocessed HDF5.
Usage: libero_harness_test.py PATH_TO_FPC SOURCE_DIR.
Exit 77 (skipped) without LIBERO or the peers, 1 under CI (peer_harness)."""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

FPC, SRC = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

peer_harness.use_peers(("libero.libero.benchmark", "robosuite", "tyro", "imageio", "openpi_client.image_tools",
                        "openpi_client.websocket_client_policy"))
try:
    HARNESS = peer_harness.shared_peer(os.path.join("openpi", "examples", "libero", "main.py"))
    peer_harness.shared_peer(peer_harness.OPENPI_SERVER)
except peer_harness.MissingPeer as e:
    peer_harness.missing_exit(str(e))

SUITE, TASK, EPISODES = "libero_spatial", 0, 2
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
failures, procs = [], []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def serve(*args):
    return peer_harness.start_fpc(FPC, ["serve", "--port", "0"] + [str(a) for a in args],
                                  r" on ws://127\.0\.0\.1:(\d+)", procs)


tmp = tempfile.mkdtemp(prefix="fpc_libero_harness_")
try:
    t0 = time.time()
    expert_out = os.path.join(tmp, "expert")
    # python/fpc/libero.py as a script (what `python -m fpc.libero` runs) needs no compiled module,
    # so this test runs under the sanitizer build too.
    r = subprocess.run([sys.executable, os.path.join(SRC, "python", "fpc", "libero.py"), "expert", "--suite", SUITE,
                        "--tasks", str(TASK),
                        "--inits", f"0-{EPISODES - 1}", "--out", expert_out], capture_output=True, text=True,
                       timeout=900)
    episodes = []
    if r.returncode == 0:
        episodes = json.load(open(os.path.join(expert_out, "expert.json")))["tasks"][0]["episodes"]
    check(f"the scripted expert finishes {SUITE} task {TASK} from init states 0-{EPISODES - 1} "
          f"({[e['steps'] for e in episodes]} steps, {time.time() - t0:.0f} s)",
          r.returncode == 0 and len(episodes) == EPISODES and all(e["success"] for e in episodes), r.stdout + r.stderr)
    replay = os.path.join(tmp, "replay.json")
    json.dump([e["actions"] for e in episodes], open(replay, "w"))
    os.environ["FPC_LIBERO_REPLAY"] = replay

    measured = {}
    only_demos = os.environ.get("FPC_LIBERO_ONLY") == "demos"  # to rerun part 4 alone
    for fusion in (["latest", "dual-stream", "mean"] if episodes and not only_demos else []):
        log = os.path.join(tmp, f"replay_{fusion}.jsonl")
        upstream, uport = peer_harness.peer("openpi-libero-replay", log, procs)
        server, port = serve("--policy", f"ws://127.0.0.1:{uport}", "--policy-spec", "openpi-libero", "--spec",
                             "openpi-libero", "--supervisor", "none", "--fusion", fusion)
        t0 = time.time()
        h = subprocess.run([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), "libero_harness.py"),
                            HARNESS, SUITE, str(TASK), "--args.host", "127.0.0.1", "--args.port", str(port),
                            "--args.replan-steps", "1", "--args.num-trials-per-task", str(EPISODES),
                            "--args.video-out-path", os.path.join(tmp, f"videos_{fusion}")],
                           capture_output=True, text=True, timeout=1800, cwd=tmp)
        took = time.time() - t0
        out = h.stdout + h.stderr
        results = re.findall(r"Success: (True|False)", out)
        calls = [json.loads(x) for x in open(log)] if os.path.exists(log) else []
        seen = sorted({c["episode"] for c in calls if "episode" in c})
        measured[fusion] = (results.count("True"), len(results), took)
        print(f"     {fusion}: {results.count('True')}/{len(results)} episodes succeeded in the harness, "
              f"{len(calls)} policy calls, {took:.0f} s", flush=True)
        check(f"{fusion}: the harness ran {EPISODES} episodes to its end", h.returncode == 0 and
              len(results) == EPISODES and seen == list(range(EPISODES)), out[-3000:])
        if fusion == "latest":
            check("latest: the replayed expert succeeds in openpi's harness through fpc serve, every episode",
                  results == ["True"] * EPISODES, out[-3000:])
            per_episode = [sum(1 for c in calls if c.get("episode") == e) for e in range(EPISODES)]
            check(f"latest: one policy call per harness step, as many as the expert's steps ({per_episode} vs "
                  f"{[e['steps'] for e in episodes]})", per_episode == [e["steps"] for e in episodes], per_episode)
        peer_harness.stop(server)
        peer_harness.stop(upstream)
    # 4. The expert's episode as a demo in LIBERO's HDF5 layout, read by fpc inspect and gen-data.
    if episodes:
        import h5py
        import numpy as np
        demos = {}
        for pre in ("none", "openvla"):
            out = os.path.join(tmp, f"demos_{pre}")
            extra = ["--lerobot", os.path.join(tmp, "openpi_lerobot")] if pre == "openvla" else []
            r = subprocess.run([sys.executable, os.path.join(SRC, "python", "fpc", "libero.py"), "record", "--suite",
                                SUITE, "--tasks", str(TASK), "--inits", "0", "--render", "128", "--preprocess", pre,
                                "--out", out] + extra, capture_output=True, text=True, timeout=900)
            files = [os.path.join(out, f) for f in os.listdir(out) if f.endswith("_demo.hdf5")] if r.returncode == 0 else []
            check(f"record --preprocess {pre}: one TASK_demo.hdf5", r.returncode == 0 and len(files) == 1,
                  r.stdout + r.stderr)
            demos[pre] = files[0] if files else None
        if demos["none"]:
            with h5py.File(demos["none"]) as f:
                d = f["data"]
                demo = d["demo_0"]
                info = json.loads(d.attrs["problem_info"])
                n = episodes[0]["steps"]
                check(f"LIBERO's layout: data/demo_0 with actions, obs/agentview_rgb ... ({n} steps)",
                      demo["actions"].shape == (n, 7) and demo["obs/agentview_rgb"].shape == (n, 128, 128, 3) and
                      demo["obs/eye_in_hand_rgb"].dtype == np.uint8 and demo["obs/ee_states"].shape == (n, 6) and
                      demo["obs/gripper_states"].shape == (n, 2) and demo["obs/joint_states"].shape == (n, 7) and
                      demo["robot_states"].shape == (n, 9) and demo["states"].shape[0] == n and
                      "env_args" in d.attrs and "(:goal" in d.attrs["bddl_file_content"] and
                      info["language_instruction"].startswith("pick up the black bowl"),
                      {k: v.shape for k, v in demo.items() if hasattr(v, "shape")})
                check("the demo's actions are the expert's (same init state, same physics)",
                      np.allclose(demo["actions"][()], np.array(episodes[0]["actions"]), atol=0, rtol=0))
                raw_images = demo["obs/agentview_rgb"][()]
                raw_actions = demo["actions"][()]
            if demos["openvla"]:
                with h5py.File(demos["openvla"]) as f:
                    demo = f["data/demo_0"]
                    kept = demo["actions"][()]
                    images = demo["obs/agentview_rgb"][()]
                prev, want = None, []
                for t, a in enumerate(raw_actions):
                    if not (np.linalg.norm(a[:6]) < 1e-4 and prev is not None and a[6] == prev[6]):
                        want.append(t)
                    prev = a
                check(f"--preprocess openvla: {len(raw_actions) - len(want)} no-ops dropped, images turned upright",
                      np.array_equal(kept, raw_actions[want]) and np.array_equal(images, raw_images[want][:, ::-1, ::-1]),
                      (len(kept), len(want)))
            r = subprocess.run([FPC, "inspect", demos["none"], "--json"], capture_output=True, text=True)
            j = json.loads(r.stdout) if r.returncode == 0 else {}
            read = j.get("read", {})
            check(f"fpc inspect reads it as LIBERO's data ({read.get('steps')} steps, "
                  f"{read.get('gripper', {}).get('keyframes')} keyframes)",
                  r.returncode == 0 and j.get("demos") == 1 and read.get("steps") == episodes[0]["steps"] and
                  read.get("gripper", {}).get("keyframes", 0) >= 2, r.stdout + r.stderr)
            gd = os.path.join(tmp, "gen_data")
            r = subprocess.run([FPC, "gen-data", "--hdf5", demos["none"], "--spec", "libero", "--out", gd],
                               capture_output=True, text=True, timeout=600)
            recs = [json.loads(x) for x in open(os.path.join(gd, "fpc_failure.jsonl"))] if r.returncode == 0 else []
            check(f"fpc gen-data --spec libero on it: {len(recs)} records, each with its image",
                  r.returncode == 0 and len(recs) > 0 and
                  all(os.path.isfile(os.path.join(gd, rec["images"][0])) for rec in recs), r.stdout + r.stderr)

        # 5. The same demo in openpi's LeRobot layout (lerobot's own writer), read by fpc gen-data --spec libero:
        # the records of the OpenVLA-preprocessed HDF5 (the same no-op-free actions).
        lr = os.path.join(tmp, "openpi_lerobot")
        if os.path.isdir(lr) and demos["openvla"]:
            ga, gb = os.path.join(tmp, "gen_openvla"), os.path.join(tmp, "gen_lerobot")
            ra = subprocess.run([FPC, "gen-data", "--hdf5", demos["openvla"], "--spec", "libero", "--out", ga],
                                capture_output=True, text=True, timeout=600)
            rb = subprocess.run([FPC, "gen-data", "--lerobot", lr, "--spec", "libero", "--out", gb],
                                capture_output=True, text=True, timeout=600)
            a = [json.loads(x) for x in open(os.path.join(ga, "fpc_failure.jsonl"))] if ra.returncode == 0 else []
            b = [json.loads(x) for x in open(os.path.join(gb, "fpc_failure.jsonl"))] if rb.returncode == 0 else []

            def same_part(x):  # LeRobot keeps the actions as float32: deltas to float32's precision
                return x["messages"], {k: v for k, v in x["meta"].items() if k not in ("dataset", "file", "delta")}
            check(f"record --lerobot (openpi's layout) read by fpc gen-data --lerobot --spec libero: the OpenVLA "
                  f"HDF5's {len(a)} records", len(a) == len(b) > 0 and all(
                      same_part(x) == same_part(y) and np.allclose(x["meta"]["delta"], y["meta"]["delta"], atol=1e-6)
                      for x, y in zip(a, b)), ra.stderr + rb.stderr + json.dumps(a[:1] + b[:1]))
        else:
            check("record --lerobot wrote openpi's LeRobot layout", False, "no " + lr)

    if measured:
        print("fusion on the replayed expert (" + SUITE + f" task {TASK}, init states 0-{EPISODES - 1}): " +
              ", ".join(f"{k} {v[0]}/{v[1]}" for k, v in measured.items()), flush=True)
finally:
    peer_harness.kill_all(procs)
    shutil.rmtree(tmp, ignore_errors=True)

peer_harness.finish(failures, "libero harness test passed")
