#!/usr/bin/python3
"""`fpc inspect` and `fpc gen-data` as a user runs them, on the bundled Bridge shard, checked
against the independent Python pipeline (bench/python_gen_data.py), plus the CLI's error paths
on corrupted copies and an HDF5 file in LIBERO layout written with h5py.
Usage: gen_data_cli_test.py PATH_TO_FPC SOURCE_DIR"""
import json
import os
import shutil
import subprocess
import sys
import tempfile

import h5py
import numpy as np

FPC, SRC = sys.argv[1], sys.argv[2]
BRIDGE = os.path.join(SRC, "data", "rlds", "bridge_dataset", "1.0.0")
SHARD = "bridge_dataset-train.tfrecord-00000-of-00001"
failures = []


def check(name, cond, detail=""):
    if not cond:
        failures.append(f"{name}: {detail}")


def fpc(*args):
    return subprocess.run([FPC] + list(args), capture_output=True, text=True)


def read(path, mode="rb"):
    with open(path, mode) as f:
        return f.read()


tmp = tempfile.mkdtemp(prefix="fpc_cli_")
try:
    r = fpc("inspect", BRIDGE)
    check("inspect", r.returncode == 0 and "split train: 25 episodes" in r.stdout and "250 steps" in r.stdout
          and "steps/observation/image_0" in r.stdout and "[64x64x3] jpeg" in r.stdout
          and "8x  put carrot on plate" in r.stdout and "MISSING" in r.stdout, r.stdout + r.stderr)
    r = fpc("inspect", BRIDGE, "--json")
    check("inspect json", r.returncode == 0 and json.loads(r.stdout)["read"]["episodes"] == 25, r.stderr)
    r = fpc("inspect", os.path.join(tmp, "nope"))
    check("inspect missing", r.returncode == 1 and "does not exist" in r.stderr, r.stderr)

    out = os.path.join(tmp, "fpc")
    r = fpc("gen-data", "--rlds", BRIDGE, "--spec", "bridge", "--split", "train", "--out", out)
    check("gen-data", r.returncode == 0 and "76 records" in r.stdout, r.stdout + r.stderr)
    py = os.path.join(tmp, "py")
    subprocess.run(["/usr/bin/python3", os.path.join(SRC, "bench", "python_gen_data.py"), BRIDGE, py], check=True,
                   capture_output=True)
    check("same records as the independent pipeline",
          read(os.path.join(out, "fpc_failure.jsonl")) == read(os.path.join(py, "fpc_failure.jsonl")))
    for line in read(os.path.join(out, "fpc_failure.jsonl"), "r").splitlines():
        rel = json.loads(line)["images"][0]
        check(f"image {rel}", read(os.path.join(out, rel)) == read(os.path.join(py, rel)))
    stats = json.loads(read(os.path.join(out, "stats.json"), "r"))
    check("stats", stats["retained_frames"] == 76 and stats["pre_keyframe_yes"] == 24, stats)
    import xml.etree.ElementTree as ET
    svg = ET.parse(os.path.join(out, "preview.svg")).getroot()
    images = [e for e in svg.iter() if e.tag.endswith("image")]
    check("preview.svg", len(images) == 48 and all("base64," in (e.get("{http://www.w3.org/1999/xlink}href") or "")
                                                     for e in images), len(images))
    info = json.loads(read(os.path.join(out, "dataset_info.json"), "r"))
    check("llama-factory entry", info["fpc_failure"]["columns"] == {"messages": "messages", "images": "images"}, info)

    # The paper's "w/o correction" data: the same records and labels, Yes./No. only.
    nc = os.path.join(tmp, "no_correction")
    r = fpc("gen-data", "--rlds", BRIDGE, "--spec", "bridge", "--split", "train", "--out", nc, "--no-correction",
            "--quiet")
    full = [json.loads(x) for x in read(os.path.join(out, "fpc_failure.jsonl"), "r").splitlines()]
    bare = [json.loads(x) for x in read(os.path.join(nc, "fpc_failure.jsonl"), "r").splitlines()]
    answer = lambda rec: rec["messages"][1]["content"]
    check("--no-correction: Yes./No. only, the same labels",
          r.returncode == 0 and len(bare) == len(full) and all(answer(b) in ("Yes.", "No.") for b in bare) and
          [answer(b) for b in bare] == [answer(f).split(" ")[0] for f in full] and
          any(answer(f) != answer(f).split(" ")[0] for f in full), r.stderr)
    check("--no-correction in stats.json", json.loads(read(os.path.join(nc, "stats.json"), "r"))["corrections"] is False
          and stats.get("corrections") is not False)

    # Shards through the CLI, then merge.
    for i in range(2):
        r = fpc("gen-data", "--rlds", BRIDGE, "--out", os.path.join(tmp, f"s{i}"), "--shard", f"{i}/2", "--quiet")
        check(f"shard {i}", r.returncode == 0 and r.stdout == "", r.stdout + r.stderr)
    r = fpc("gen-data", "merge", os.path.join(tmp, "s0"), os.path.join(tmp, "s1"), "--out", os.path.join(tmp, "m"))
    check("merge", r.returncode == 0 and read(os.path.join(tmp, "m", "fpc_failure.jsonl")) ==
          read(os.path.join(out, "fpc_failure.jsonl")), r.stderr)
    r = fpc("gen-data", "merge", os.path.join(tmp, "nothing"), "--out", os.path.join(tmp, "m2"))
    check("merge missing", r.returncode == 1 and "not a finished gen-data output" in r.stderr, r.stderr)
    r = fpc("gen-data", "merge", os.path.join(tmp, "s1"), "--out", os.path.join(tmp, "m2"))
    check("merge of an incomplete split", r.returncode == 1 and "0/2 missing" in r.stderr, r.stderr)
    r = fpc("gen-data", "merge", os.path.join(tmp, "s0"), os.path.join(tmp, "s0"), "--out", os.path.join(tmp, "m2"))
    check("merge of a shard twice", r.returncode == 1 and "given twice" in r.stderr, r.stderr)
    check("nothing merged", not os.path.exists(os.path.join(tmp, "m2", "fpc_failure.jsonl")))
    # A resubmitted shard with the same options is skipped; other options run.
    before = os.path.getmtime(os.path.join(tmp, "s0", "fpc_failure.jsonl"))
    r = fpc("gen-data", "--rlds", BRIDGE, "--out", os.path.join(tmp, "s0"), "--shard", "0/2", "--skip-done")
    check("--skip-done", r.returncode == 0 and "is complete" in r.stdout and
          os.path.getmtime(os.path.join(tmp, "s0", "fpc_failure.jsonl")) == before, r.stdout + r.stderr)
    r = fpc("gen-data", "--rlds", BRIDGE, "--out", os.path.join(tmp, "s0"), "--shard", "0/2", "--skip-done",
            "--window", "2")
    check("--skip-done, other options", r.returncode == 0 and "is complete" not in r.stdout, r.stdout + r.stderr)
    r = fpc("gen-data", "merge", os.path.join(tmp, "s0"), os.path.join(tmp, "s1"), "--out", os.path.join(tmp, "m2"))
    check("merge of shards made with other options", r.returncode == 1 and "other options" in r.stderr, r.stderr)
    # A merge input whose image path leaves its directory.
    evil = os.path.join(tmp, "evil")
    shutil.copytree(os.path.join(tmp, "s1"), evil)
    lines = read(os.path.join(evil, "fpc_failure.jsonl"), "r").splitlines()
    rec = json.loads(lines[0])
    rec["images"] = ["../secret.txt"]
    lines[0] = json.dumps(rec)
    open(os.path.join(evil, "fpc_failure.jsonl"), "w").write("\n".join(lines) + "\n")
    open(os.path.join(tmp, "secret.txt"), "w").write("secret")
    r = fpc("gen-data", "merge", os.path.join(tmp, "s0"), evil, "--out", os.path.join(tmp, "m3"))
    check("merge refuses an image path outside its output", r.returncode == 1 and "leaves the output" in r.stderr and
          not os.path.exists(os.path.join(tmp, "secret.txt.tmp")), r.stderr)

    # The output is never the input, inside it, or around it.
    copy = os.path.join(tmp, "copy")
    shutil.copytree(BRIDGE, copy)
    info_before = read(os.path.join(copy, "dataset_info.json"))
    for target, word in ((copy, "is"), (os.path.join(copy, "out"), "is inside"), (tmp, "contains")):
        r = fpc("gen-data", "--rlds", copy, "--out", target, "--quiet")
        check(f"--out {word} the input", r.returncode == 1 and f"{word} the input" in r.stderr, r.stderr)
    check("the input is untouched", read(os.path.join(copy, "dataset_info.json")) == info_before and
          not os.path.exists(os.path.join(copy, "out")))

    # A corrupted copy: exit 1 naming file, record and offset; nothing complete-looking left.
    bad = os.path.join(tmp, "bad")
    os.makedirs(bad)
    for f in ("dataset_info.json", "features.json"):
        shutil.copy(os.path.join(BRIDGE, f), bad)
    data = bytearray(read(os.path.join(BRIDGE, SHARD)))
    data[len(data) // 2] ^= 0xFF
    open(os.path.join(bad, SHARD), "wb").write(bytes(data))
    bad_out = os.path.join(tmp, "bad_out")
    r = fpc("gen-data", "--rlds", bad, "--out", bad_out)
    check("corrupt exit", r.returncode == 1 and SHARD in r.stderr and "CRC mismatch" in r.stderr
          and "at byte" in r.stderr, r.stderr)
    check("corrupt leaves no jsonl", not os.path.exists(os.path.join(bad_out, "fpc_failure.jsonl")))
    r = fpc("gen-data", "--rlds", bad, "--out", bad_out, "--skip-corrupt", "--quiet")
    stats = json.loads(read(os.path.join(bad_out, "stats.json"), "r")) if r.returncode == 0 else {}
    check("skip-corrupt", r.returncode == 0 and stats.get("episodes_skipped") == 1, r.stderr)

    # --threads: the same bytes for any count, whole files per thread (5 files, 2 threads) and
    # records of a file across threads (5 files, 3 threads), clean and with a corrupt shard.
    many = os.path.join(tmp, "many")
    os.makedirs(many)
    shutil.copy(os.path.join(BRIDGE, "features.json"), many)
    info = json.loads(read(os.path.join(BRIDGE, "dataset_info.json"), "r"))
    shard_bytes = read(os.path.join(BRIDGE, SHARD))
    info["splits"] = [dict(info["splits"][0], shardLengths=["25"] * 5, numBytes=str(5 * len(shard_bytes)))]
    open(os.path.join(many, "dataset_info.json"), "w").write(json.dumps(info))
    for i in range(5):
        open(os.path.join(many, f"bridge_dataset-train.tfrecord-{i:05d}-of-00005"), "wb").write(
            bytes(data) if i == 3 else shard_bytes)

    def tree(d):
        return {os.path.relpath(os.path.join(root, f), d): read(os.path.join(root, f))
                for root, _, files in os.walk(d) for f in files}

    for extra in ([], ["--skip-corrupt"]):
        outs = {}
        for t in (1, 2, 3):
            outs[t] = os.path.join(tmp, f"threads{t}{len(extra)}")
            r = fpc("gen-data", "--rlds", many, "--out", outs[t], "--threads", str(t), "--quiet", *extra)
            if extra:
                check(f"--threads {t} --skip-corrupt", r.returncode == 0, r.stderr)
            else:
                check(f"--threads {t} stops at the corrupt shard", r.returncode == 1 and
                      "tfrecord-00003-of-00005" in r.stderr and "CRC mismatch" in r.stderr and
                      not os.path.exists(os.path.join(outs[t], "fpc_failure.jsonl")), r.stderr)
        if extra:
            ref = tree(outs[1])
            check("--threads: identical outputs", len(ref) > 300 and ref == tree(outs[2]) == tree(outs[3]),
                  [sorted(set(ref) ^ set(tree(outs[2])))[:3]])
            stats = json.loads(ref["stats.json"])
            check("--threads: the corrupt episode skipped", stats["episodes_skipped"] == 1 and
                  stats["episodes_read"] == 124 and stats["skipped"][0]["episode"] == 75 + stats["skipped"][0]["record"], stats["skipped"])

    # JPEGs damaged inside a record whose CRCs are recomputed: copied through unless --check-images.
    import crc32c

    def masked(data):
        c = crc32c.crc32c(data)
        return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF

    raw = bytearray(read(os.path.join(BRIDGE, SHARD)))
    off = 0
    for _ in range(2):  # record 2: episode 2, the first with a keyframe
        off += 16 + int.from_bytes(raw[off:off + 8], "little")
    length = int.from_bytes(raw[off:off + 8], "little")
    record = raw[off + 12:off + 12 + length]
    pos, damaged = 0, 0
    while True:
        start = record.find(b"\xff\xd8\xff", pos)
        if start < 0:
            break
        end = record.find(b"\xff\xd9", start)
        mid = (start + end) // 2
        record[mid:mid + 16] = b"\x00" * 16  # inside the entropy-coded data: libjpeg warns, decodes on
        damaged += 1
        pos = end
    raw[off + 12:off + 12 + length] = record
    raw[off + 12 + length:off + 16 + length] = masked(bytes(record)).to_bytes(4, "little")
    bad_jpeg = os.path.join(tmp, "bad_jpeg")
    os.makedirs(bad_jpeg)
    for f in ("dataset_info.json", "features.json"):
        shutil.copy(os.path.join(BRIDGE, f), bad_jpeg)
    open(os.path.join(bad_jpeg, SHARD), "wb").write(bytes(raw))
    r = fpc("gen-data", "--rlds", bad_jpeg, "--out", os.path.join(tmp, "bj0"), "--quiet")
    check("damaged JPEGs behind valid CRCs are copied without --check-images", damaged > 5 and r.returncode == 0,
          r.stderr)
    r = fpc("gen-data", "--rlds", bad_jpeg, "--out", os.path.join(tmp, "bj1"), "--check-images")
    check("--check-images refuses them", r.returncode == 1 and "record 2 step" in r.stderr and
          "corrupt or truncated JPEG data" in r.stderr, r.stderr)
    r = fpc("gen-data", "--rlds", bad_jpeg, "--out", os.path.join(tmp, "bj2"), "--check-images", "--skip-corrupt",
            "--quiet")
    st = json.loads(read(os.path.join(tmp, "bj2", "stats.json"), "r")) if r.returncode == 0 else {}
    check("--check-images --skip-corrupt skips the episode", st.get("episodes_skipped") == 1 and
          st["skipped"][0]["record"] == 2, r.stderr)

    # Metadata is not trusted: a features.json without its fields, nesting far deeper than tfds
    # writes, and a spec with an action part of size 0 are errors naming the file.
    meta = os.path.join(tmp, "meta")
    shutil.copytree(BRIDGE, meta)
    deep = {"pythonClassName": "x"}
    for _ in range(200):  # 400 JSON levels (Python's encoder stops near 1000)
        deep = {"featuresDict": {"features": {"a": deep}}}
    for content, why in ((b'{"featuresDict":{}}', "key 'features' not found"),
                         (json.dumps(deep).encode(), "nested deeper than 256 levels")):
        open(os.path.join(meta, "features.json"), "wb").write(content)
        r = fpc("inspect", meta)
        check(f"features.json: {why}", r.returncode == 1 and "features.json" in r.stderr and why in r.stderr, r.stderr)
    shutil.copy(os.path.join(BRIDGE, "features.json"), meta)
    spec0 = os.path.join(tmp, "spec0.json")
    open(spec0, "w").write(json.dumps({"name": "x", "action": [{"key": "steps/action", "size": 0},
                                                               {"key": "steps/action", "size": 7}]}))
    r = fpc("gen-data", "--rlds", meta, "--spec", spec0, "--out", os.path.join(tmp, "meta_out"))
    check("spec with an action part of size 0", r.returncode == 1 and "has size 0" in r.stderr, r.stderr)

    # A FIFO as dataset_info.json: a clear error, never a wait for a writer.
    fifo = os.path.join(tmp, "fifo")
    os.makedirs(fifo)
    shutil.copy(os.path.join(BRIDGE, "features.json"), fifo)
    os.mkfifo(os.path.join(fifo, "dataset_info.json"))
    try:
        r = subprocess.run([FPC, "gen-data", "--rlds", fifo, "--out", os.path.join(tmp, "fifo_out")],
                           capture_output=True, text=True, timeout=20)
        check("FIFO dataset_info.json", r.returncode == 1 and "not a regular file" in r.stderr, r.stderr)
    except subprocess.TimeoutExpired:
        check("FIFO dataset_info.json", False, "blocked")

    # --skip-corrupt on an input that is all corrupt: an error, not an empty dataset.
    junk = os.path.join(tmp, "junk")
    os.makedirs(junk)
    for f in ("dataset_info.json", "features.json"):
        shutil.copy(os.path.join(BRIDGE, f), junk)
    open(os.path.join(junk, SHARD), "wb").write(b"\x07" * 4096)
    r = fpc("gen-data", "--rlds", junk, "--out", os.path.join(tmp, "junk_out"), "--skip-corrupt")
    check("all corrupt with --skip-corrupt", r.returncode == 1 and "all 25 episodes were skipped" in r.stderr and
          not os.path.exists(os.path.join(tmp, "junk_out", "fpc_failure.jsonl")), r.stderr)

    # A shard cut at a record boundary: train policy applies gen-data's rule (the file must hold
    # the records dataset_info.json lists).
    cut = os.path.join(tmp, "cut")
    os.makedirs(cut)
    for f in ("dataset_info.json", "features.json"):
        shutil.copy(os.path.join(BRIDGE, f), cut)
    raw, off = read(os.path.join(BRIDGE, SHARD)), 0
    for _ in range(12):
        off += 16 + int.from_bytes(raw[off:off + 8], "little")
    open(os.path.join(cut, SHARD), "wb").write(raw[:off])
    r = fpc("gen-data", "--rlds", cut, "--out", os.path.join(tmp, "cut_out"))
    check("cut shard: gen-data", r.returncode == 1 and "holds 12 records, dataset_info.json says 25" in r.stderr,
          r.stderr)
    r = fpc("train", "policy", "--data", cut, "--out", os.path.join(tmp, "cut_model"), "--steps", "1", "--no-state",
            "--spec", "bridge", "--cameras", "image_0")
    check("cut shard: train policy", r.returncode == 1 and "holds 12 records, dataset_info.json says 25" in r.stderr,
          r.stderr)

    r = fpc("gen-data", "--rlds", BRIDGE, "--out", os.path.join(tmp, "x"), "--delta", "sideways")
    check("bad delta", r.returncode != 0 and "sideways" in r.stderr, r.stderr)

    # HDF5 in LIBERO layout, written with h5py.
    h5 = os.path.join(tmp, "KITCHEN_SCENE1_put_the_black_bowl_on_the_plate_demo.hdf5")
    with h5py.File(h5, "w") as f:
        data = f.create_group("data")
        data.attrs["problem_info"] = json.dumps({"language_instruction": "put the black bowl on the plate"})
        for d in range(2):
            g = data.create_group(f"demo_{d}")
            T = 20
            actions = np.zeros((T, 7))
            actions[:, 0] = 0.6  # LIBERO's OSC units: 0.6 x 0.05 m = 0.03 m a step
            actions[:, 6] = np.where(np.arange(T) < 10, -1.0, 1.0)
            g["actions"] = actions
            g["obs/agentview_rgb"] = np.full((T, 16, 16, 3), 90, np.uint8)
            g["obs/ee_states"] = np.zeros((T, 6))
    out_h5 = os.path.join(tmp, "h5")
    r = fpc("gen-data", "--hdf5", h5, "--spec", "libero", "--delta", "cumulative", "--out", out_h5, "--quiet")
    check("hdf5 run", r.returncode == 0, r.stderr)
    if r.returncode == 0:
        recs = [json.loads(x) for x in read(os.path.join(out_h5, "fpc_failure.jsonl"), "r").splitlines()]
        check("hdf5 records", len(recs) == 8 and {x["meta"]["keyframe"] for x in recs} == {10}, recs[:1])
        # cumulative: from t = 7 the arm moves 3 x 0.03 = 0.09 m forward before the keyframe.
        by_step = {x["meta"]["step"]: x["messages"][1]["content"] for x in recs if x["meta"]["episode"] == 1}
        check("hdf5 answers", by_step == {7: "No. Move forward. Small.", 8: "No. Move forward. Small.",
                                          9: "No. Move forward. Small.", 10: "Yes."}, by_step)
        check("hdf5 jpeg", read(os.path.join(out_h5, recs[0]["images"][0]))[:3] == b"\xff\xd8\xff")
    r = fpc("inspect", h5)
    check("inspect hdf5", r.returncode == 0 and "demos: 2" in r.stdout and "2 keyframes" in r.stdout, r.stdout + r.stderr)

    # HDF5 that lies: NaN actions, 0 x 0 and 70000-wide images, sparse datasets declaring 10^7
    # steps or 200 GB of pixels. Errors name the file and group; --skip-corrupt skips them.
    bad_h5 = os.path.join(tmp, "bad.hdf5")
    with h5py.File(bad_h5, "w") as f:
        data = f.create_group("data")
        data.attrs["problem_info"] = json.dumps({"language_instruction": "put the black bowl on the plate"})

        def demo(d, T=20, actions=None, image_shape=(16, 16)):
            g = data.create_group(f"demo_{d}")
            if actions is None:
                actions = np.zeros((T, 7))
                actions[:, 6] = np.where(np.arange(T) < 10, -1.0, 1.0)
            g["actions"] = actions
            g["obs/agentview_rgb"] = np.full((T,) + image_shape + (3,), 90, np.uint8)
            g["obs/ee_states"] = np.zeros((T, 6))
            return g

        demo(0)
        nan = np.zeros((20, 7))
        nan[5, 2] = np.nan
        demo(1, actions=nan)
        demo(2, image_shape=(0, 0))
        demo(3, T=2, image_shape=(1, 70000))
        g = data.create_group("demo_4")
        g.create_dataset("actions", shape=(10 ** 7, 7), dtype="f8", chunks=(1024, 7))
        g = demo(5, T=1000)
        del g["obs/agentview_rgb"]
        g.create_dataset("obs/agentview_rgb", shape=(1000, 8192, 8192, 3), dtype="u1", chunks=(1, 64, 64, 3))
    check("the lying HDF5 file is small (sparse)", os.path.getsize(bad_h5) < 5 << 20, os.path.getsize(bad_h5))
    out_bad = os.path.join(tmp, "bad_h5")
    r = fpc("gen-data", "--hdf5", bad_h5, "--spec", "libero", "--out", out_bad)
    check("HDF5 NaN action: an error naming file, group, row and column", r.returncode == 1 and
          "bad.hdf5' group data/demo_1: dataset 'actions' row 5 column 2 is nan" in r.stderr, r.stderr)
    r = fpc("gen-data", "--hdf5", bad_h5, "--spec", "libero", "--out", out_bad, "--skip-corrupt", "--quiet")
    st = json.loads(read(os.path.join(out_bad, "stats.json"), "r")) if r.returncode == 0 else {}
    reasons = " | ".join(x["reason"] for x in st.get("skipped", []))
    check("HDF5 --skip-corrupt: 5 demos skipped, each with its file and group, 1 read",
          r.returncode == 0 and st["episodes_skipped"] == 5 and st["episodes_read"] == 1 and
          all(f"group data/demo_{d}" in reasons for d in range(1, 6)), r.stderr + reasons)
    for what in ("0 x 0 images", "70000 x 1 images", "10000000 x 7", "MB of pixels"):
        check(f"HDF5: {what} refused before reading", what in reasons, reasons)

    # shardLengths that disagree with the shard (25 records), with --skip-corrupt too.
    lying = os.path.join(tmp, "lying")
    os.makedirs(lying)
    shutil.copy(os.path.join(BRIDGE, "features.json"), lying)
    info = json.loads(read(os.path.join(BRIDGE, "dataset_info.json"), "r"))
    for lengths, shard, why in ((["1000000000000"], raw, "bytes hold at most"),
                                (["24"], raw, "holds more than the 24 records"),
                                (["-3"], raw, "shardLengths[0]: \"-3\" is not an integer"),
                                (["12abc"], raw, "shardLengths[0]: \"12abc\" is not an integer")):
        info["splits"][0]["shardLengths"] = lengths
        open(os.path.join(lying, "dataset_info.json"), "w").write(json.dumps(info))
        open(os.path.join(lying, SHARD), "wb").write(shard)
        r = subprocess.run([FPC, "gen-data", "--rlds", lying, "--out", os.path.join(tmp, "lying_out"), "--skip-corrupt"],
                           capture_output=True, text=True, timeout=60)
        check(f"shardLengths {lengths} with --skip-corrupt: an error ({why})", r.returncode == 1 and why in r.stderr and
              "dataset_info.json" in r.stderr and not os.path.exists(os.path.join(tmp, "lying_out", "stats.json")), r.stderr)
    info["splits"][0]["shardLengths"] = ["25"]
    open(os.path.join(lying, "dataset_info.json"), "w").write(json.dumps(info))
    open(os.path.join(lying, SHARD), "wb").write(raw[:off])  # cut after 12 records
    r = fpc("gen-data", "--rlds", lying, "--out", os.path.join(tmp, "lying_out"), "--skip-corrupt", "--quiet")
    st = json.loads(read(os.path.join(tmp, "lying_out", "stats.json"), "r")) if r.returncode == 0 else {}
    check("a shard short of 13 records with --skip-corrupt: read 12 + skipped 13 = 25, one entry",
          r.returncode == 0 and st["episodes_read"] == 12 and st["episodes_skipped"] == 13 and
          len(st["skipped"]) == 1 and st["skipped"][0]["records"] == 13, st.get("skipped", r.stderr))
finally:
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("gen-data CLI test: all checks passed")
