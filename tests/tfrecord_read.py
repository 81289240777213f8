#!/usr/bin/python3
"""An independent TFRecord + tf.train.Example reader (python3-crc32c, python3-protobuf), used to
check files fpc writes. Usage: tfrecord_read.py FILE EXAMPLE_PROTO. Prints JSON:
{"records": [{"length": n, "features": {...}} ...]} (features only for records that parse)."""
import json
import os
import struct
import subprocess
import sys
import tempfile

import crc32c


def masked(data):
    c = crc32c.crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def text_or_size(value):
    """UTF-8 text as itself, other bytes (images) as "<N bytes>"."""
    try:
        return value.decode("utf-8")
    except UnicodeDecodeError:
        return f"<{len(value)} bytes>"


def records(path):
    data = open(path, "rb").read()
    pos = 0
    while pos < len(data):
        (length,) = struct.unpack_from("<Q", data, pos)
        (length_crc,) = struct.unpack_from("<I", data, pos + 8)
        assert masked(data[pos:pos + 8]) == length_crc, f"length CRC at {pos}"
        body = data[pos + 12:pos + 12 + length]
        (data_crc,) = struct.unpack_from("<I", data, pos + 12 + length)
        assert masked(body) == data_crc, f"data CRC at {pos}"
        yield body
        pos += 12 + length + 4


def main():
    path, proto = sys.argv[1], sys.argv[2]
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["protoc", f"--proto_path={os.path.dirname(proto)}", f"--python_out={tmp}", proto], check=True)
        sys.path.insert(0, tmp)
        import example_pb2
        out = []
        for body in records(path):
            rec = {"length": len(body)}
            ex = example_pb2.Example()
            try:
                ex.ParseFromString(body)
                feats = {}
                for key, f in ex.features.feature.items():
                    kind = f.WhichOneof("kind")
                    vals = list(getattr(f, kind).value)
                    feats[key] = [text_or_size(v) if isinstance(v, bytes) else v for v in vals]
                if feats:
                    rec["features"] = feats
            except Exception:
                pass
            out.append(rec)
    print(json.dumps({"records": out}))


if __name__ == "__main__":
    main()
