#!/usr/bin/env python3
"""fpc's LeRobot output, loaded by the real lerobot library (PyPI, requirements.txt):

1. `fpc sim record --format lerobot` (LeRobot v3.0, both cameras as AV1 videos) and `fpc sim record`
   (RLDS) of the same episodes.
2. lerobot's own LeRobotDataset loads the LeRobot copy: every frame's state and action equal the RLDS
   record's float32 values, its task the instruction, its indices and timestamps LeRobot's, and both
   cameras' images the recorded JPEGs within AV1's tolerance.
3. `fpc gen-data` gives the same records from both copies; `fpc inspect` reads the copy.
4. An existing --out is refused and no DIR.partial is left behind.
Usage: lerobot_write_test.py PATH_TO_FPC SOURCE_DIR. Exit 77 (skipped) without lerobot, 1 under CI."""
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile

FPC, SRC = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

peer_harness.use_peers(("lerobot.datasets.lerobot_dataset", "numpy", "PIL.Image", "google.protobuf", "crc32c"))
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
import tfrecord_read  # noqa: E402

failures = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def fpc(*args):
    return subprocess.run([FPC] + [str(a) for a in args], capture_output=True, text=True, timeout=600)


def rlds_episodes(directory, tmp):
    """The RLDS record's episodes: per step state, action, both images (RGB) and the instruction."""
    proto = os.path.join(SRC, "src", "data", "proto", "example.proto")
    subprocess.run(["protoc", f"--proto_path={os.path.dirname(proto)}", f"--python_out={tmp}", proto], check=True)
    sys.path.insert(0, tmp)
    import example_pb2
    shards = sorted(f for f in os.listdir(directory) if ".tfrecord-" in f)
    for shard in shards:
        for body in tfrecord_read.records(os.path.join(directory, shard)):
            ex = example_pb2.Example()
            ex.ParseFromString(body)
            f = ex.features.feature
            n = len(f["steps/observation/image_0"].bytes_list.value)
            yield {"state": np.array(f["steps/observation/state"].float_list.value, np.float32).reshape(n, 7),
                   "action": np.array(f["steps/action"].float_list.value, np.float32).reshape(n, 7),
                   "image_0": [np.asarray(Image.open(io.BytesIO(b)).convert("RGB"))
                               for b in f["steps/observation/image_0"].bytes_list.value],
                   "image_1": [np.asarray(Image.open(io.BytesIO(b)).convert("RGB"))
                               for b in f["steps/observation/image_1"].bytes_list.value],
                   "instruction": f["steps/language_instruction"].bytes_list.value[0].decode()}


tmp = tempfile.mkdtemp(prefix="fpc_lerobot_write_")
try:
    lr, rl = os.path.join(tmp, "sim_lerobot"), os.path.join(tmp, "sim_rlds")
    r1 = fpc("sim", "record", "--task", "all", "--episodes", "1", "--format", "lerobot", "--out", lr, "--quiet")
    r2 = fpc("sim", "record", "--task", "all", "--episodes", "1", "--out", rl, "--quiet")
    check("sim record --format lerobot, and the same episodes as RLDS", r1.returncode == 0 and r2.returncode == 0,
          r1.stderr + r2.stderr)
    check("no sim_lerobot.partial left", not os.path.exists(lr + ".partial"))
    check("sim record prints nothing of SVT-AV1's on stderr", "Svt[" not in r1.stderr, r1.stderr[:500])

    ds = LeRobotDataset("fpc/sim", root=lr, video_backend="pyav")
    eps = list(rlds_episodes(rl, tmp))
    total = sum(len(e["action"]) for e in eps)
    check(f"LeRobotDataset loads it: {ds.meta.total_episodes} episodes, {len(ds)} frames at {ds.fps} fps",
          ds.meta.total_episodes == len(eps) == 4 and len(ds) == total and ds.fps == 10)
    exact, tasks_ok, index_ok = True, True, True
    worst = {"image_0": 0.0, "image_1": 0.0}
    i = 0
    for e, ep in enumerate(eps):
        for t in range(len(ep["action"])):
            item = ds[i]
            exact &= bool(np.array_equal(item["observation.state"].numpy(), ep["state"][t])
                          and np.array_equal(item["action"].numpy(), ep["action"][t]))
            tasks_ok &= item["task"] == ep["instruction"]
            index_ok &= (int(item["episode_index"]) == e and int(item["frame_index"]) == t and int(item["index"]) == i
                         and abs(float(item["timestamp"]) - t / 10.0) < 1e-6)
            for cam in worst:
                got = item[f"observation.images.{cam}"].permute(1, 2, 0).numpy() * 255.0
                worst[cam] = max(worst[cam], float(np.abs(got - ep[cam][t].astype(float)).mean()))
            i += 1
    check(f"every frame's state and action equal the recorded float32 values ({i} frames)", exact)
    check("every frame's task is the episode's instruction", tasks_ok)
    check("episode_index, frame_index, index and timestamp as LeRobot numbers them", index_ok)
    check(f"both cameras' frames equal the recorded JPEGs within AV1's tolerance (worst mean |d| image_0 "
          f"{worst['image_0']:.2f}, image_1 {worst['image_1']:.2f} of 255)", max(worst.values()) < 8.0, worst)
    st = ds.meta.stats
    check("meta/stats.json: the action's mean and std as lerobot reads them",
          st is not None and np.allclose(st["action"]["mean"], np.concatenate([e["action"] for e in eps]).mean(0),
                                         atol=1e-5), st and st.get("action"))
    mean0 = np.mean([np.mean(f, axis=(0, 1)) for e in eps for f in e["image_0"]], axis=0) / 255.0
    im = st.get("observation.images.image_0", {}) if st else {}
    check("meta/stats.json: each camera's per-channel statistics, shaped (3, 1, 1) as lerobot keeps them",
          np.shape(im.get("mean")) == (3, 1, 1) and np.allclose(np.ravel(im["mean"]), mean0, atol=1e-3)
          and np.shape(im.get("q99")) == (3, 1, 1), im.get("mean"))

    ga, gb = os.path.join(tmp, "gen_rlds"), os.path.join(tmp, "gen_lerobot")
    ra = fpc("gen-data", "--rlds", rl, "--out", ga, "--no-preview")
    rb = fpc("gen-data", "--lerobot", lr, "--spec", "fpc_sim", "--out", gb, "--no-preview")
    a = [json.loads(x) for x in open(os.path.join(ga, "fpc_failure.jsonl"))] if ra.returncode == 0 else []
    b = [json.loads(x) for x in open(os.path.join(gb, "fpc_failure.jsonl"))] if rb.returncode == 0 else []

    def same_part(x):
        return x["messages"], {k: v for k, v in x["meta"].items() if k not in ("dataset", "file")}
    check(f"gen-data: the same records from the LeRobot and the RLDS copy ({len(a)})",
          len(a) == len(b) > 0 and all(same_part(x) == same_part(y) for x, y in zip(a, b)), ra.stderr + rb.stderr)
    r = fpc("inspect", lr, "--json")
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    check("fpc inspect: v3.0, two AV1 cameras, 4 episodes",
          j.get("version") == "v3.0" and j.get("episodes", {}).get("present") == 4
          and sorted(j.get("videos", {})) == ["observation.images.image_0", "observation.images.image_1"], r.stdout[-1500:])

    r = fpc("sim", "record", "--task", "pick_place", "--episodes", "1", "--format", "lerobot", "--out", lr)
    check("an existing --out is refused", r.returncode != 0 and "exists" in r.stderr, r.stderr)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

peer_harness.finish(failures, "lerobot_write_test")
