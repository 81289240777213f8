#!/usr/bin/env bash
# libFuzzer targets (clang, -fsanitize=fuzzer,address,undefined) for the parsers that read
# untrusted bytes: the supervisor's answers (fuzz/answer_parse.cc), openpi's msgpack-numpy frames
# (fuzz/msgpack_numpy.cc), tf.Example records (fuzz/tf_example.cc), TFRecord files
# (fuzz/tfrecord.cc), chat-completion requests and responses (fuzz/chat_wire.cc), dataset
# specs, dataset_info.json and features.json (fuzz/dataset_meta.cc), the prompt parser
# (fuzz/prompt_parse.cc), REST policy answers (fuzz/rest_answer.cc) and the rows of an eval
# shard that `fpc eval merge` reads (fuzz/eval_rows.cc) and a LeRobot dataset's meta/: info.json,
# tasks.jsonl and episodes.jsonl with its path templates (fuzz/lerobot_meta.cc). Seed corpora come from real inputs: the
# Bridge shard's records, the prompt's example answers, an openpi frame, the paper's prompt, the
# LeRobot fixtures' meta/ (tests/fixtures/lerobot, written by the lerobot library).
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET=30] [BUILD_DIR=build] [TARGET...]  (the main build
# provides the generated tf.Example code); FUZZ_RUNS=N runs each target N inputs instead of for a
# time; a crash leaves its input in build-fuzz/ and exits non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
build=${2:-build}
shift $(( $# < 2 ? $# : 2 ))
out=build-fuzz
mkdir -p "$out"
cxx=${CXX_FUZZ:-clang++}
flags=(-std=c++20 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -Isrc)
proto="$build/src/data/proto"
[ -f "$proto/example.pb.cc" ] || { echo "fuzz.sh: build the project first ($proto/example.pb.cc missing)" >&2; exit 1; }
"$cxx" "${flags[@]}" fuzz/answer_parse.cc src/supervisor/answer_parse.cc src/supervisor/answer_render.cc \
  src/supervisor/language.cc -o "$out/answer_parse"
# C++17: clang's C++20 mode rejects Value's map of pairs of the still incomplete Value (GCC takes it).
"$cxx" "${flags[@]}" -std=c++17 fuzz/msgpack_numpy.cc src/policy/msgpack_numpy.cc -o "$out/msgpack_numpy"
"$cxx" "${flags[@]}" -I"$build/src" -I"$proto/.." fuzz/tf_example.cc src/data/example.cc "$proto/example.pb.cc" \
  -lprotobuf -o "$out/tf_example"
"$cxx" "${flags[@]}" fuzz/tfrecord.cc src/data/tfrecord.cc src/data/crc32c.cc src/core/atomic_file.cc -o "$out/tfrecord"
"$cxx" "${flags[@]}" fuzz/chat_wire.cc src/runtime/chat_wire.cc src/core/json_limits.cc -o "$out/chat_wire"
"$cxx" "${flags[@]}" fuzz/prompt_parse.cc src/supervisor/prompt.cc src/supervisor/answer_render.cc \
  src/supervisor/answer_parse.cc src/supervisor/language.cc -o "$out/prompt_parse"
"$cxx" "${flags[@]}" -std=c++17 fuzz/rest_answer.cc src/policy/rest_answer.cc src/policy/msgpack_numpy.cc \
  src/core/json_limits.cc src/data/base64.cc -lcrypto -o "$out/rest_answer"
"$cxx" "${flags[@]}" fuzz/eval_rows.cc src/runtime/eval_rows.cc src/core/json_limits.cc -o "$out/eval_rows"
"$cxx" "${flags[@]}" -I"$build/src" -I"$proto/.." fuzz/dataset_meta.cc src/data/dataset_spec.cc src/data/rlds.cc \
  src/data/example.cc "$proto/example.pb.cc" src/supervisor/language.cc src/core/atomic_file.cc \
  src/core/json_limits.cc src/core/paths.cc -lprotobuf -o "$out/dataset_meta"
"$cxx" "${flags[@]}" -I"$build/src" -I"$proto/.." fuzz/lerobot_meta.cc src/data/lerobot_meta.cc \
  src/data/lerobot_query.cc src/core/json_limits.cc src/core/paths.cc src/core/atomic_file.cc src/core/module.cc \
  -ldl -o "$out/lerobot_meta"

# Seed corpora from real inputs.
all=(answer_parse msgpack_numpy tf_example tfrecord chat_wire dataset_meta prompt_parse rest_answer eval_rows
  lerobot_meta)
targets=("${@:-${all[@]}}")
for t in "${all[@]}"; do mkdir -p "$out/corpus_$t"; done
/usr/bin/python3 - "$out" <<'PY'
import os, sys
out = sys.argv[1]
answers = ["Yes.", "No.", "No. Move left. Small. Move up. Large.", "No. Rotate counterclockwise. Small.",
           "no - move forward, large\n move down small", "Yes. Move up. Small."]
for i, a in enumerate(answers):
    open(os.path.join(out, "corpus_answer_parse", f"seed{i}"), "w").write(a)
raw = open("data/rlds/bridge_dataset/1.0.0/bridge_dataset-train.tfrecord-00000-of-00001", "rb").read()
off = 0
for i in range(3):
    n = int.from_bytes(raw[off:off + 8], "little")
    open(os.path.join(out, "corpus_tf_example", f"record{i}"), "wb").write(raw[off + 12:off + 12 + n][:20000])
    off += 16 + n
# Small TFRecord files: two framed records (the real shard's records are 140 kB each).
import struct
try:
    import crc32c
    def masked(b):
        c = crc32c.crc32c(b)
        return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF
    def frame(b):
        h = struct.pack("<Q", len(b))
        return h + struct.pack("<I", masked(h)) + b + struct.pack("<I", masked(b))
    open(os.path.join(out, "corpus_tfrecord", "two"), "wb").write(frame(b"hello") + frame(raw[12:12 + 300]))
except ImportError:
    open(os.path.join(out, "corpus_tfrecord", "head"), "wb").write(raw[:4096])
try:
    import msgpack
    frame = {"actions": {b"__ndarray__": True, b"data": bytes(16 * 7 * 8), b"dtype": "<f8", b"shape": [16, 7]},
             "server_timing": {"infer_ms": 1.5}}
    open(os.path.join(out, "corpus_msgpack_numpy", "frame"), "wb").write(msgpack.packb(frame))
    # Shapes whose product wraps modulo 2^64 (one crashed fpc serve), and a '<U1' array.
    wrap = {"image": {b"__ndarray__": True, b"data": bytes(1382), b"dtype": "|u1",
                      b"shape": [6740668386130740806, 3003, 3]},
            "prompt": "pick up the red block", "fpc/workspace": [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]}
    open(os.path.join(out, "corpus_msgpack_numpy", "wrap"), "wb").write(msgpack.packb(wrap))
    text = {"actions": {b"__ndarray__": True, b"data": bytes(4 * 14), b"dtype": "<U1", b"shape": [2, 7]}}
    open(os.path.join(out, "corpus_msgpack_numpy", "unicode"), "wb").write(msgpack.packb(text))
except ImportError:
    open(os.path.join(out, "corpus_msgpack_numpy", "frame"), "wb").write(b"\x81\xa1a\x01")
import base64, glob, json
for i, name in enumerate(["dataset_info.json", "features.json"]):
    open(os.path.join(out, "corpus_dataset_meta", f"bridge_{i}"), "wb").write(
        open(os.path.join("data/rlds/bridge_dataset/1.0.0", name), "rb").read())
specs = [{"name": "libero", "action": [{"key": "steps/action", "size": 7}], "gripper": "minus_one_open",
          "state": {"key": "steps/observation/state", "size": 8, "offset": 0, "pose": "axis_angle"},
          "camera": "image", "instruction": "steps/language_instruction",
          "hdf5": {"actions": "actions", "state": "obs/ee_states", "pose": "axis_angle", "camera": "agentview_rgb"}},
         {"name": "fractal", "action": [{"key": "a/w", "size": 3}, {"key": "a/r", "size": 3}, {"key": "a/g", "size": 1}],
          "gripper": "relative", "directions": {"+x": "forward", "-x": "backward"}}]
for i, spec in enumerate(specs):
    open(os.path.join(out, "corpus_dataset_meta", f"spec{i}"), "w").write(json.dumps(spec))
jpeg = base64.b64encode(bytes.fromhex("ffd8ffe000104a46494600010100000100010000ffd9")).decode()
requests = [{"model": "fpc-supervisor", "temperature": 0, "max_tokens": 64, "n": 1, "stream": True,
             "stream_options": {"include_usage": True},
             "messages": [{"role": "system", "content": "You are a supervisor."},
                          {"role": "user", "content": [{"type": "image_url", "image_url": {"url": "data:image/jpeg;base64," + jpeg}},
                                                       {"type": "text", "text": "Should the gripper close now?"}]}]},
            {"model": "other", "messages": [{"role": "user", "content": "text only"}]}]
responses = [{"id": "chatcmpl-1", "object": "chat.completion", "created": 0, "model": "m",
              "choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": "Yes."}}]},
             {"choices": [{"message": {"content": None, "reasoning_content": "No. Move left. Small."}}]}]
for i, r in enumerate(requests + responses):
    open(os.path.join(out, "corpus_chat_wire", f"seed{i}"), "w").write(json.dumps(r))
prompts = ["My task is to pick rxbar chocolate from bottom drawer and place on counter. Should the robot arm close "
           "its gripper in the next step? If not, please specify the direction and magnitude.",
           "My task is to " + "x" * 20000 + ". Should the robot arm open its gripper?",
           "My task is to . Should the robot arm grab its gripper" * 50, "pick up the red block"]
for i, p in enumerate(prompts):
    open(os.path.join(out, "corpus_prompt_parse", f"seed{i}"), "w").write(p)
answers = ["[0.002, -0.001, 0.0005, 0.01, 0.0, -0.02, 1.0]", "[[0.001, 0, -0.001, 0, 0, 0, 1.0]]",
           json.dumps({"__numpy__": base64.b64encode(bytes(56)).decode(), "dtype": "<f8", "shape": [7]}),
           json.dumps({"__numpy__": "AAAA", "dtype": "<f8", "shape": [6740668386130740806, 7]}),
           "[" * 100 + "]" * 100, "\"error\"", "[NaN, null, true]"]
for i, a in enumerate(answers):
    open(os.path.join(out, "corpus_rest_answer", f"seed{i}"), "w").write(a)
rows = [{"job": 0, "config": "fpc", "task": "drawer", "trial": 0, "seed": 200000, "success": True},
        {"job": 1, "config": "../../../esc/", "task": "drawer", "trial": 1},
        {"job": 2, "config": "fpc+oracle", "task": "stack", "trial": 23, "calls": [{"step": 3}]}]
for i, r in enumerate(rows):
    open(os.path.join(out, "corpus_eval_rows", f"seed{i}"), "w").write(json.dumps(r))
# LeRobot meta/: each file alone (tried as info.json, tasks.jsonl and episodes.jsonl) and the v2.1
# fixture's three joined at NUL bytes, as the target splits them.
fixtures = "tests/fixtures/lerobot"
v21 = [open(os.path.join(fixtures, "bridge_v21_video", "meta", n), "rb").read()
       for n in ("info.json", "tasks.jsonl", "episodes.jsonl")]
for i, b in enumerate(v21 + [open(os.path.join(fixtures, "bridge_v30_video", "meta", "info.json"), "rb").read()]):
    open(os.path.join(out, "corpus_lerobot_meta", f"file{i}"), "wb").write(b)
open(os.path.join(out, "corpus_lerobot_meta", "v21_all"), "wb").write(b"\0".join(v21))
PY
status=0
for t in "${targets[@]}"; do
  log="$out/$t.log"
  budget=(-max_total_time="$seconds")
  [ -z "${FUZZ_RUNS:-}" ] || budget=(-runs="$FUZZ_RUNS")
  if "$out/$t" "${budget[@]}" -rss_limit_mb=2048 -artifact_prefix="$out/$t-" "$out/corpus_$t" > "$log" 2>&1; then
    echo "$t: $(grep -o 'Done [0-9]* runs in [0-9]* second' "$log" | tail -1)s, no crash"
  else
    status=1
    echo "$t: CRASH (see $log)"
    tail -30 "$log"
  fi
done
rm -f /dev/shm/fpc_fuzz_tfrecord.*
exit $status
