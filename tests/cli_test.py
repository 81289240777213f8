#!/usr/bin/python3
"""The fpc command line as a user runs it: spellings, outputs and error reporting.
Usage: cli_test.py PATH_TO_FPC."""
import json
import subprocess
import sys

FPC = sys.argv[1]
failures = []


def run(args, stdin=None):
    return subprocess.run([FPC] + args, input=stdin, capture_output=True, text=True)


def check(name, cond, detail=""):
    if not cond:
        failures.append(f"{name}: {detail}")


r = run(["answer", "render", "0", "0.05", "0.2", "0"])
check("render", r.returncode == 0 and r.stdout == "No. Move left. Small. Move up. Large.\n", r.stdout + r.stderr)
r = run(["answer", "render", "0", "0.05", "0.2", "0", "--clause-order", "x,z,y,rz"])
check("render order", r.stdout == "No. Move up. Large. Move left. Small.\n", r.stdout)
r = run(["answer", "render", "--", "0.001", "-0.004", "0", "0.01"])
check("render yes", r.stdout == "Yes.\n", r.stdout + r.stderr)

r = run(["answer", "parse", "no. move UP.. large\nRotate counter-clockwise small"])
check("parse rc", r.returncode == 0, r.stderr)
if r.returncode == 0:
    got = json.loads(r.stdout)
    check("parse", got == {"approve": False, "delta": [0.0, 0.0, 0.1, 0.01],
                           "clauses": ["Move up. Large.", "Rotate counterclockwise. Small."]}, r.stdout)
r = run(["answer", "parse", "No. Move up. Large.", "--large-step", "0.05"])
check("parse step", json.loads(r.stdout)["delta"] == [0.0, 0.0, 0.05, 0.0], r.stdout)
r = run(["answer", "parse", "No. Move up. Large. Move down. Small."])
check("parse reject", r.returncode == 1 and "two clauses on axis z" in r.stderr and r.stdout == "", r.stderr)
r = run(["answer", "parse", "No. Move forward. Small.", "--directions", "paper"])
check("parse disallowed", r.returncode == 1 and "not among the directions" in r.stderr, r.stderr)

r = run(["prompt", "--instruction", "Put the spoon on the towel", "--event", "open", "--no-examples"])
check("prompt", r.returncode == 0 and r.stdout.startswith("My task is to put the spoon on the towel. Should the "
                                                           "robot arm open its gripper") and "Example" not in r.stdout,
      r.stdout)
r = run(["prompt", "--instruction", "x", "--event", "grasp"])
check("prompt bad event", r.returncode != 0, r.stderr)

chunk = {"chunk": [[1, 0, 0, 0, 0, 0, 0], [2, 0, 0, 0, 0, 0, 1]]}
r = run(["fuse", "--method", "latest"], json.dumps(chunk) + "\n" + json.dumps(chunk) + "\n")
lines = [json.loads(x) for x in r.stdout.splitlines()]
check("fuse latest", lines == [{"t": 0, "action": [1.0, 0, 0, 0, 0, 0, 0]}, {"t": 1, "action": [1.0, 0, 0, 0, 0, 0, 0]}],
      r.stdout)
check("fuse key order", r.stdout.startswith('{"t":0,"action"'), r.stdout)
for bad, why in [('{"chunk": [[1,2,3]]}', "expected 7 numbers"), ("not json", "not valid JSON"),
                 ('{"chunks": []}', "field 'chunk'"), ('{"chunk": [[1,0,0,0,0,0,"a"]]}', "column 6"),
                 (json.dumps({"chunk": chunk["chunk"] * 2}), "4 rows, but the first line had 2")]:
    r = run(["fuse"], json.dumps(chunk) + "\n" + bad + "\n")
    check(f"fuse bad line {bad}", r.returncode == 1 and "stdin line 2" in r.stderr and why in r.stderr, r.stderr)
r = run(["fuse", "--method", "median"], "")
check("fuse bad method", r.returncode != 0 and "median" in r.stderr, r.stderr)
r = run(["fuse", "--beta", "1.0"], json.dumps(chunk) + "\n")
check("fuse bad beta", r.returncode != 0 and "beta" in r.stderr, r.stderr)

# Numeric options are checked where they are parsed: ranges by name, no nan or inf anywhere.
for args, why in [(["serve-supervisor", "--port", "70000"], "--port: '70000' is out of range"),
                  (["serve", "--port", "-1"], "--port: '-1' is out of range"),
                  (["gen-data", "--rlds", "x", "--out", "y", "--window", "-1"], "--window: '-1' is out of range"),
                  (["gen-data", "--rlds", "x", "--out", "y", "--delta-g", "nan"], "--delta-g: expected a finite number"),
                  (["sim", "record", "--out", "y", "--noise", "nan"], "--noise: expected a finite number"),
                  (["sim", "record", "--out", "y", "--size", "0"], "--size: '0' is out of range"),
                  (["sim", "record", "--out", "y", "--size", "-5"], "--size: '-5' is out of range"),
                  (["eval", "--out", "y", "--alpha", "inf"], "--alpha: expected a finite number"),
                  (["eval", "--out", "y", "--trials", "0"], "--trials: '0' is out of range"),
                  (["eval", "--out", "y", "--timeout", "0"], "--timeout: '0' is out of range"),
                  (["fuse", "--eps", "0"], "--eps: '0' is out of range"),
                  (["fuse", "--lambda", "-inf"], "--lambda: expected a finite number"),
                  (["eval", "--out", "y", "--hesitation-steps", "0"], "--hesitation-steps: '0' is out of range"),
                  (["eval", "--out", "y", "--hesitation-motion", "nan"], "--hesitation-motion: expected a finite"),
                  (["serve", "--hesitation-agreement", "2"], "--hesitation-agreement: '2' is out of range"),
                  (["serve", "--after-grasp-steps", "0"], "--after-grasp-steps: '0' is out of range"),
                  (["eval", "--out", "y", "--regrasp-open-steps", "0"], "--regrasp-open-steps: '0' is out of range"),
                  (["eval", "--out", "y", "--regrasp-lift", "nan"], "--regrasp-lift: expected a finite number"),
                  (["serve", "--regrasp-lift-steps", "-1"], "--regrasp-lift-steps: '-1' is out of range"),
                  (["serve", "--max-regrasps", "-1"], "--max-regrasps: '-1' is out of range"),
                  (["eval", "--policy", "expert", "--supervisor", "oracle", "--configs", "fpc+paper+regrasp", "--out",
                    "y"], "'fpc+paper+regrasp': regrasp (+regrasp, --regrasp) needs correction mode hold or still"),
                  (["eval", "--policy", "expert", "--supervisor", "oracle", "--configs", "fpc+commit",
                    "--correction-mode", "paper", "--out", "y"], "commit (+commit, --commit) needs correction mode"),
                  (["serve", "--regrasp", "--policy", "expert"], "add after-grasp to the triggers"),
                  (["eval", "--out", "y", "--triggers", "gripper,bogus"], "--triggers 'gripper,bogus'"),
                  (["eval", "--out", "y", "--triggers", "hesitation"], "must name gripper"),
                  (["serve", "--hesitation-rule", "calm"], "--hesitation-rule 'calm'")]:
    r = run(args, "")
    check(f"option check {' '.join(args)}", r.returncode != 0 and why in r.stderr, r.stderr)
# Finite inputs too large to fuse (1.7e308: their products overflow) are a clear error, never "null".
big = {"chunk": [[1.7e308, 0, 0, 0, 0, 0, 1]] * 2}
r = run(["fuse"], json.dumps(big) + "\n" + json.dumps(big) + "\n")
check("fuse 1.7e308", r.returncode == 1 and "null" not in r.stdout and "stdin line 1: the fused action is not finite"
      in r.stderr, r.stdout + r.stderr)

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("cli test: all checks passed")
