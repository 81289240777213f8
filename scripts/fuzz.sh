#!/usr/bin/env bash
# libFuzzer targets (clang, -fsanitize=fuzzer,address,undefined) for the parsers that read
# untrusted bytes: the supervisor's answers (fuzz/answer_parse.cc), openpi's msgpack-numpy frames
# (fuzz/msgpack_numpy.cc), tf.Example records (fuzz/tf_example.cc), TFRecord files
# (fuzz/tfrecord.cc), chat-completion requests and responses (fuzz/chat_wire.cc), and dataset
# specs, dataset_info.json and features.json (fuzz/dataset_meta.cc). Seed corpora come from
# real inputs: the Bridge shard's records, the prompt's example answers, an openpi frame.
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET=30] [BUILD_DIR=build]   (the main build provides the
# generated tf.Example code); a crash leaves its input in build-fuzz/ and exits non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
build=${2:-build}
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
"$cxx" "${flags[@]}" fuzz/chat_wire.cc src/runtime/chat_wire.cc -o "$out/chat_wire"
"$cxx" "${flags[@]}" -I"$build/src" -I"$proto/.." fuzz/dataset_meta.cc src/data/dataset_spec.cc src/data/rlds.cc \
  src/data/example.cc "$proto/example.pb.cc" src/supervisor/language.cc src/core/atomic_file.cc -lprotobuf \
  -o "$out/dataset_meta"

# Seed corpora from real inputs.
targets=(answer_parse msgpack_numpy tf_example tfrecord chat_wire dataset_meta)
for t in "${targets[@]}"; do mkdir -p "$out/corpus_$t"; done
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
PY
status=0
for t in "${targets[@]}"; do
  log="$out/$t.log"
  if "$out/$t" -max_total_time="$seconds" -rss_limit_mb=2048 -artifact_prefix="$out/$t-" "$out/corpus_$t" \
      > "$log" 2>&1; then
    echo "$t: $(grep -o 'Done [0-9]* runs in [0-9]* second' "$log" | tail -1)s, no crash"
  else
    status=1
    echo "$t: CRASH (see $log)"
    tail -30 "$log"
  fi
done
rm -f /dev/shm/fpc_fuzz_tfrecord.*
exit $status
