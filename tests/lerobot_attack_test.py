#!/usr/bin/env python3
"""fpc's LeRobot reader and writer under bad input (issue 48, reliability round 3): datasets crafted
from the committed fixtures (tests/fixtures/lerobot, written by the lerobot library) with pyarrow, as
an attacker who hands a user a dataset would craft them. Every attack gets exit code 1 and an error
naming the file and field, writes nothing outside the output, leaves no partial output that looks
complete and deletes no user file:

1. info.json, an episodes.jsonl line or a tasks.jsonl line nested 1,000,000 deep (was a SIGSEGV).
2. Video feature names that climb out (`x/../../F`, absolute): refused before anything is written,
   as is `inspect --frames-out` inside the dataset.
3. data_path / video_path templates that are absolute or climb with `..`; an `.mp4` that is an HLS
   playlist naming a video elsewhere (was followed and decoded); a flipped codec tag.
4. The writer: `sim record --format lerobot --video` (always failed), a user's OUT.partial (was
   deleted), fpc's own OUT.partial (replaced), a dangling symlink as OUT (found only at the end).
5. Resource bounds: `--episodes 9223372036854775807`, template widths of 10^8 digits, an
   episodes.jsonl of 10^6 lines where info.json says 5, a parquet of 2*10^6 rows where meta says 10
   (counted, not loaded: the process stays small), a task of 100 KB.
6. Checks that passed on nothing: a NaN from_timestamp, a video whose size differs from info.json,
   `inspect --decode` with problems (was rc 0), a task index of 2^64 - 1 (printed negative), an
   empty read (printed `min -1`), negative totals, libav's own lines on the terminal, a video that is
   a symlink loop (named with an empty name).
7. RLDS: a split name and a filepathTemplate that climb out.
Usage: lerobot_attack_test.py PATH_TO_FPC SOURCE_DIR. Exit 77 (skipped) without pyarrow, 1 under CI."""
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile

FPC, SRC = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

peer_harness.use_peers(("pyarrow.parquet", "numpy"))
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

FIXTURES = os.path.join(SRC, "tests", "fixtures", "lerobot")
CAM = "observation.images.image_0"
failures = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def fpc(*args, timeout=300, cwd=None):
    try:
        return subprocess.run([FPC] + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                              cwd=cwd)
    except subprocess.TimeoutExpired as e:  # a hang is a failure of its own, not of the whole test
        return subprocess.CompletedProcess(e.cmd, 124, "", f"timed out after {timeout} s")


def tree(root):
    """Every path under root (files, folders, symlinks), relative."""
    out = set()
    for d, dirs, files in os.walk(root):
        for n in dirs + files:
            out.add(os.path.relpath(os.path.join(d, n), root))
    return out


def copy(name, dst):
    shutil.copytree(os.path.join(FIXTURES, name), dst, symlinks=True)
    for d, dirs, files in os.walk(dst):  # a read-only checkout stays read-only; the copy is ours
        for n in dirs + files:
            os.chmod(os.path.join(d, n), 0o755 if n in dirs else 0o644)
    return dst


def info_of(root):
    return json.load(open(os.path.join(root, "meta", "info.json")))


def set_info(root, info):
    with open(os.path.join(root, "meta", "info.json"), "w") as f:
        json.dump(info, f, indent=4)


def refused(name, r, must, out=None):
    """rc 1, every text of `must` in stderr, no libav line, and (out) no output left behind."""
    text = r.stderr
    check(f"{name}: exit 1 naming {must}", r.returncode == 1 and all(m in text for m in must),
          f"rc={r.returncode} stderr={text[-1500:]} stdout={r.stdout[-500:]}")
    check(f"{name}: no libav line on the terminal", "@ 0x" not in text and "@ 0x" not in r.stdout, text[-800:])
    if out is not None:
        check(f"{name}: no output left", not os.path.exists(os.path.join(out, "fpc_failure.jsonl")), out)
    print("     " + (text.strip().splitlines() or [""])[-1][:300], flush=True)


def gen(root, out, *extra, timeout=300):
    return fpc("gen-data", "--lerobot", root, "--spec", "bridge", "--out", out, "--no-preview", *extra,
               timeout=timeout)


def deep(n):
    return "[" * n + "]" * n


tmp = tempfile.mkdtemp(prefix="fpc_lerobot_attack_")
try:
    v21 = os.path.join(FIXTURES, "bridge_v21_video")
    v30 = os.path.join(FIXTURES, "bridge_v30_video")

    # 1. Deep JSON in meta/.
    root = copy("bridge_v21_video", os.path.join(tmp, "deep_info"))
    text = open(os.path.join(root, "meta", "info.json")).read()
    with open(os.path.join(root, "meta", "info.json"), "w") as f:
        f.write(text.rstrip().rstrip("}") + ', "unused": ' + deep(1000000) + "}\n")
    for cmd in ("inspect", "gen-data"):
        r = fpc("inspect", root) if cmd == "inspect" else gen(root, os.path.join(tmp, "deep_out"))
        refused(f"info.json nested 1,000,000 deep: {cmd}", r, ["meta/info.json", "nested deeper than 64"],
                os.path.join(tmp, "deep_out"))
    for meta in ("episodes.jsonl", "tasks.jsonl"):
        root = copy("bridge_v21_video", os.path.join(tmp, "deep_" + meta))
        with open(os.path.join(root, "meta", meta), "a") as f:
            f.write('{"x": ' + deep(200000) + "}\n")
        lines = sum(1 for _ in open(os.path.join(root, "meta", meta)))
        r = fpc("inspect", root)
        refused(f"{meta}: a line nested 200,000 deep", r, [f"meta/{meta}' line {lines}", "nested deeper than 64"])

    # 2. Camera names that climb out of the dataset and of --out.
    for label, name in (("climbs", CAM + "/../../../../../../F"), ("absolute", os.path.join(tmp, "abs_cam"))):
        root = copy("bridge_v21_video", os.path.join(tmp, "name_" + label))
        info = info_of(root)
        info["features"] = {(name if k == CAM else k): v for k, v in info["features"].items()}
        set_info(root, info)
        before = tree(tmp)
        out = os.path.join(tmp, "name_out_" + label)
        r = gen(root, out, "--camera", name)
        refused(f"video feature named '{name[-24:]}' ({label}): gen-data", r,
                ["meta/info.json", "must be a single file name"], out)
        r = fpc("inspect", root, "--frames-out", os.path.join(tmp, "frames_" + label))
        refused(f"video feature named '{name[-24:]}' ({label}): inspect --frames-out", r,
                ["meta/info.json", "must be a single file name"])
        check(f"feature named {label}: nothing written anywhere", tree(tmp) == before, tree(tmp) - before)
        up = [os.path.dirname(tmp), "/tmp", "/"]
        check(f"feature named {label}: no F.jpg above the output", not any(
            n.startswith("F") and n.endswith(".jpg") for d in up for n in os.listdir(d)))
    root = copy("bridge_v21_video", os.path.join(tmp, "frames_inside"))
    before = tree(root)
    r = fpc("inspect", root, "--spec", "bridge", "--frames-out", os.path.join(root, "videos"))
    check("inspect --frames-out inside the dataset: exit 1", r.returncode == 1 and "inside the dataset" in r.stderr,
          r.stderr)
    check("inspect --frames-out inside the dataset: the dataset unchanged", tree(root) == before, tree(root) - before)

    # 3. Reads outside the dataset.
    elsewhere = copy("bridge_v21_video", os.path.join(tmp, "elsewhere"))
    for field, value in (("data_path", os.path.join(elsewhere, "data", "chunk-{episode_chunk:03d}",
                                                    "episode_{episode_index:06d}.parquet")),
                         ("data_path", "../elsewhere/data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"),
                         ("video_path", "../elsewhere/videos/chunk-{episode_chunk:03d}/{video_key}/"
                                        "episode_{episode_index:06d}.mp4")):
        root = copy("bridge_v21_video", os.path.join(tmp, "template"))
        info = info_of(root)
        info[field] = value
        set_info(root, info)
        for cmd in ("inspect", "gen-data"):
            out = os.path.join(tmp, "template_out")
            r = fpc("inspect", root, "--spec", "bridge", "--decode") if cmd == "inspect" else gen(root, out)
            refused(f"{field} '{value[:28]}...': {cmd}", r, ["meta/info.json", field, "not a path inside the dataset"],
                    out)
        shutil.rmtree(root)
    # An .mp4 that is an HLS playlist naming another dataset's video: not followed.
    root = copy("bridge_v21_video", os.path.join(tmp, "hls"))
    target = os.path.join(elsewhere, "videos", "chunk-000", CAM, "episode_000000.mp4")
    playlist = os.path.join(root, "videos", "chunk-000", CAM, "episode_000000.mp4")
    with open(playlist, "w") as f:
        f.write(f"#EXTM3U\n#EXT-X-TARGETDURATION:10\n#EXTINF:10.0,\n{target}\n#EXT-X-ENDLIST\n")
    r = fpc("inspect", root, "--spec", "bridge", "--decode", "--episodes", "0")
    refused("an .mp4 that is an HLS playlist: inspect --decode", r, ["video problem"])
    check("HLS playlist: named as not an MP4", "episode_000000.mp4" in r.stdout and "cannot open as an MP4 video"
          in r.stdout, r.stdout[-1500:])
    out = os.path.join(tmp, "hls_out")
    r = gen(root, out, "--episodes", "0")
    refused("an .mp4 that is an HLS playlist: gen-data", r, ["episode_000000.mp4", "cannot open as an MP4 video"], out)
    # A flipped codec tag: the codec is unknown, said so (was "the file is none").
    root = copy("bridge_v21_video", os.path.join(tmp, "fourcc"))
    mp4 = os.path.join(root, "videos", "chunk-000", CAM, "episode_000001.mp4")
    data = open(mp4, "rb").read()
    check("the fixture's mp4 holds an av01 sample entry", b"av01" in data)
    open(mp4, "wb").write(data.replace(b"av01", b"zz01"))
    r = fpc("inspect", root, "--spec", "bridge", "--episodes", "1")
    check("a flipped codec tag: exit 1, 'codec is unknown', never 'is none'", r.returncode == 1
          and "codec is unknown" in r.stdout and "is none" not in r.stdout, r.stdout[-1200:] + r.stderr)

    # 4. The writer.
    out = os.path.join(tmp, "sim_lerobot")
    r = fpc("sim", "record", "--task", "pick_place", "--episodes", "1", "--format", "lerobot", "--video", "--size", "64",
            "--out", out, "--quiet", timeout=600)
    check("sim record --format lerobot --video: rc 0", r.returncode == 0, r.stderr[-1500:])
    check("sim record --format lerobot --video: the episode video, contact sheet and summary in OUT",
          os.path.isfile(os.path.join(out, "videos", "ep000000_pick_place.mp4"))
          and os.path.isfile(os.path.join(out, "contact_sheet.png"))
          and os.path.isfile(os.path.join(out, "fpc_sim_summary.json")), sorted(tree(out)) if os.path.isdir(out) else out)
    check("sim record --format lerobot --video: no OUT.partial left", not os.path.exists(out + ".partial"))
    r = fpc("inspect", out, "--spec", "fpc_sim", "--decode", "--json")
    check("sim record --format lerobot --video: the dataset reads back (inspect --decode)",
          r.returncode == 0 and json.loads(r.stdout)["decoded"][CAM]["frames"] > 0, r.stderr[-800:])
    user = os.path.join(tmp, "user_out")
    os.makedirs(user + ".partial")
    open(os.path.join(user + ".partial", "thesis.tex"), "w").write("a user's own file\n")
    r = fpc("sim", "record", "--task", "pick_place", "--episodes", "1", "--format", "lerobot", "--out", user, "--quiet")
    check("a user's OUT.partial: exit 1 naming it", r.returncode == 1 and "user_out.partial" in r.stderr
          and "not an interrupted fpc recording" in r.stderr, r.stderr)
    kept = os.path.join(user + ".partial", "thesis.tex")
    check("a user's OUT.partial: the user's file is still there",
          os.path.isfile(kept) and open(kept).read() == "a user's own file\n")
    check("a user's OUT.partial: no OUT", not os.path.exists(user))
    mine = os.path.join(tmp, "interrupted")
    os.makedirs(mine + ".partial/data")
    open(os.path.join(mine + ".partial", ".fpc-partial"), "w").write("left by an interrupted run\n")
    r = fpc("sim", "record", "--task", "pick_place", "--episodes", "1", "--format", "lerobot", "--out", mine, "--quiet",
            timeout=600)
    check("fpc's own interrupted OUT.partial: replaced, the dataset written", r.returncode == 0
          and os.path.isfile(os.path.join(mine, "meta", "info.json")) and not os.path.exists(mine + ".partial")
          and not os.path.exists(os.path.join(mine, ".fpc-partial")), r.stderr)
    link = os.path.join(tmp, "dangling")
    os.symlink(os.path.join(tmp, "nowhere", "at_all"), link)
    r = fpc("sim", "record", "--task", "pick_place", "--episodes", "5", "--format", "lerobot", "--out", link)
    check("a dangling symlink as OUT: exit 1 before any episode", r.returncode == 1 and "a symlink" in r.stderr
          and "episodes/s" not in r.stderr and not os.path.exists(link + ".partial"), r.stderr)

    # 5. Resource bounds.
    r = fpc("inspect", v21, "--spec", "bridge", "--episodes", "9223372036854775807", "--json", timeout=120)
    check("--episodes 9223372036854775807: answered at once (no episode of it is present)",
          r.returncode == 0 and json.loads(r.stdout)["episodes"]["present"] == 0, r.stderr[-500:])
    for width in ("0200000000d", "09999999999d", "0x3d"):
        root = copy("bridge_v21_video", os.path.join(tmp, "width"))
        info = info_of(root)
        info["data_path"] = "data/chunk-{episode_chunk:03d}/episode_{episode_index:" + width + "}.parquet"
        set_info(root, info)
        r = fpc("inspect", root)
        refused(f"template width {width}", r, ["meta/info.json", "data_path", "at most 32 digits"])
        check(f"template width {width}: not 'stoi'", "stoi" not in r.stderr, r.stderr)
        shutil.rmtree(root)
    root = copy("bridge_v21_video", os.path.join(tmp, "many_episodes"))
    with open(os.path.join(root, "meta", "episodes.jsonl"), "a") as f:
        for i in range(5, 1000000):
            f.write('{"episode_index": %d, "tasks": ["x"], "length": 10}\n' % i)
    r = fpc("inspect", root, timeout=120)
    refused("episodes.jsonl of 10^6 lines, info.json says 5", r, ["meta/episodes.jsonl", "total_episodes"])
    root = copy("bridge_v21_video", os.path.join(tmp, "rows"))
    path = os.path.join(root, "data", "chunk-000", "episode_000000.parquet")
    t = pq.read_table(path)
    n = 2_000_000
    big = pa.concat_tables([t] * (n // t.num_rows))
    pq.write_table(big, path, row_group_size=100_000)
    del big
    probe = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
             "sys.stdout.write(r.stderr); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, r.returncode)")
    p = subprocess.run([sys.executable, "-c", probe, FPC, "gen-data", "--lerobot", root, "--spec", "bridge",
                        "--episodes", "0", "--out", os.path.join(tmp, "rows_out"), "--no-preview"],
                       capture_output=True, text=True, timeout=300)
    *lines, last = p.stdout.strip().splitlines()
    rss_kb, rc = (int(x) for x in last.split())
    check(f"a parquet of {n} rows where meta says 10: refused naming both ({rss_kb / 1024:.0f} MB peak)",
          rc == 1 and f"{n} rows, but the episode's length in meta/ is 10" in "\n".join(lines), p.stdout[-1500:])
    check("... and counted, not loaded: the process stays under 400 MB (loading them took 1.1 GB)",
          rss_kb < 400 * 1024, rss_kb)
    root = copy("bridge_v21_video", os.path.join(tmp, "long_task"))
    tasks = [json.loads(x) for x in open(os.path.join(root, "meta", "tasks.jsonl"))]
    tasks[0]["task"] = "pick it up " * 10000
    with open(os.path.join(root, "meta", "tasks.jsonl"), "w") as f:
        f.writelines(json.dumps(x) + "\n" for x in tasks)
    out = os.path.join(tmp, "long_task_out")
    r = gen(root, out)
    refused("a task of 110 KB", r, ["bytes long", "at most 4096"], out)

    # 6. Checks that passed on nothing.
    root = copy("bridge_v30_video", os.path.join(tmp, "nan_from"))
    ep_file = os.path.join(root, "meta", "episodes", "chunk-000", "file-000.parquet")
    t = pq.read_table(ep_file)
    col = f"videos/{CAM}/from_timestamp"
    t = t.set_column(t.schema.get_field_index(col), col, pa.array([float("nan")] * t.num_rows, pa.float64()))
    pq.write_table(t, ep_file)
    r = fpc("inspect", root, "--spec", "bridge", "--decode")
    refused("a NaN from_timestamp: inspect --decode", r, ["meta/episodes", "from_timestamp is nan"])
    check("a NaN from_timestamp: no frames reported decoded", "frames of" not in r.stdout, r.stdout[-800:])
    root = copy("bridge_v21_video", os.path.join(tmp, "size"))
    info = info_of(root)
    info["features"][CAM]["info"]["video.width"] = 128
    set_info(root, info)
    r = fpc("inspect", root, "--spec", "bridge")
    refused("a video of another size than info.json's: inspect", r, ["video problem"])
    check("... the problem says both sizes", "frames are 64x64, but meta/info.json says 128x64" in r.stdout,
          r.stdout[-1200:])
    out = os.path.join(tmp, "size_out")
    r = gen(root, out)
    refused("a video of another size than info.json's: gen-data", r, ["frames are 64x64", "128x64"], out)
    root = copy("bridge_v21_video", os.path.join(tmp, "task_index"))
    path = os.path.join(root, "data", "chunk-000", "episode_000002.parquet")
    t = pq.read_table(path)
    t = t.set_column(t.schema.get_field_index("task_index"), "task_index",
                     pa.array([2**64 - 1] * t.num_rows, pa.uint64()))
    pq.write_table(t, path)
    out = os.path.join(tmp, "task_index_out")
    r = gen(root, out)
    refused("a task index of 2^64 - 1", r, ["episode_000002.parquet", "task_index 18446744073709551616 is not an index"],
            out)
    r = fpc("inspect", v21, "--spec", "bridge", "--episodes", "100-200")
    check("an empty read: no 'min -1', no 1e+300", r.returncode == 0 and "min -1" not in r.stdout
          and "1e+300" not in r.stdout and "no steps read" in r.stdout, r.stdout)
    root = copy("bridge_v21_video", os.path.join(tmp, "negative"))
    info = info_of(root)
    info["total_episodes"] = -5
    set_info(root, info)
    refused("negative total_episodes", fpc("inspect", root), ["meta/info.json", "'total_episodes' is -5, negative"])
    root = copy("bridge_v21_video", os.path.join(tmp, "truncated"))
    mp4 = os.path.join(root, "videos", "chunk-000", CAM, "episode_000003.mp4")
    open(mp4, "wb").write(open(mp4, "rb").read()[:200])
    r = fpc("inspect", root, "--spec", "bridge", "--episodes", "3")
    refused("a truncated mp4", r, ["video problem"])
    check("a truncated mp4: libav's words inside fpc's error", "episode_000003.mp4" in r.stdout
          and "(libav: " in r.stdout, r.stdout[-800:])
    root = copy("bridge_v21_video", os.path.join(tmp, "loop"))
    mp4 = os.path.join(root, "videos", "chunk-000", CAM, "episode_000004.mp4")
    os.remove(mp4)
    os.symlink(mp4, mp4)
    r = fpc("inspect", root, "--spec", "bridge", "--json")
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    absent = j.get("episodes", {}).get("absent_first", [])
    check("a video that is a symlink loop: episode 4 absent, its file named with the reason",
          absent and absent[0]["episode"] == 4 and absent[0]["files"]
          == [f"videos/chunk-000/{CAM}/episode_000004.mp4 (Too many levels of symbolic links)"], absent)

    # 7. RLDS names that climb out.
    bridge = os.path.join(SRC, "data", "rlds", "bridge_dataset", "1.0.0")
    for field, value in (("name", "../../x"), ("filepathTemplate", "../../{DATASET}-{SPLIT}.{FILEFORMAT}")):
        root = os.path.join(tmp, "rlds_" + field, "1.0.0")
        shutil.copytree(bridge, root)
        info = json.load(open(os.path.join(root, "dataset_info.json")))
        info["splits"][0][field] = value
        json.dump(info, open(os.path.join(root, "dataset_info.json"), "w"))
        out = os.path.join(tmp, "rlds_out_" + field)
        r = fpc("gen-data", "--rlds", root, "--spec", "bridge", "--out", out, "--no-preview")
        refused(f"RLDS split {field} '{value}'", r, ["dataset_info.json", "is not a single file name"], out)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("\n".join(["", "FAILURES:"] + failures))
    sys.exit(1)
print("all LeRobot attacks refused")
