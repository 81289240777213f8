#!/usr/bin/env python3
"""fpc on real LeRobot data: the G1 dataset in ../shared/data/lerobot (LeRobot v2.1, written by the
lerobot library, AV1 video, 3 of its 100 episodes present), read by `fpc inspect` and `fpc gen-data
--lerobot`, with PyAV (what LeRobot decodes video with) and pyarrow (what it writes parquet with) as
the references.

1. inspect: meta, present and absent episodes, the video's codec, and gen-data's refusal of its
   26-D joint-position actions (which also leaves no --out behind).
2. inspect --decode --frames-out: every frame of an episode at its row's timestamp, equal to PyAV's
   rgb24 frames.
3. gen-data on a copy whose action column pyarrow rewrote to 7 values (the right arm's joint deltas
   and the right hand's closure as the gripper; the video, timestamps, tasks and meta stay the
   lerobot library's): records from every episode, images equal to PyAV's frames within JPEG's
   tolerance, --episodes subsets.
4. LeRobot v3.0 written by the lerobot library itself from the bundled Bridge shard (the committed
   tests/fixtures/lerobot, made by make_fixtures.py; AV1, h264 and hevc video, and an image
   feature), and v2.1 written by lerobot 0.3.3: gen-data gives the RLDS shard's records, and its images are PyAV's frames at each
   row's time (video) or the shard's pixels (image feature).
5. Bad inputs, each a clear error naming the file and episode, and no fpc_failure.jsonl: a codec
   info.json does not match, fewer video frames than the episode's length, a timestamp past the
   video's end (episode 2's video where episode 1's belongs), a truncated parquet, a task index with no task; a missing mp4 or parquet makes an
   episode absent, named, and the others are read.
Usage: lerobot_test.py PATH_TO_FPC SOURCE_DIR. Exit 77 (skipped) without PyAV/pyarrow or the data,
1 under CI (peer_harness)."""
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

peer_harness.use_peers(("av", "pyarrow.parquet", "numpy", "PIL.Image"))
import av  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from PIL import Image  # noqa: E402

try:
    G1 = peer_harness.shared_data(os.path.join("lerobot", "g1_policy_train"))
except peer_harness.MissingPeer as e:
    peer_harness.missing_exit(str(e))

CAM = "observation.images.cam_high"
failures = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def fpc(*args):
    return subprocess.run([FPC] + [str(a) for a in args], capture_output=True, text=True, timeout=600)


def video(root, ep):
    return os.path.join(root, "videos", "chunk-000", CAM, f"episode_{ep:06d}.mp4")


def parquet(root, ep):
    return os.path.join(root, "data", "chunk-000", f"episode_{ep:06d}.parquet")


def pyav_frames(path):
    with av.open(path) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def copy_dataset(dst):
    shutil.copytree(G1, dst)
    for root, dirs, files in os.walk(dst):  # the shared copy is read-only
        for n in dirs + files:
            os.chmod(os.path.join(root, n), 0o755 if n in dirs else 0o644)
    return dst


def seven_d_copy(dst):
    """The G1 dataset with its action column rewritten to 7 values a frame, as pyarrow writes it."""
    copy_dataset(dst)
    for ep in (1, 2, 4):
        t = pq.read_table(parquet(dst, ep))
        s = np.array(t.column("observation.state").to_pylist(), dtype=np.float32)
        arm = np.diff(s[:, 7:13], axis=0, append=s[-1:, 7:13])           # right arm joint deltas
        closed = (s[:, 20:26].mean(axis=1) < 0.5).astype(np.float32)      # right hand closed
        action = np.concatenate([arm, closed[:, None]], axis=1)
        col = pa.FixedSizeListArray.from_arrays(pa.array(action.reshape(-1), pa.float32()), 7)
        t = t.set_column(t.schema.get_field_index("action"), "action", col)
        meta = dict(t.schema.metadata or {})
        hf = json.loads(meta[b"huggingface"])
        hf["info"]["features"]["action"]["length"] = 7
        meta[b"huggingface"] = json.dumps(hf).encode()
        pq.write_table(t.replace_schema_metadata(meta), parquet(dst, ep))
    info_path = os.path.join(dst, "meta", "info.json")
    info = json.load(open(info_path))
    info["features"]["action"] = {"dtype": "float32", "shape": [7],
                                  "names": [["d0", "d1", "d2", "d3", "d4", "d5", "gripper"]]}
    json.dump(info, open(info_path, "w"), indent=4)
    return dst


def records(out):
    return [json.loads(line) for line in open(os.path.join(out, "fpc_failure.jsonl"))]


def gen(root, out, *extra):
    return fpc("gen-data", "--lerobot", root, "--spec", "lerobot", "--camera", "cam_high", "--out", out,
               "--no-preview", *extra)


def refused(name, root, out, must, *extra):
    r = gen(root, out, *extra)
    text = r.stdout + r.stderr
    check(f"{name}: refused with a clear error", r.returncode != 0 and all(m in text for m in must),
          f"rc={r.returncode} {text}")
    print("     " + (text.strip().splitlines() or [""])[-1][:400], flush=True)
    check(f"{name}: no fpc_failure.jsonl", not os.path.exists(os.path.join(out, "fpc_failure.jsonl")))


tmp = tempfile.mkdtemp(prefix="fpc_lerobot_")
try:
    # 1. inspect the real dataset
    r = fpc("inspect", G1, "--json")
    check("inspect G1 --json", r.returncode == 0, r.stderr)
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    check("inspect: v2.1, 100 episodes in meta, 35965 frames",
          j.get("version") == "v2.1" and j.get("total_episodes") == 100 and j.get("total_frames") == 35965, j)
    eps = j.get("episodes", {})
    check("inspect: episodes 1, 2, 4 present (1093 frames), 97 absent, first 0 and 3",
          eps.get("present_indices") == [1, 2, 4] and eps.get("present_frames") == 1093 and eps.get("absent") == 97
          and [a["episode"] for a in eps.get("absent_first", [])][:2] == [0, 3], eps)
    check("inspect: features in info.json's order",
          [f["name"] for f in j.get("features", [])][:3] == ["observation.state", "action", CAM], j.get("features"))
    v = j.get("videos", {}).get(CAM, {})
    check("inspect: the video is AV1 640x480, 3 files", v == {"codec": "av1", "width": 640, "height": 480, "files": 3}, v)
    check("inspect: no video problems", j.get("video_problems") == [], j.get("video_problems"))
    check("inspect: gen-data refused for 26-D joint positions",
          "shape [26]" in j.get("gen_data", "") and "joint positions" in j.get("gen_data", ""), j.get("gen_data"))
    r = fpc("inspect", G1)
    check("inspect G1 (text)", r.returncode == 0 and "LeRobot dataset g1_policy_train v2.1" in r.stdout
          and "absent: 97" in r.stdout and "gen-data: refused" in r.stdout, r.stdout + r.stderr)
    print(r.stdout)
    out = os.path.join(tmp, "g1_refused")
    r = fpc("gen-data", "--lerobot", G1, "--out", out)
    check("gen-data on G1: refused, naming info.json and the joint positions",
          r.returncode != 0 and "meta/info.json" in r.stderr and "joint positions" in r.stderr, r.stderr)
    check("gen-data on G1: nothing written", not os.path.exists(out))

    # 2. every frame of episode 1, decoded at its row's timestamp, equal to PyAV's
    frames_dir = os.path.join(tmp, "frames")
    r = fpc("inspect", G1, "--episodes", "1", "--frames-out", frames_dir, "--json")
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    check("inspect --frames-out: 393 frames of episode 1", j.get("decoded", {}).get(CAM) == {"episodes": 1, "frames": 393},
          r.stdout[-2000:] + r.stderr)
    ref = pyav_frames(video(G1, 1))
    got_dir = os.path.join(frames_dir, CAM, "episode_000001")
    worst = 0
    for i in range(len(ref)):
        got = np.asarray(Image.open(os.path.join(got_dir, f"frame_{i:06d}.png")))
        worst = max(worst, int(np.abs(got.astype(int) - ref[i].astype(int)).max()))
    check(f"fpc's frames equal PyAV's rgb24 frames (393 frames, max difference {worst})",
          len(ref) == 393 and worst == 0, worst)

    # 3. gen-data on the 7-D copy
    seven = seven_d_copy(os.path.join(tmp, "g1_7d"))
    out = os.path.join(tmp, "gen")
    r = gen(seven, out)
    check("gen-data --lerobot (7-D copy)", r.returncode == 0, r.stdout + r.stderr)
    stats = json.load(open(os.path.join(out, "stats.json"))) if r.returncode == 0 else {}
    check("gen-data: 3 episodes read, 1093 steps, keyframes found",
          stats.get("episodes_read") == 3 and stats.get("steps_read") == 1093 and stats.get("keyframes", 0) >= 3, stats)
    check("gen-data: 97 absent episodes named in stats and on stderr",
          len(stats.get("inputs", [{}])[0].get("absent_episodes", [])) == 97 and "97 of 100 episodes are absent" in r.stderr,
          r.stderr)
    check("gen-data: camera cam_high", stats.get("camera") == "cam_high", stats.get("camera"))
    recs = records(out) if r.returncode == 0 else []
    check("gen-data: records with the dataset's task", recs and all(
        "pick up the yellow bottle on the table" in json.dumps(x) for x in recs), recs[:1])
    # Each record's image against PyAV's frame of that step (JPEG quality 95).
    frames = {ep: pyav_frames(video(G1, ep)) for ep in (1, 2, 4)}
    worst, compared = 0.0, 0
    for x in recs:
        for rel in x.get("images", []):
            name = os.path.basename(rel)  # ep000001_t0123_cam_high.jpg
            ep, step = int(name[2:8]), int(name.split("_t")[1][:4])
            got = np.asarray(Image.open(os.path.join(out, rel)).convert("RGB")).astype(float)
            worst = max(worst, float(np.abs(got - frames[ep][step]).mean()))
            compared += 1
    check(f"gen-data images equal PyAV's frames within JPEG's tolerance ({compared} images, worst mean |d| "
          f"{worst:.2f})", compared > 0 and worst < 3.0, worst)
    out2 = os.path.join(tmp, "gen_subset")
    r = gen(seven, out2, "--episodes", "2,4")
    s2 = json.load(open(os.path.join(out2, "stats.json"))) if r.returncode == 0 else {}
    check("gen-data --episodes 2,4: 2 episodes", s2.get("episodes_read") == 2, r.stdout + r.stderr)
    # The same through the Python module (build/python beside the fpc under test), in its own process:
    # a sanitized build's module cannot load into an uninstrumented python (scripts/sanitize.sh).
    code = ("import json, sys, fpc; print(json.dumps(fpc.gen_data(sys.argv[1], lerobot=sys.argv[2], spec='lerobot', "
            "camera='cam_high', episodes='4')))")
    env = dict(os.environ, PYTHONPATH=os.path.join(os.path.dirname(FPC), "python"))
    r = subprocess.run([sys.executable, "-c", code, os.path.join(tmp, "gen_py"), seven], capture_output=True,
                       text=True, env=env, timeout=300)
    if "AddressSanitizer" in r.stderr or "ASan runtime" in r.stderr:
        print("note: the Python module of a sanitized build is not loaded here (scripts/sanitize.sh)")
    else:
        s4 = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {}
        check("fpc.gen_data(lerobot=..., episodes='4'): 1 episode", s4.get("episodes_read") == 1, r.stderr)
    r = gen(seven, os.path.join(tmp, "gen_absent"), "--episodes", "0,3")
    check("gen-data --episodes 0,3 (both absent): an error naming the missing file, nothing written",
          r.returncode != 0 and "none of the 2 episodes" in r.stderr and "episode_000000.parquet" in r.stderr
          and not os.path.exists(os.path.join(tmp, "gen_absent", "fpc_failure.jsonl")), r.stderr)
    r = gen(seven, os.path.join(tmp, "gen_none"), "--episodes", "100")
    check("gen-data --episodes 100: not in meta", r.returncode != 0 and "episode 100" in r.stderr, r.stderr)

    # 4. LeRobot v3.0 as the lerobot library (0.4.2) wrote it from the bundled Bridge shard
    # (tests/fixtures/lerobot/make_fixtures.py): 25 episodes in one parquet and one AV1 file.
    fixtures = os.path.join(SRC, "tests", "fixtures", "lerobot")
    v30 = os.path.join(fixtures, "bridge_v30_video")
    r = fpc("inspect", v30, "--spec", "bridge", "--json")
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    check("inspect v3.0: 25 episodes, 250 frames, 4 tasks, 19 keyframes under the bridge spec",
          j.get("version") == "v3.0" and j.get("episodes", {}).get("present") == 25 and j.get("tasks") == 4
          and j.get("read", {}).get("gripper", {}).get("keyframes") == 19, r.stdout[-2000:] + r.stderr)
    out_rlds, out_v30 = os.path.join(tmp, "bridge_rlds"), os.path.join(tmp, "bridge_v30")
    ra = fpc("gen-data", "--rlds", os.path.join(SRC, "data", "rlds", "bridge_dataset", "1.0.0"), "--spec", "bridge",
             "--out", out_rlds, "--no-preview")
    rb = fpc("gen-data", "--lerobot", v30, "--spec", "bridge", "--out", out_v30, "--no-preview")
    check("gen-data on the RLDS shard and on its LeRobot v3.0 copy", ra.returncode == 0 and rb.returncode == 0,
          ra.stderr + rb.stderr)
    a = records(out_rlds) if ra.returncode == 0 else []
    b = records(out_v30) if rb.returncode == 0 else []

    def same_part(x):
        return x["messages"], {k: v for k, v in x["meta"].items() if k not in ("dataset", "file")}
    check(f"the same records from both ({len(a)} records: prompts, answers, episodes, steps, keyframes, deltas)",
          len(a) == len(b) > 0 and all(same_part(x) == same_part(y) for x, y in zip(a, b)))
    # Each image: fpc's frame against the frame PyAV decodes at the row's time (the episode's
    # from_timestamp in the shared file plus its timestamp), and against the shard's JPEG (AV1's loss).
    eps = pq.read_table(os.path.join(v30, "meta", "episodes", "chunk-000", "file-000.parquet")).to_pylist()
    start = {e["episode_index"]: e["videos/observation.images.image_0/from_timestamp"] for e in eps}
    with av.open(os.path.join(v30, "videos", "observation.images.image_0", "chunk-000", "file-000.mp4")) as c:
        by_time = [(float(f.time), f.to_ndarray(format="rgb24")) for f in c.decode(video=0)]
    worst_ref, worst_src = 0.0, 0.0
    for x, y in zip(a, b):
        want = start[y["meta"]["episode"]] + y["meta"]["step"] / 5.0
        ref = min(by_time, key=lambda tf: abs(tf[0] - want))[1].astype(float)
        got = np.asarray(Image.open(os.path.join(out_v30, y["images"][0])).convert("RGB")).astype(float)
        src = np.asarray(Image.open(os.path.join(out_rlds, x["images"][0])).convert("RGB")).astype(float)
        worst_ref = max(worst_ref, float(np.abs(got - ref).mean()))
        worst_src = max(worst_src, float(np.abs(got - src).mean()))
    check(f"v3.0 images: PyAV's frame at each row's time within JPEG's tolerance (worst mean |d| {worst_ref:.2f} "
          f"on 64x64); the shard's JPEG within AV1's (worst {worst_src:.2f})", b and worst_ref < 4.0 and worst_src < 12.0)
    # Exactly, without JPEG: every frame of every episode as PNG, against PyAV's at the same time.
    def frames_match(root, episodes, name):
        eps = pq.read_table(os.path.join(root, "meta", "episodes", "chunk-000", "file-000.parquet")).to_pylist()
        start = {e["episode_index"]: e["videos/observation.images.image_0/from_timestamp"] for e in eps}
        with av.open(os.path.join(root, "videos", "observation.images.image_0", "chunk-000", "file-000.mp4")) as c:
            by_time = [(float(f.time), f.to_ndarray(format="rgb24")) for f in c.decode(video=0)]
        frames_dir = os.path.join(tmp, name + "_frames")
        r = fpc("inspect", root, "--spec", "bridge", "--frames-out", frames_dir)
        mismatched = 0
        for e in range(episodes):
            for t in range(10):
                ref = min(by_time, key=lambda tf: abs(tf[0] - (start[e] + t / 5.0)))[1]
                path = os.path.join(frames_dir, "observation.images.image_0", f"episode_{e:06d}", f"frame_{t:06d}.png")
                mismatched += int(not os.path.exists(path) or not np.array_equal(np.asarray(Image.open(path)), ref))
        check(f"{name}: frames at from_timestamp + timestamp in the shared file: all {episodes * 10} equal PyAV's "
              f"({mismatched} differ)", r.returncode == 0 and mismatched == 0, r.stderr)

    frames_match(v30, 25, "v3.0 AV1")
    for codec in ("h264", "hevc"):  # the other codecs lerobot encodes with
        root = os.path.join(fixtures, f"bridge_v30_{codec}")
        out_c = os.path.join(tmp, f"bridge_{codec}")
        r = fpc("gen-data", "--lerobot", root, "--spec", "bridge", "--out", out_c, "--no-preview")
        c = records(out_c) if r.returncode == 0 else []
        check(f"v3.0 {codec}: gen-data gives the RLDS records of its 5 episodes",
              c and [same_part(x) for x in c] == [same_part(x) for x in a if x["meta"]["episode"] < 5], r.stderr)
        frames_match(root, 5, f"v3.0 {codec}")
    # v2.1 as lerobot 0.3.3 wrote it: one parquet and one mp4 an episode.
    v21 = os.path.join(fixtures, "bridge_v21_video")
    out_21 = os.path.join(tmp, "bridge_v21")
    r = fpc("gen-data", "--lerobot", v21, "--spec", "bridge", "--out", out_21, "--no-preview")
    c = records(out_21) if r.returncode == 0 else []
    check("v2.1 (lerobot 0.3.3): gen-data gives the RLDS records of its 5 episodes",
          c and [same_part(x) for x in c] == [same_part(x) for x in a if x["meta"]["episode"] < 5], r.stderr)
    frames_dir = os.path.join(tmp, "v21_frames")
    r = fpc("inspect", v21, "--spec", "bridge", "--frames-out", frames_dir)
    mismatched = 0
    for e in range(5):
        ref = pyav_frames(os.path.join(v21, "videos", "chunk-000", "observation.images.image_0", f"episode_{e:06d}.mp4"))
        for t in range(10):
            path = os.path.join(frames_dir, "observation.images.image_0", f"episode_{e:06d}", f"frame_{t:06d}.png")
            mismatched += int(not os.path.exists(path) or not np.array_equal(np.asarray(Image.open(path)), ref[t]))
    check(f"v2.1: all 50 frames equal PyAV's ({mismatched} differ)", r.returncode == 0 and mismatched == 0, r.stderr)

    v30i = os.path.join(fixtures, "bridge_v30_image")
    out_img = os.path.join(tmp, "bridge_v30_image")
    r = fpc("gen-data", "--lerobot", v30i, "--spec", "bridge", "--out", out_img, "--no-preview")
    c = records(out_img) if r.returncode == 0 else []
    check("gen-data on the v3.0 image-feature copy (5 episodes): the RLDS records of those episodes",
          c and [same_part(x) for x in c] == [same_part(x) for x in a if x["meta"]["episode"] < 5], r.stderr)
    lossless = all(np.array_equal(np.asarray(Image.open(os.path.join(out_img, y["images"][0])).convert("RGB")),
                                  np.asarray(Image.open(os.path.join(out_rlds, x["images"][0])).convert("RGB")))
                   for x, y in zip([x for x in a if x["meta"]["episode"] < 5], c))
    check("v3.0 image features: the PNG bytes lerobot stored are the shard's pixels", c and lossless)

    # 5. bad inputs, each on its own copy
    def bad_copy(name):
        return seven_d_copy(os.path.join(tmp, name))

    d = bad_copy("codec")
    info = json.load(open(os.path.join(d, "meta", "info.json")))
    info["features"][CAM]["info"]["video.codec"] = "h264"
    json.dump(info, open(os.path.join(d, "meta", "info.json"), "w"))
    refused("info.json names h264 for an AV1 file", d, os.path.join(d + "_out"),
            ["episode_000001.mp4", "episode 1", "'h264'", "av1"])

    d = bad_copy("short_video")  # episode 2's video (343 frames) where episode 1's (393) belongs
    shutil.copyfile(video(d, 2), video(d, 1))
    refused("fewer video frames than the episode's length", d, d + "_out", ["episode_000001.mp4", "episode 1", "frames"])

    d = bad_copy("late_timestamp")
    t = pq.read_table(parquet(d, 4))
    ts = t.column("timestamp").to_pylist()
    ts[-1] += 100.0
    t = t.set_column(t.schema.get_field_index("timestamp"), "timestamp", pa.array(ts, pa.float32()))
    pq.write_table(t, parquet(d, 4))
    refused("a timestamp past the video's end", d, d + "_out", ["episode_000004.mp4", "episode 4", "past"])

    d = bad_copy("truncated_parquet")
    data = open(parquet(d, 2), "rb").read()
    open(parquet(d, 2), "wb").write(data[: len(data) // 2])
    refused("a truncated parquet", d, d + "_out", ["episode_000002.parquet", "episode 2"])
    r = gen(d, d + "_skip", "--skip-corrupt")
    s5 = json.load(open(os.path.join(d + "_skip", "stats.json"))) if r.returncode == 0 else {}
    check("--skip-corrupt: the truncated episode skipped, named, the other two read",
          s5.get("episodes_read") == 2 and s5.get("episodes_skipped") == 1
          and s5.get("skipped", [{}])[0].get("file") == "data/chunk-000/episode_000002.parquet", r.stderr + str(s5))

    d = bad_copy("no_task")
    open(os.path.join(d, "meta", "tasks.jsonl"), "w").write(json.dumps({"task_index": 5, "task": "x"}) + "\n")
    refused("a task index with no task", d, d + "_out", ["episode_000001.parquet", "task_index 0", "tasks.jsonl"])

    d = bad_copy("missing_files")
    os.remove(video(d, 2))
    os.remove(parquet(d, 4))
    out = d + "_out"
    r = gen(d, out)
    s3 = json.load(open(os.path.join(out, "stats.json"))) if r.returncode == 0 else {}
    absent = s3.get("inputs", [{}])[0].get("absent_episodes", [])
    check("a missing mp4 and a missing parquet: those episodes absent, the other read",
          r.returncode == 0 and s3.get("episodes_read") == 1 and 2 in absent and 4 in absent and 1 not in absent,
          r.stdout + r.stderr)
    r = fpc("inspect", d, "--json")
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    check("inspect names the missing files", j.get("episodes", {}).get("present_indices") == [1], r.stdout[-1500:])
finally:
    shutil.rmtree(tmp, ignore_errors=True)

peer_harness.finish(failures, "lerobot_test")
