#!/usr/bin/env python3
"""`python -m fpc.libero` on bad input (issue 48, reliability round 3): every bad file or argument
ends the command with exit 1 and one line on stderr naming the file (its line, for JSON lines) or
the option and what was expected, no Python traceback, nothing written, no user file removed.

1. eval's resume files (OUT/episodes.partial.jsonl, OUT/episodes.jsonl, OUT/run.json): JSON nested
   too deep, a missing field, a field of the wrong type, a run.json that is not an object; the
   last line of episodes.partial.jsonl cut short is still an episode that runs again (here: a
   finished run resumed, nothing left to run, no simulation).
2. success NaN (and a timing Infinity) in an episode record: refused by eval's resume and by merge.
3. merge --out equal to an input, inside one, or a link to one: refused before anything is written;
   an input inside --out (task splits merged into the folder holding them) still merges.
4. --policy a model directory with config.json nested too deep or without a field, model.pt cut
   short or not weights: one line naming the file.
5. record --lerobot: a user's OUT.partial is refused and kept, a dangling link as OUT is refused
   before anything is recorded, a run with no successful demo (a 5-step limit) writes nothing and
   removes fpc's own unfinished OUT.partial (its marker file), saying so; the lerobot writer leaves
   no marker in a finished dataset.
6. --inits 5-2, x or 50, --lift nan, --regrasp-open-steps 0 and --commit in paper mode: refused before
   --out is made.
7. Every option of every subcommand has a help text; merge of a run of one pair says "one pair: no
   interval" (no nan in results.md), a configuration without episodes says so, results.json is
   strict JSON.
Usage: libero_bad_input_test.py PATH_TO_FPC BUILD_DIR. Exit 77 (skipped) without LIBERO, 1 under CI."""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

FPC, BUILD = sys.argv[1], sys.argv[2]
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import peer_harness  # noqa: E402

peer_harness.use_peers(("libero.libero.benchmark", "robosuite", "h5py", "matplotlib",
                        "lerobot.datasets.lerobot_dataset"))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ["PYTHONPATH"] = os.path.join(BUILD, "python") + os.pathsep + os.environ.get("PYTHONPATH", "")
sys.path.insert(0, os.path.join(BUILD, "python"))
MODELS = os.path.join(os.path.dirname(HERE), "models")
failures = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def libero(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "fpc.libero"] + [str(a) for a in args], capture_output=True,
                          text=True, timeout=timeout)


def snapshot(folder):
    """Every file and link under a folder: path -> its bytes (a link: where it points)."""
    out = {}
    for base, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = os.path.join(base, name)
            rel = os.path.relpath(p, folder)
            if os.path.islink(p):
                out[rel] = "-> " + os.readlink(p)
            elif os.path.isfile(p):
                with open(p, "rb") as f:
                    out[rel] = f.read()
            else:
                out[rel] = "dir"
    return out


def refused(r, *words):
    """Exit 1, no traceback, the last line of stderr fpc.libero's own, holding every one of `words`."""
    last = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""
    return (r.returncode == 1 and "Traceback" not in r.stderr and last.startswith("fpc.libero") and
            all(w in last for w in words))


def refusal(name, args, folder, *words):
    """Runs python -m fpc.libero ARGS; checks it is refused (refused(words)) and that nothing under
    `folder` changed or appeared."""
    before = snapshot(folder)
    r = libero(*args)
    after = snapshot(folder)
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    last = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""
    check(f"{name}: {last[:200]!r}", refused(r, *words) and not changed,
          f"rc {r.returncode}, changed {changed}\n{r.stdout[-1500:]}\n{r.stderr[-3000:]}")
    return r


TIMING = {"physics": [1.0, 1.2, 1.1], "render": [0.5, 0.5, 0.5], "controller": [0.2, 0.3, 0.2],
          "policy": [0.1, 0.1, 0.1], "supervisor": [0.0, 0.0, 0.0], "keyframe": [False, True, False]}


def episode(config="no-supervisor", task=0, init=0, success=True, **kw):
    e = {"success": success, "steps": 3, "keyframes": 1, "corrections": 0, "supervisor_failures": 0,
         "policy_failures": 0, "stopped": False, "calls": [], "timing_ms": json.loads(json.dumps(TIMING)),
         "render_ms_reset": 1.0, "config": config, "task": task, "init": init, "policy": "expert"}
    e.update(kw)
    return e


def results(episodes, configs=("no-supervisor",)):
    return {"suite": "libero_spatial", "configs": list(configs), "tasks": [{"task": 0, "language": "pick it"}],
            "inits": sorted({e["init"] for e in episodes}), "oracle_tolerance": 0.01, "oracle_rule": "pose",
            "correction_mode": "hold", "small_step": 0.01, "large_step": 0.1, "settle_steps": 0,
            "correction_steps": 1, "lift": 0.0, "max_retries": 3, "inits_text": "0", "policy": "expert",
            "supervisor": "none", "render_mode": "fast", "render": 128, "max_steps": 220, "history": 4,
            "episodes": episodes}


def fresh(folder):
    """An empty folder (what an earlier check left there removed)."""
    shutil.rmtree(folder, ignore_errors=True)
    if os.path.lexists(folder):
        os.unlink(folder)
    os.makedirs(folder)


def remove(path):
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.lexists(path):
        os.unlink(path)


def write(path, text):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)


def strict_json(path):
    def no(c):
        raise ValueError(f"{c} is not JSON")
    with open(path) as f:
        return json.load(f, parse_constant=no)


EVAL = ["eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
        "--configs", "no-supervisor", "--out"]
DEEP = "[" * 100000

tmp = tempfile.mkdtemp(prefix="fpc_libero_bad_")
t_start = time.time()
try:
    # 1. eval's resume files.
    case = os.path.join(tmp, "resume")
    out = os.path.join(case, "out")
    write(os.path.join(out, "episodes.partial.jsonl"), DEEP + "\n" + json.dumps(episode()) + "\n")
    refusal("eval: episodes.partial.jsonl nested too deep", EVAL + [out], case,
            "episodes.partial.jsonl line 1", "nested too deep")
    fresh(case)
    rows = [episode(), {k: v for k, v in episode(init=1).items() if k != "success"}]
    write(os.path.join(out, "episodes.jsonl"), "".join(json.dumps(e) + "\n" for e in rows))
    refusal("eval: an episode without success", EVAL + [out], case, "episodes.jsonl line 2", "'success'")
    fresh(case)
    write(os.path.join(out, "episodes.jsonl"), json.dumps(episode(task="0")) + "\n")
    refusal("eval: task a string", EVAL + [out], case, "episodes.jsonl line 1", "task", "expected an integer")
    fresh(case)
    write(os.path.join(out, "episodes.jsonl"), json.dumps(episode(calls=[{"kind": 3, "text": "Yes."}])) + "\n")
    refusal("eval: a supervisor call's kind a number", EVAL + [out], case, "episodes.jsonl line 1", "calls[0]",
            "kind")
    fresh(case)
    write(os.path.join(out, "run.json"), "[1, 2]")
    refusal("eval: run.json not an object", EVAL + [out], case, "run.json", "expected a JSON object")
    write(os.path.join(out, "run.json"), DEEP)
    refusal("eval: run.json nested too deep", EVAL + [out], case, "run.json", "nested too deep")
    fresh(case)
    # The last line of the partial log cut short: that episode runs again; here every episode of
    # the run is in the log already, so it finishes without a simulation.
    write(os.path.join(out, "episodes.partial.jsonl"), json.dumps(episode()) + "\n" + json.dumps(episode())[:40])
    r = libero(*(EVAL + [out]))
    lines = open(os.path.join(out, "episodes.jsonl")).read().splitlines() if r.returncode == 0 else []
    check("eval: a partial log's last line cut short is still resumed (the run finished, one episode)",
          r.returncode == 0 and len(lines) == 1 and not os.path.exists(os.path.join(out, "episodes.partial.jsonl"))
          and os.path.isfile(os.path.join(out, "results.json")), r.stdout[-2000:] + r.stderr[-3000:])
    fresh(case)

    # 2. success NaN, timing Infinity.
    write(os.path.join(out, "episodes.jsonl"), json.dumps(episode(success=float("nan"))) + "\n")
    refusal("eval: success NaN", EVAL + [out], case, "episodes.jsonl line 1", "success", "true or false", "NaN")
    fresh(case)
    run = os.path.join(case, "run0")
    write(os.path.join(run, "results.json"), json.dumps(results([episode(success=float("nan"))])))
    refusal("merge: success NaN", ["merge", "--out", os.path.join(case, "merged"), run], case,
            "results.json", "episodes[0]", "success", "NaN")
    bad = episode()
    bad["timing_ms"]["physics"][1] = float("inf")
    write(os.path.join(run, "results.json"), json.dumps(results([bad])))
    refusal("merge: a step's time Infinity", ["merge", "--out", os.path.join(case, "merged"), run], case,
            "results.json", "timing_ms", "physics[1]", "finite")
    fresh(case)

    # 3. merge --out and its inputs.
    run0, run1 = os.path.join(case, "part0"), os.path.join(case, "part1")
    write(os.path.join(run0, "results.json"), json.dumps(results([episode()])))
    write(os.path.join(run1, "results.json"), json.dumps(dict(results([episode(task=1)]),
                                                              tasks=[{"task": 1, "language": "pick that"}])))
    refusal("merge --out one of its inputs", ["merge", "--out", run1, run0, run1], case, "is the input", run1)
    refusal("merge --out inside an input", ["merge", "--out", os.path.join(run0, "all"), run0, run1], case,
            "inside the input", run0)
    os.symlink(run0, os.path.join(tmp, "link_to_part0"))
    refusal("merge --out a link to an input (real paths)", ["merge", "--out", os.path.join(tmp, "link_to_part0"),
                                                            run0, run1], case, "is the input")
    os.unlink(os.path.join(tmp, "link_to_part0"))
    r = libero("merge", "--out", case, run0, run1)
    res = strict_json(os.path.join(case, "results.json")) if r.returncode == 0 else {}
    check("merge --out the folder holding its inputs (task splits): merged, the inputs as they were",
          r.returncode == 0 and len(res.get("episodes", [])) == 2 and
          json.load(open(os.path.join(run0, "results.json"))) == results([episode()]), r.stderr[-3000:])
    fresh(case)

    # 4. A malformed model directory behind --policy.
    model = os.path.join(case, "policy")
    out = os.path.join(case, "out")
    shutil.copytree(os.path.join(MODELS, "policy"), model)
    policy_eval = ["eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", model,
                   "--configs", "no-supervisor", "--max-steps", 5, "--out", out]
    good_config = open(os.path.join(model, "config.json")).read()
    write(os.path.join(model, "config.json"), DEEP)
    refusal("eval --policy: config.json nested too deep", policy_eval, case, "config.json", "nested too deep")
    config = json.loads(good_config)
    del config["model"]["width"]
    write(os.path.join(model, "config.json"), json.dumps(config))
    refusal("eval --policy: config.json without model.width", policy_eval, case, "config.json", "'width'")
    write(os.path.join(model, "config.json"), good_config)
    weights = open(os.path.join(model, "model.pt"), "rb").read()
    with open(os.path.join(model, "model.pt"), "wb") as f:
        f.write(weights[:1000])
    refusal("eval --policy: model.pt cut short", policy_eval, case, "model.pt", "not a PyTorch archive")
    import zipfile
    with zipfile.ZipFile(os.path.join(model, "model.pt"), "w") as z:
        z.writestr("x/data.pkl", b"not weights")
    r = refusal("eval --policy: model.pt a zip of no weights", policy_eval, case, "model.pt", "do not load")
    check("eval --policy: no C++ stack in the message", "frame #" not in r.stderr, r.stderr[-3000:])
    refusal("failures --policy: model.pt a zip of no weights",
            ["failures", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", model, "--out", out],
            case, "model.pt", "do not load")
    fresh(case)

    # 6. Arguments checked before --out is made.
    out = os.path.join(case, "out")
    for inits, words in (("5-2", ("--inits '5-2'", "N <= M")), ("x", ("--inits 'x'", "expected")),
                         ("50", ("--inits '50'", "outside 0-49"))):
        fresh(case)
        refusal(f"eval --inits {inits}: refused, no --out", EVAL[:6] + [inits] + EVAL[7:] + [out], case, *words)
    fresh(case)
    refusal("eval --lift nan: refused, no --out", EVAL + [out, "--lift", "nan"], case, "--lift nan", "finite")
    fresh(case)
    refusal("eval --regrasp-open-steps 0: refused, no --out", EVAL + [out, "--regrasp-open-steps", 0], case,
            "--regrasp-open-steps 0", "an integer >= 1")
    fresh(case)
    refusal("eval --commit in paper mode: refused by the loop's settings, no --out",
            EVAL + [out, "--commit", "--correction-mode", "paper"], case, "the loop's settings", "commit (--commit)",
            "hold or still")
    fresh(case)
    refusal("record --inits 60: refused, no --out", ["record", "--suite", "libero_spatial", "--tasks", 0, "--inits",
                                                     60, "--out", out], case, "--inits '60'")
    fresh(case)

    # 5. record --lerobot.
    ds = os.path.join(case, "ds")
    record = ["record", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--max-steps", 5, "--render", 32,
              "--render-mode", "fast", "--out", out, "--lerobot", ds]
    write(os.path.join(ds + ".partial", "mine.txt"), "a user's file")
    refusal("record --lerobot: a user's DS.partial is refused and kept, before recording", record, case,
            "ds.partial", "move it away")
    fresh(case)
    os.symlink(os.path.join(case, "nowhere"), ds)
    refusal("record --lerobot: a dangling link as DS, refused before recording", record, case, "dangling link")
    fresh(case)
    write(os.path.join(ds + ".partial", ".fpc-partial"), "fpc's")
    write(os.path.join(ds + ".partial", "meta", "info.json"), "{}")
    t0 = time.time()
    r = libero(*record)
    check(f"record --lerobot with no successful demo: refused, nothing written, fpc's unfinished DS.partial "
          f"removed, saying so ({time.time() - t0:.0f} s)",
          refused(r, "no demo succeeded", "nothing to write") and "removing" in r.stderr and
          not os.path.lexists(ds) and not os.path.lexists(ds + ".partial") and
          not os.path.exists(os.path.join(out, "record.json")), r.stdout[-2000:] + r.stderr[-3000:])
    # The writer itself: a finished dataset holds no marker, nothing is left beside it.
    from fpc import libero as L
    frames = [{"image": np.full((8, 8, 3), i, np.uint8), "wrist_image": np.zeros((8, 8, 3), np.uint8),
               "state": np.zeros(8, np.float32), "actions": np.zeros(7, np.float32)} for i in range(3)]
    ds2 = os.path.join(case, "ds2")
    L.write_openpi_lerobot(ds2, [("pick it", frames)], 8)
    check("write_openpi_lerobot: the dataset written, no marker in it, no DS.partial left",
          os.path.isfile(os.path.join(ds2, "meta", "info.json")) and not os.path.lexists(ds2 + ".partial") and
          not os.path.lexists(os.path.join(ds2, ".fpc-partial")), sorted(os.listdir(case)))
    fresh(case)

    # 7. Help texts, and a run too small for an interval.
    import argparse
    parser = L.make_parser() if hasattr(L, "make_parser") else None
    missing = []
    for a in (parser._actions if parser else []):
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                missing += [f"{name} {'/'.join(b.option_strings) or b.dest}" for b in sub._actions if not b.help]
    check(f"every option of every subcommand has a help text (missing: {missing})", parser and not missing, missing)
    from fpc.libero.disturb import parse_perturb
    check("--perturb 0 and none: no disturbance, as fpc eval reads them; one number for both ends",
          parse_perturb("0") == (0.0, 0.0) and parse_perturb("none") == (0.0, 0.0) and
          parse_perturb("0.05") == (0.05, 0.05), [parse_perturb(x) for x in ("0", "none", "0.05")])
    r = libero("eval", "--help")
    check("eval --help names --inits with its help", r.returncode == 0 and "init state ids" in r.stdout, r.stdout)
    run = os.path.join(tmp, "one_pair")
    write(os.path.join(run, "results.json"), json.dumps(results(
        [episode(), episode("fpc", success=False, calls=[{"step": 1, "event": "close", "kind": "yes",
                                                            "text": "Yes."}])], ("fpc", "no-supervisor", "mean"))))
    merged = os.path.join(tmp, "one_pair_merged")
    r = libero("merge", "--out", merged, run)
    md = open(os.path.join(merged, "results.md")).read() if r.returncode == 0 else ""
    try:
        strict = strict_json(os.path.join(merged, "results.json")) is not None
    except (OSError, ValueError):
        strict = False
    check("merge of one pair: 'one pair: no interval', a configuration without episodes says so, no nan, "
          "strict JSON", r.returncode == 0 and "- fpc: -100.0 (one pair: no interval)" in md and
          "- (no episodes)" in md and "- mean: no pairs" in md and "nan" not in md.lower() and strict,
          md + r.stderr[-3000:])
    # 8. A python without LIBERO (Debian's): one line saying what to install, nothing written.
    out = os.path.join(tmp, "no_libero")
    r = subprocess.run(["/usr/bin/python3", "-m", "fpc.libero", "expert", "--suite", "libero_spatial", "--inits", "0",
                        "--out", out], capture_output=True, text=True, timeout=120)
    check("a python without LIBERO: one line naming scripts/setup.sh --libero, exit 1, no --out",
          refused(r, "has no libero", "scripts/setup.sh --libero") and not os.path.exists(out), r.stderr[-2000:])
finally:
    shutil.rmtree(tmp, ignore_errors=True)
print(f"libero_bad_input_test: {time.time() - t_start:.0f} s", flush=True)
peer_harness.finish(failures, "libero_bad_input_test: all passed")
