#!/usr/bin/python3
"""The straightforward Python pipeline a user would write for `fpc gen-data --rlds DIR` (Bridge
spec, action delta, ShareGPT output): read the TFRecord shards, verify both CRCs
(python3-crc32c), parse tf.train.Example (python3-protobuf, C++ backend), find keyframes, label
the retained frames, write the JPEGs and the JSONL. It is the baseline of bench/gen_data.sh and,
since it writes the same records, an independent cross-check of fpc's output (tests).

Usage: python_gen_data.py RLDS_DIR OUT [--split train] [--shard I/N]"""
import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile

import crc32c

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO = os.path.join(HERE, "..", "src", "data", "proto", "example.proto")

SMALL, LARGE, DELTA_G, WINDOW = 0.01, 0.1, 0.5, 3
WORDS = [("forward", "backward"), ("left", "right"), ("up", "down"), ("counterclockwise", "clockwise")]


def masked(data):
    c = crc32c.crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def read_records(path):
    data = open(path, "rb").read()
    pos, index = 0, 0
    while pos < len(data):
        (length,) = struct.unpack_from("<Q", data, pos)
        if masked(data[pos:pos + 8]) != struct.unpack_from("<I", data, pos + 8)[0]:
            raise ValueError(f"{path} record {index} at byte {pos}: length CRC mismatch")
        body = data[pos + 12:pos + 12 + length]
        if masked(body) != struct.unpack_from("<I", data, pos + 12 + length)[0]:
            raise ValueError(f"{path} record {index} at byte {pos}: data CRC mismatch")
        yield body
        pos += 16 + length
        index += 1


def answer(delta):
    clauses = []
    for axis, d in enumerate(delta):
        if abs(d) <= SMALL:
            continue
        verb = "Rotate" if axis == 3 else "Move"
        word = WORDS[axis][0 if d > 0 else 1]
        clauses.append(f"{verb} {word}. {'Small' if abs(d) <= LARGE else 'Large'}.")
    return "No. " + " ".join(clauses) if clauses else "Yes."


def prompt(instruction, event):
    task = instruction.strip().rstrip(".").strip()
    task = task[0].lower() + task[1:]
    return (f"My task is to {task}. Should the robot arm {event} its gripper in the next step? If not, please "
            "specify the direction and magnitude of the gripper's movement and rotation. The direction must be "
            "chosen from the following options: move forward, move backward, move up, move down, move left, move "
            "right, rotate clockwise, and rotate counterclockwise. At most one option can be selected from each "
            "pair: move forward or move backward, move up or move down, move left or move right, and rotate "
            "clockwise or rotate counterclockwise. All directions are defined relative to the robot's base frame, "
            "not from the camera's perspective. The magnitude should be either large or small. Your response "
            "should start with 'Yes' or 'No'. If the answer is 'No', then include the direction and magnitude of "
            "both movement and rotation. Here are some example responses: Example 1: Yes. Example 2: No. Move "
            "left. Small. Move up. Large. Example 3: No. Move down. Large. Rotate clockwise. Small.")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rlds")
    ap.add_argument("out")
    ap.add_argument("--split", default="train")
    ap.add_argument("--shard", default="0/1")
    args = ap.parse_args()
    shard_i, shard_n = map(int, args.shard.split("/"))
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["protoc", f"--proto_path={os.path.dirname(PROTO)}", f"--python_out={tmp}", PROTO], check=True)
        sys.path.insert(0, tmp)
        import example_pb2

    info = json.load(open(os.path.join(args.rlds, "dataset_info.json")))
    name = info["name"]
    split = next(s for s in info["splits"] if s["name"] == args.split)
    n_shards = len(split["shardLengths"])
    files = [f"{name}-{args.split}.{info.get('fileFormat', 'tfrecord')}-{i:05d}-of-{n_shards:05d}"
             for i in range(n_shards)]
    image_dir = os.path.join(args.out, "images", name, args.split)
    os.makedirs(image_dir, exist_ok=True)
    lines = []
    episode = 0
    for fname in files:
        for body in read_records(os.path.join(args.rlds, fname)):
            index, episode = episode, episode + 1
            if index % shard_n != shard_i:
                continue
            ex = example_pb2.Example()
            ex.ParseFromString(body)
            feat = ex.features.feature
            a = list(feat["steps/action"].float_list.value)
            steps = len(a) // 7
            actions = [[float(v) for v in a[t * 7:(t + 1) * 7]] for t in range(steps)]
            g = [1.0 - act[6] for act in actions]  # Bridge: action[6] 1 = open
            instruction = feat["steps/language_instruction"].bytes_list.value[0].decode()
            images = feat["steps/observation/image_0"].bytes_list.value
            changes = [t for t in range(1, steps) if abs(g[t] - g[t - 1]) > DELTA_G]
            if not instruction.strip() or not changes:
                continue
            retained = sorted({t for c in changes for t in range(max(0, c - WINDOW), c + 1)})
            for t in retained:
                c = min(c for c in changes if c >= t)
                event = "close" if g[c] > g[c - 1] else "open"
                delta = [actions[c][i] - actions[t][i] for i in (0, 1, 2, 5)]
                rel = f"images/{name}/{args.split}/ep{index:06d}_t{t:04d}_image_0.jpg"
                tmp_path = os.path.join(args.out, rel) + ".tmp"
                with open(tmp_path, "wb") as f:
                    f.write(images[t])
                os.replace(tmp_path, os.path.join(args.out, rel))
                rec = {"messages": [{"role": "user", "content": "<image>" + prompt(instruction, event)},
                                    {"role": "assistant", "content": answer(delta)}],
                       "images": [rel],
                       "meta": {"dataset": name, "split": args.split, "file": fname, "episode": index, "step": t,
                                "keyframe": c, "event": event, "delta": delta}}
                lines.append(json.dumps(rec, separators=(",", ":")))
    tmp_path = os.path.join(args.out, "fpc_failure.jsonl.tmp")
    with open(tmp_path, "w") as f:
        f.write("".join(line + "\n" for line in lines))
    os.replace(tmp_path, os.path.join(args.out, "fpc_failure.jsonl"))
    print(f"python pipeline: {len(lines)} records", file=sys.stderr)


if __name__ == "__main__":
    main()
