#!/usr/bin/env python3
"""The failure taxonomy of `python -m fpc.libero eval` on real LIBERO episodes (libero_spatial task 0,
init state 0: put the black bowl on the plate), each class reached in real physics by the scripted
expert or a variant of it:

1. In the loop (run_controller_episode with a FailureTaxonomy): the expert's successful episode has no
   failure class, and its facts say it closed and held the bowl; cut short before it closes it is
   `never closed`; closing 10 cm over the bowl, `closed on nothing`; opening in mid-air over where it
   lifted the bowl, `wrong place`; cut short holding the bowl over the plate, `out of time, nearly
   met`; the expert's plan for the scene's other bowl, `wrong object`. The observer adds well under
   1 ms a step.
2. `eval` writes each episode's class in episodes.jsonl and results.json, a shared twin and a --reuse'd
   episode carry it; results.md has the "What failed" table and names failures.png, which is written.
3. An episode log from before the taxonomy (no failure fields) still resumes and merges, its episodes
   counted as not classified; a class that is not one is refused, naming the field.
Usage: libero_taxonomy_test.py PATH_TO_FPC BUILD_DIR. Exit 77 (skipped) without LIBERO, 1 under CI."""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

FPC, BUILD = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

peer_harness.use_peers(("libero.libero.benchmark", "robosuite", "matplotlib"))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ["PYTHONPATH"] = os.path.join(BUILD, "python") + os.pathsep + os.environ.get("PYTHONPATH", "")
sys.path.insert(0, os.path.join(BUILD, "python"))
failures = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def libero(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "fpc.libero"] + [str(a) for a in args], capture_output=True,
                          text=True, timeout=timeout)


def jsonl(path):
    return [json.loads(line) for line in open(path).read().splitlines() if line.strip()]


def without_taxonomy(e):
    return {k: v for k, v in e.items() if k not in ("failure", "failure_facts")}


tmp = tempfile.mkdtemp(prefix="fpc_libero_taxonomy_")
t_start = time.time()
try:
    import fpc
    from fpc import libero as L

    # 1. The classes in the loop, from the expert and variants of its plan (PickPlaceExpert._plan: above
    #    the grasp point, down, close, up 18 cm, over the plate, down, open, up).
    class PlanVariant(L.ExpertPolicy):
        """The expert as a chunk policy, its waypoints changed by `change` when it plans them."""

        def __init__(self, change=None):
            super().__init__()
            self.change = change

        def start(self, env):
            super().start(env)
            if self.change:
                plan = self.expert._plan
                self.expert._plan = lambda: self.change(plan())

    class OtherBowl(L.ExpertPolicy):
        """The expert's plan for the other black bowl of the scene: the wrong object, put on the plate."""

        def start(self, env):
            self.expert = L.PickPlaceExpert(env, "akita_black_bowl_2", "plate_1")

    def close_above(w):  # down to 10 cm over the grasp point only, and close there
        up = np.array([0.0, 0.0, 0.10])
        return [w[0], (w[1][0] + up, *w[1][1:]), (w[2][0] + up, *w[2][1:])] + w[3:]

    def open_mid_air(w):  # up with the bowl, then open there
        return w[:4] + [(w[3][0], -1, 1.0, 10)]

    suite = L.load_suite("libero_spatial")
    env, language = L.make_env(suite, 0, 0)
    init = suite.get_task_init_states(0)[0]
    got = {}
    for name, change, steps in (("expert", None, 220), ("cut short", None, 20), ("close above", close_above, 120),
                                ("open mid-air", open_mid_air, 120), ("cut over the plate", None, 110),
                                ("the other bowl", None, 150)):
        policy = OtherBowl() if name == "the other bowl" else PlanVariant(change)
        controller = fpc.Controller(policy, None, fusion="dual-stream", policy_cameras=[])
        ep = L.run_controller_episode(env, init, steps, controller, language, 0, [policy], L.scene_seed(0, 0),
                                      taxonomy=L.FailureTaxonomy())
        got[name] = ep
        print(f"     {name}: success {ep['success']}, {ep['steps']} steps, {ep['failure']}, {ep['failure_facts']}")
    env.close()
    facts = {k: v["failure_facts"] for k, v in got.items()}
    ok = got["expert"]
    check(f"the expert succeeds, failure null, and it closed and held the bowl ({facts['expert']})",
          ok["success"] and ok["failure"] is None and facts["expert"]["first_close_step"] is not None and
          facts["expert"]["held_steps"] > 20 and facts["expert"]["object"] == "akita_black_bowl_1" and
          facts["expert"]["slip_step"] is None, facts["expert"])
    check("the expert cut short before it closes: never closed",
          got["cut short"]["failure"] == "never closed" and facts["cut short"]["first_close_step"] is None,
          facts["cut short"])
    check("the expert closing 10 cm over the bowl: closed on nothing",
          got["close above"]["failure"] == "closed on nothing" and facts["close above"]["first_close_step"] and
          facts["close above"]["held_steps"] == 0 and facts["close above"]["held_other"] is None, facts["close above"])
    check(f"the expert opening in mid-air: wrong place (the bowl {facts['open mid-air']['goal_gap_m']} m from the "
          "plate's middle)", got["open mid-air"]["failure"] == "wrong place" and
          facts["open mid-air"]["placed_step"] is not None and facts["open mid-air"]["held_steps"] > 0 and
          not facts["open mid-air"]["nearly_met"], facts["open mid-air"])
    check("the expert cut short with the bowl held over the plate: out of time, nearly met",
          got["cut over the plate"]["failure"] == "out of time, nearly met" and
          facts["cut over the plate"]["held_at_end"] and facts["cut over the plate"]["goal_gap_m"] < 0.05,
          facts["cut over the plate"])
    check("the expert's plan for the other bowl: wrong object",
          got["the other bowl"]["failure"] == "wrong object" and
          facts["the other bowl"]["held_other"] == "akita_black_bowl_2" and facts["the other bowl"]["held_steps"] == 0,
          facts["the other bowl"])
    costs = {k: round(f["observe_ms"], 3) for k, f in facts.items()}
    check(f"the observer adds well under 1 ms a step (ms a step: {costs})", max(costs.values()) < 1.0, costs)

    # 2. eval's records: fpc-oracle with a 1 m tolerance says Yes to everything, so no-supervisor's episode
    #    is its twin; both cut short before the expert closes.
    base = ["eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert", "--max-steps", 20,
            "--oracle-tolerance", 1.0]
    out = os.path.join(tmp, "eval")
    r = libero(*base, "--configs", "fpc-oracle,no-supervisor", "--out", out)
    eps = {e["config"]: e for e in jsonl(os.path.join(out, "episodes.jsonl"))} if r.returncode == 0 else {}
    res = json.load(open(os.path.join(out, "results.json"))) if r.returncode == 0 else {"episodes": []}
    check("eval: each episode's class in episodes.jsonl and results.json, the shared twin's too",
          r.returncode == 0 and eps["fpc-oracle"]["failure"] == "never closed" and
          eps["no-supervisor"].get("shared_from") == "fpc-oracle" and
          eps["no-supervisor"]["failure"] == "never closed" and
          eps["no-supervisor"]["failure_facts"] == eps["fpc-oracle"]["failure_facts"] and
          [e["failure"] for e in res["episodes"]] == ["never closed"] * 2, r.stdout[-2000:] + r.stderr[-3000:])
    md = open(os.path.join(out, "results.md")).read() if r.returncode == 0 else ""
    check("results.md: the What failed table, a row per configuration, and failures.png named and written",
          "What failed" in md and "| configuration | failed | never closed | closed on nothing |" in md and
          "| fpc-oracle | 1/1 | 1 (100%) | 0 |" in md and "| no-supervisor | 1/1 | 1 (100%) | 0 |" in md and
          "not classified" not in md and "failures.png" in md and "The taxonomy's observer took" in md and
          os.path.getsize(os.path.join(out, "failures.png")) > 1000, md)
    reused = os.path.join(tmp, "eval_reused")
    r = libero(*base, "--configs", "no-supervisor", "--reuse", out, "--out", reused)
    rows = jsonl(os.path.join(reused, "episodes.jsonl")) if r.returncode == 0 else []
    check("eval --reuse: the reused episode carries its class",
          r.returncode == 0 and len(rows) == 1 and rows[0].get("reused_from") == out and
          rows[0]["failure"] == "never closed", r.stdout[-2000:] + r.stderr[-3000:])

    # 3. A log from before the taxonomy: the same folder, the fields taken out.
    old = os.path.join(tmp, "eval_old")
    shutil.copytree(out, old)
    with open(os.path.join(old, "episodes.jsonl"), "w") as f:
        f.write("".join(json.dumps(without_taxonomy(e)) + "\n" for e in eps.values()))
    old_res = dict(res, episodes=[without_taxonomy(e) for e in res["episodes"]])
    with open(os.path.join(old, "results.json"), "w") as f:
        json.dump(old_res, f)
    merged = os.path.join(tmp, "merged_old")
    r = libero("merge", "--out", merged, old)
    md = open(os.path.join(merged, "results.md")).read() if r.returncode == 0 else ""
    check("merge of results from before the taxonomy: its episodes counted as not classified",
          r.returncode == 0 and "| fpc-oracle | 1/1 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 1 (100%) |" in md and
          os.path.isfile(os.path.join(merged, "failures.png")), r.stderr[-3000:] + md)
    r = libero(*base, "--configs", "fpc-oracle,no-supervisor,latest-no-supervisor", "--out", old)
    rows = {e["config"]: e for e in jsonl(os.path.join(old, "episodes.jsonl"))} if r.returncode == 0 else {}
    md = open(os.path.join(old, "results.md")).read() if r.returncode == 0 else ""
    check("eval resumes a log from before the taxonomy: its episodes kept as they were, the new one classified",
          r.returncode == 0 and "failure" not in rows["fpc-oracle"] and "failure" not in rows["no-supervisor"] and
          rows["latest-no-supervisor"]["failure"] == "never closed" and "| no-supervisor | 1/1 |" in md and
          "| latest-no-supervisor | 1/1 | 1 (100%) |" in md and md.count("1 (100%) |\n") >= 2 and
          "not classified |" in md, r.stdout[-2000:] + r.stderr[-3000:] + md)
    bad = os.path.join(tmp, "eval_bad")
    os.makedirs(bad)
    with open(os.path.join(bad, "results.json"), "w") as f:
        json.dump(dict(res, episodes=[dict(res["episodes"][0], failure="slipped")]), f)
    r = libero("merge", "--out", os.path.join(tmp, "merged_bad"), bad)
    check("merge refuses a class that is not one, naming the field",
          r.returncode == 1 and "episodes[0]: failure: expected one of never closed" in r.stderr, r.stderr[-3000:])
finally:
    shutil.rmtree(tmp, ignore_errors=True)
print(f"     ({time.time() - t_start:.0f} s)")
peer_harness.finish(failures, "libero_taxonomy_test: all passed")
