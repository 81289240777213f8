#!/usr/bin/python3
"""`fpc eval --shard I/N` + `fpc eval merge` give exactly the results of one process on the same
grid (latency aside), contact sheets included; --skip-done skips a finished shard; merge names
missing, repeated and foreign shards; --split writes its seed range; --shard slurm reads the
array job's environment. Usage: eval_shard_test.py PATH_TO_FPC"""
import filecmp
import json
import os
import shutil
import subprocess
import sys
import tempfile

FPC = sys.argv[1]
failures = []


def check(name, cond, detail=""):
    if not cond:
        failures.append(f"{name}: {detail}")


def fpc(*args, env=None):
    return subprocess.run([FPC] + list(args), capture_output=True, text=True, timeout=600,
                          env={**os.environ, **(env or {})})


def comparable(results):
    """results.json without what depends on timing or on how the grid was split."""
    r = json.loads(json.dumps(results))
    r.pop("merged_from", None)
    r["options"].pop("jobs")
    for c in r["configs"].values():
        c.pop("latency")
    return r


def rows(d):
    out = []
    for line in open(os.path.join(d, "episodes.jsonl")):
        e = json.loads(line)
        for k in ("policy_ms_per_step", "env_ms_per_step", "keyframe_ms", "step_ms"):
            e.pop(k)
        e["failure_facts"].pop("observe_ms")
        for c in e["calls"]:
            c.pop("wait_ms")
        out.append(e)
    return out


GRID = ["--policy", "expert", "--expert-noise", "0.02", "--supervisor", "oracle", "--tasks", "pick_place,drawer",
        "--trials", "3", "--configs", "fpc,no-supervisor,latest", "--perturb", "0.03:0.06", "--sheets", "4"]

tmp = tempfile.mkdtemp(prefix="fpc_eval_shard_")
try:
    one = os.path.join(tmp, "one")
    r = fpc("eval", *GRID, "--out", one, "--jobs", "2")
    check("one process", r.returncode == 0, r.stderr)
    ref = json.load(open(os.path.join(one, "results.json")))
    check("split and seeds recorded", ref["options"]["split"] == "test" and ref["options"]["seeds"] == [200000, 200002]
          and ref["options"]["shard"] == "0/1", ref["options"])
    check("episodes", ref["episodes"] == 3 * 2 * 5, ref["episodes"])

    shards = [os.path.join(tmp, f"s{i}") for i in range(3)]
    for i, d in enumerate(shards):
        r = fpc("eval", *GRID, "--out", d, "--shard", f"{i}/3", "--jobs", "1")
        check(f"shard {i}", r.returncode == 0, r.stderr)
    check("a shard runs its part", json.load(open(os.path.join(shards[1], "results.json")))["episodes"] == 10)
    merged = os.path.join(tmp, "merged")
    r = fpc("eval", "merge", *shards, "--out", merged)
    check("merge", r.returncode == 0 and "Table 3" in r.stdout, r.stdout + r.stderr)
    m = json.load(open(os.path.join(merged, "results.json")))
    check("merged results.json equals one process's", comparable(m) == comparable(ref),
          [k for k in ref if comparable(ref).get(k) != comparable(m).get(k)])
    check("merged_from", m.get("merged_from") == ["0/3", "1/3", "2/3"], m.get("merged_from"))
    check("merged episodes equal one process's", rows(merged) == rows(one))
    sheets = sorted(os.listdir(os.path.join(one, "sheets")))
    check("sheets chosen", len(sheets) >= 2 and sheets == sorted(os.listdir(os.path.join(merged, "sheets"))),
          (sheets, os.listdir(os.path.join(merged, "sheets"))))
    check("sheets identical", all(filecmp.cmp(os.path.join(one, "sheets", f), os.path.join(merged, "sheets", f),
                                              shallow=False) for f in sheets))
    check("tables identical", open(os.path.join(one, "results.md")).read().split("latency")[0] ==
          open(os.path.join(merged, "results.md")).read().split("latency")[0])

    # A finished shard is skipped on resubmission; one with other options is rerun.
    before = os.path.getmtime(os.path.join(shards[0], "results.json"))
    r = fpc("eval", *GRID, "--out", shards[0], "--shard", "0/3", "--skip-done")
    check("skip-done", r.returncode == 0 and "skipped" in r.stdout and
          os.path.getmtime(os.path.join(shards[0], "results.json")) == before, r.stdout + r.stderr)
    # Through the Slurm array's environment: task 1 of --array=1-5:2 is shard 0/3.
    r = fpc("eval", *GRID, "--out", shards[0], "--shard", "slurm", "--skip-done",
            env={"SLURM_ARRAY_TASK_ID": "1", "SLURM_ARRAY_TASK_MIN": "1", "SLURM_ARRAY_TASK_MAX": "5",
                 "SLURM_ARRAY_TASK_STEP": "2", "SLURM_ARRAY_TASK_COUNT": "3"})
    check("--shard slurm", r.returncode == 0 and "shard 0/3" in r.stdout, r.stdout + r.stderr)
    r = fpc("eval", *GRID, "--out", shards[0], "--shard", "slurm", env={"SLURM_ARRAY_TASK_ID": ""})
    check("--shard slurm, bad id", r.returncode != 0 and "SLURM_ARRAY_TASK_ID" in r.stderr, r.stderr)
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
    r = subprocess.run([FPC, "eval", *GRID, "--out", shards[0], "--shard", "slurm"], capture_output=True, text=True,
                       env=env)
    check("--shard slurm outside an array job", r.returncode != 0 and "not inside a Slurm array job" in r.stderr,
          r.stderr)
    other = os.path.join(tmp, "other")
    shutil.copytree(shards[2], other)
    r = fpc("eval", *GRID, "--out", other, "--shard", "2/3", "--skip-done", "--alpha", "0.2")
    check("skip-done reruns other options", r.returncode == 0 and "already holds" not in r.stdout, r.stdout + r.stderr)

    # Merge refuses what is not one whole grid.
    r = fpc("eval", "merge", shards[0], shards[2], "--out", os.path.join(tmp, "m2"))
    check("missing shard", r.returncode != 0 and "1/3 missing" in r.stderr, r.stderr)
    r = fpc("eval", "merge", shards[0], shards[1], shards[1], "--out", os.path.join(tmp, "m2"))
    check("repeated shard", r.returncode != 0 and "given twice" in r.stderr, r.stderr)
    r = fpc("eval", "merge", shards[0], shards[1], other, "--out", os.path.join(tmp, "m2"))
    check("foreign shard", r.returncode != 0 and "other options" in r.stderr, r.stderr)
    r = fpc("eval", "merge", shards[0], tmp, "--out", os.path.join(tmp, "m2"))
    check("not an output", r.returncode != 0 and "no results.json" in r.stderr, r.stderr)
    check("nothing written on failure", not os.path.exists(os.path.join(tmp, "m2", "results.json")))
    r = fpc("eval", "--tasks", "drawer", "--trials", "1", "--out", os.path.join(tmp, "x"), "--split", "later")
    check("bad split", r.returncode != 0 and "--split 'later'" in r.stderr, r.stderr)
    r = fpc("eval", *GRID, "--out", os.path.join(tmp, "x"), "--shard", "3/3")
    check("bad shard", r.returncode != 0 and "--shard '3/3'" in r.stderr, r.stderr)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("FAILED:\n  " + "\n  ".join(failures))
    sys.exit(1)
print("eval shard test: all checks passed")
