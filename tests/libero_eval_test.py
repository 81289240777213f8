#!/usr/bin/env python3
"""fpc's own sweep path on real LIBERO (`python -m fpc.libero eval`: fpc.Controller choosing every
action of openpi's harness's episode), the demos it trains on, and the policy trained on them:

1. `record --render-mode fast` writes libero_spatial task 0's demo from init state 0, and the fast
   drawing is within a few levels of LIBERO's own renders of the same state, both cameras.
2. `fpc train policy --hdf5 DEMO` (the libero spec) trains on it: the actions are read in metres
   (LIBERO's OSC units times 0.05 m), the cameras through the spec's map (image_1 = eye_in_hand).
3. `eval --policy expert` runs fpc, no-supervisor, latest and mean paired on the same init state:
   the expert succeeds through dual-stream fusion without a supervisor; results.json, results.md,
   results.png and episodes.jsonl are written, with step costs for keyframe and other steps and
   no failure class for the expert's successes (the classes: libero_taxonomy_test); a
   rerun into the same folder keeps those episodes and runs only a new configuration; other
   settings into that folder are refused; `merge` makes one table of eval folders. Beside a
   supervised configuration that said Yes at every keyframe, no-supervisor's episode is its twin,
   taken from it (the same steps as when it runs), and results.md says so.
4. `eval --policy MODEL` runs the trained embedded policy for an episode (its policy time counted).
5. The LIBERO oracle: from the start pose its answer at a close says down (not with a tolerance
   wider than the miss); in the loop (`--configs fpc-oracle`, another Small step, lifted
   corrections, both named in results.md) it approves the expert's close and the episode
   succeeds, beside a no-supervisor episode taken from 3's folder (`--reuse`, which refuses a run of
   other settings than those only a supervisor reads); `failures` writes gen-data's output from the keyframes (a record each), refuses a finished output, and
   `fpc train supervisor` reads it, and says that records of one answer taught it nothing, as eval
   warns when it loads that supervisor.
6. The knob expert turns libero_goal's stove on, the push expert pushes its plate to the front of
   the stove and the drawer expert opens its middle drawer, by LIBERO's own check; the three tasks
   run in two processes (`--jobs 2`), the table in the tasks' order; on libero_10 (520 steps) a
   chain puts the bowl in the bottom drawer and closes it, and opening a hinged door (which the
   expert does not do; it closes them) is refused by name; `eval --jobs 2` gives the episodes
   `eval` gives in one process.
7. An episode's scene (the fixtures' places, drawn at reset from numpy's global RNG) is seeded
   from its task and init state, the same whatever drew from the RNG before.
Usage: libero_eval_test.py PATH_TO_FPC BUILD_DIR. Exit 77 (skipped) without LIBERO, 1 under CI."""
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

FPC, BUILD = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

peer_harness.use_peers(("libero.libero.benchmark", "robosuite", "h5py", "matplotlib"))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ["PYTHONPATH"] = os.path.join(BUILD, "python") + os.pathsep + os.environ.get("PYTHONPATH", "")
sys.path.insert(0, os.path.join(BUILD, "python"))
failures = []
# fpc's sim supervisor (the fpc module finds the shipped models/supervisor under that name), for the
# runs on libero_spatial that must not depend on a shipped LIBERO supervisor (the sim one is in every checkout)
SIM_SUPERVISOR = "models/supervisor"


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-3000:]}")


def libero(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "fpc.libero"] + [str(a) for a in args], capture_output=True,
                          text=True, timeout=timeout)


tmp = tempfile.mkdtemp(prefix="fpc_libero_eval_")
try:
    import h5py
    from fpc import libero as L
    from libero.libero import benchmark

    # 1. The fast drawing against LIBERO's own renders of the same state.
    suite = benchmark.get_benchmark_dict()["libero_spatial"]()
    init = suite.get_task_init_states(0)[0]
    # One after the other: robosuite makes its GL context current only when it creates it.
    images = {}
    for mode in ("libero", "fast"):
        env, _ = L.make_env(suite, 0, 128, mode)
        env.reset()
        env.set_init_state(init)
        for _ in range(3):
            obs, _, _, _ = env.step(L.DUMMY_ACTION)
        images[mode] = {k: obs[k].copy() for k in L.CAMERAS}
        env.close()
    a, b = images["fast"], images["libero"]
    diffs = [float(np.abs(a[k].astype(int) - b[k].astype(int)).mean()) for k in L.CAMERAS]
    check(f"render fast: both cameras within 6 of 255 of LIBERO's renders on average ({diffs})",
          len(diffs) == 2 and max(diffs) < 6.0 and a["agentview_image"].shape == (128, 128, 3), diffs)

    demos = os.path.join(tmp, "demos")
    r = libero("record", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--render", 128, "--render-mode",
               "fast", "--out", demos)
    files = [os.path.join(demos, f) for f in os.listdir(demos) if f.endswith("_demo.hdf5")] if r.returncode == 0 else []
    steps = 0
    if files:
        with h5py.File(files[0]) as f:
            steps = f["data/demo_0/actions"].shape[0]
            mode = f["data"].attrs["fpc_render_mode"]
            osc = np.abs(f["data/demo_0/actions"][()][:, :3]).max()
    check(f"record --render-mode fast: one demo ({steps} steps)", len(files) == 1 and steps > 50 and mode == "fast",
          r.stdout + r.stderr)

    # 2. The policy trained on it.
    model = os.path.join(tmp, "policy")
    if files:
        r = subprocess.run([FPC, "train", "policy", "--hdf5", files[0], "--out", model, "--steps", "30", "--batch",
                            "8", "--threads", "1"], capture_output=True, text=True, timeout=600)
        ok = r.returncode == 0 and os.path.isfile(os.path.join(model, "model.pt"))
        cfg = json.load(open(os.path.join(model, "config.json"))) if ok else {}
        stats = json.load(open(os.path.join(model, "dataset_statistics.json"))) if ok else {}
        text = json.dumps(stats)
        q = [abs(v) for v in stats[next(iter(stats))]["action"]["q99"][:3]] if stats else []
        check(f"train policy --hdf5: the LIBERO demo's actions in metres (q99 {q}, OSC max {osc:.2f} units)",
              ok and max(q) <= 0.05 + 1e-9 and max(q) > 0.005, r.stdout + r.stderr + text[:2000])
        check("train policy --hdf5: the cameras by fpc's names", cfg.get("train", {}).get("cameras") == ["image_1"] and
              cfg.get("train", {}).get("hdf5") == files, json.dumps(cfg)[:2000])

    missing = os.path.join(tmp, "no_such_demo.hdf5")
    r = subprocess.run([FPC, "train", "policy", "--hdf5", missing, "--out", os.path.join(tmp, "p2"), "--steps", "1"],
                       capture_output=True, text=True, timeout=120)
    check("train policy --hdf5 of a missing file: an error naming it", r.returncode != 0 and missing in r.stderr,
          r.stderr)

    # 3. The sweep path, paired configurations, with the expert as the policy.
    out = os.path.join(tmp, "eval")
    t0 = time.time()
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--supervisor", SIM_SUPERVISOR, "--configs", "fpc,no-supervisor,latest,mean", "--no-share", "--out", out)
    took = time.time() - t0
    res = json.load(open(os.path.join(out, "results.json"))) if r.returncode == 0 else {}
    eps = {e["config"]: e for e in res.get("episodes", [])}
    check(f"eval --policy expert: 4 configurations on init state 0 ({took:.0f} s): "
          f"{ {c: (e['success'], e['steps']) for c, e in eps.items()} }",
          r.returncode == 0 and sorted(eps) == ["fpc", "latest", "mean", "no-supervisor"], r.stdout + r.stderr)
    check("the expert succeeds through dual-stream fusion without a supervisor",
          eps.get("no-supervisor", {}).get("success") is True, json.dumps(eps.get("no-supervisor", {}))[:1000])
    fp = eps.get("fpc", {})
    check(f"fpc: the supervisor was asked at the keyframes ({fp.get('keyframes')} keyframes, "
          f"{len(fp.get('calls', []))} calls)", fp.get("keyframes", 0) >= 1 and len(fp.get("calls", [])) >= 1,
          json.dumps(fp)[:1000])
    md = open(os.path.join(out, "results.md")).read() if r.returncode == 0 else ""
    check("results.md: success, the paired difference, what failed and the step costs",
          "| all, % [95% CI] |" in md and "Paired difference from no-supervisor" in md and "fpc, keyframe" in md and
          "no-supervisor, other" in md and "| no-supervisor | 0/1 | 0 |" in md, md)
    check("each episode's failure class: none for a success, one for a failure (libero_taxonomy_test: the classes)",
          len(eps) == 4 and all("failure" in e and (e["failure"] is None) == e["success"] for e in eps.values()),
          {c: e.get("failure", "absent") for c, e in eps.items()})
    check("results.png and episodes.jsonl written, no partial log left",
          all(os.path.isfile(os.path.join(out, f)) for f in ("results.png", "episodes.jsonl")) and
          not os.path.exists(os.path.join(out, "episodes.partial.jsonl")), os.listdir(out) if r.returncode == 0 else "")
    # Shared twins: an oracle that says Yes at every keyframe (the pose rule with a 1 m tolerance)
    # changes no action, so no-supervisor's episode is taken from its episode, not run again; it is
    # the one run above in every step.
    shared = os.path.join(tmp, "eval_shared")
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--configs", "no-supervisor,fpc-oracle", "--oracle-tolerance", 1.0, "--out", shared)
    res_s = json.load(open(os.path.join(shared, "results.json"))) if r.returncode == 0 else {}
    eps_s = {e["config"]: e for e in res_s.get("episodes", [])}
    twin, ran = eps_s.get("no-supervisor", {}), eps.get("no-supervisor", {})
    fields = ("success", "steps", "keyframes", "corrections", "stopped")
    md_s = open(os.path.join(shared, "results.md")).read() if r.returncode == 0 else ""
    check(f"eval shares an all-Yes episode's twin: no-supervisor from fpc-oracle "
          f"({ {k: twin.get(k) for k in fields} }), as it ran", r.returncode == 0 and
          twin.get("shared_from") == "fpc-oracle" and len(eps_s.get("fpc-oracle", {}).get("calls", [])) >= 2 and
          all(twin.get(k) == ran.get(k) for k in fields) and "timing_ms" not in twin and
          "1 of 1 no-supervisor episodes are their twins' of fpc-oracle" in md_s, r.stdout + r.stderr + md_s)
    # The paper's motion disturbance (+perturb): at each gripper change, before the supervisor looks,
    # LIBERO's controller carries the hand 5 cm away in a random horizontal direction; the offsets
    # are the episode's own, the same under every configuration; the oracle, looking after the
    # disturbance, says No at the first close; results.md gives the drop.
    pt = os.path.join(tmp, "eval_perturb")
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--configs", "no-supervisor,no-supervisor+perturb,fpc-oracle+perturb", "--perturb", "0.05:0.05",
               "--out", pt)
    res_p = json.load(open(os.path.join(pt, "results.json"))) if r.returncode == 0 else {}
    eps_p = {e["config"]: e for e in res_p.get("episodes", [])}
    nd, od = eps_p.get("no-supervisor+perturb", {}), eps_p.get("fpc-oracle+perturb", {})
    offsets = nd.get("disturbance_offsets", [])
    n = min(len(offsets), len(od.get("disturbance_offsets", [])))
    md_p = open(os.path.join(pt, "results.md")).read() if r.returncode == 0 else ""
    check("eval +perturb: a disturbance at each gripper change, 5 cm, the same offsets under each configuration, "
          "the oracle shown the displaced hand",
          r.returncode == 0 and nd.get("disturbances", 0) >= 1 and nd["disturbances"] == nd["keyframes"] and
          len(offsets) == nd["disturbances"] and all(abs(math.hypot(*o) - 0.05) < 2e-4 for o in offsets) and
          n >= 1 and od["disturbance_offsets"][:n] == offsets[:n] and
          nd.get("disturbance_steps", 0) > 3 * nd["disturbances"] and "disturbances" not in eps_p["no-supervisor"] and
          od["calls"] and od["calls"][0]["kind"] == "no_correction" and res_p.get("perturb") == "0.05:0.05" and
          "Drop under the motion disturbance" in md_p and "(from no-supervisor+perturb)" in md_p,
          r.stdout + r.stderr + str({k: (e.get("disturbances"), e.get("disturbance_offsets"), e["keyframes"])
                                     for k, e in eps_p.items()}))
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--configs", "no-supervisor+perturb", "--perturb", "0.2:0.1", "--out", os.path.join(tmp, "bad_perturb"))
    check("eval --perturb out of range: refused before anything is written",
          r.returncode != 0 and "--perturb" in r.stderr and not os.path.exists(os.path.join(tmp, "bad_perturb")),
          r.stderr)
    t0 = time.time()
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--supervisor", SIM_SUPERVISOR, "--configs", "no-supervisor,latest-no-supervisor", "--out", out)
    res2 = json.load(open(os.path.join(out, "results.json"))) if r.returncode == 0 else {}
    eps2 = {e["config"]: e for e in res2.get("episodes", [])}
    check(f"a rerun keeps the episodes and runs only the new configuration ({time.time() - t0:.0f} s)",
          r.returncode == 0 and sorted(eps2) == ["latest-no-supervisor", "no-supervisor"] and
          eps2["no-supervisor"] == eps.get("no-supervisor") and
          len(open(os.path.join(out, "episodes.jsonl")).read().splitlines()) == 5, r.stdout + r.stderr)
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert", "--history", 2,
               "--configs", "no-supervisor", "--out", out)
    check("other settings into the same folder are refused, naming them",
          r.returncode != 0 and "history" in r.stderr and "another --out" in r.stderr, r.stdout + r.stderr)

    merged = os.path.join(tmp, "merged")
    r = libero("merge", "--out", merged, out)
    res3 = json.load(open(os.path.join(merged, "results.json"))) if r.returncode == 0 else {}
    r2 = libero("merge", "--out", merged + "2", out, out)
    check("merge: one folder's table again; the same episode from two folders is refused",
          r.returncode == 0 and res3.get("episodes") == res2.get("episodes") and r2.returncode != 0 and
          "in another folder too" in r2.stderr, r.stderr + r2.stderr)
    r = libero("merge", "--out", merged + "3", "--configs", "no-supervisor", out)
    res4 = json.load(open(os.path.join(merged + "3", "results.json"))) if r.returncode == 0 else {}
    r2 = libero("merge", "--out", merged + "4", "--configs", "no-supervisor,fpc", out)
    check("merge --configs: only those configurations' episodes; a folder without one is refused, naming it",
          r.returncode == 0 and res4.get("configs") == ["no-supervisor"] and
          res4.get("episodes") == [e for e in res2.get("episodes", []) if e["config"] == "no-supervisor"] and
          r2.returncode != 0 and "no fpc" in r2.stderr, r.stderr + r2.stderr)

    # 4. The trained policy in the loop.
    if os.path.isfile(os.path.join(model, "model.pt")):
        out2 = os.path.join(tmp, "eval_policy")
        r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", model,
                   "--configs", "no-supervisor", "--max-steps", 40, "--out", out2)
        res = json.load(open(os.path.join(out2, "results.json"))) if r.returncode == 0 else {}
        ep = (res.get("episodes") or [{}])[0]
        policy_ms = np.mean(ep.get("timing_ms", {}).get("policy", [0]))
        check(f"eval --policy MODEL: the trained policy runs an episode ({ep.get('steps')} steps, "
              f"{policy_ms:.1f} ms a policy call)", r.returncode == 0 and ep.get("steps", 0) >= 1 and policy_ms > 0,
              r.stdout + r.stderr)

    # 5. The oracle supervisor: its direction on a real scene, in the loop, and as a labeller.
    import fpc
    env, language = L.make_env(suite, 0, 0)
    env.reset()
    env.set_init_state(init)
    for _ in range(L.WAIT_STEPS):
        env.step(L.DUMMY_ACTION)
    goal = L.pick_place_goal(env)
    d = L.oracle_delta(env, goal, "close")
    answer = fpc.parse_answer(fpc.render_delta(float(d[0]), float(d[1]), float(d[2]), 0.0))
    nudged = fpc.correct(np.zeros(7), answer)
    check(f"oracle at the start: the hand is above the grasp point, the answer says down ({d.round(3).tolist()}, "
          f"{fpc.render_answer(answer)})", d[2] < -0.05 and not answer.approve and answer.axes.get("z", (0,))[0] == -1
          and nudged[2] < 0, fpc.render_answer(answer))
    loose, strict = L.LiberoOracle(tolerance=abs(float(d[2])) + 0.01), L.LiberoOracle()
    for o in (loose, strict):
        o.start(env)
    texts = [o(None, language, "close") for o in (loose, strict)]
    check(f"the oracle's tolerance: an axis off by less is not named ({texts})",
          "down" not in texts[0].lower() and "down" in texts[1].lower(), texts)
    # The outcome rule: the close tried ahead from the start pose (the hand 10 cm over the bowl)
    # fails, and the branch leaves the episode as it was: a step after it is the step without it.
    def sim_state():
        return np.concatenate([env.env.sim.data.qpos, env.env.sim.data.qvel, [env.env.timestep]])
    step = [0.3, -0.2, -0.4, 0.0, 0.0, 0.1, -1.0]
    before = L.SimSnapshot(env)
    env.step(step)
    plain = sim_state()
    before.restore()
    outcome = L.LiberoOracle(rule="outcome")
    outcome.start(env)
    text = outcome(None, language, "close")
    env.step(step)
    check(f"the outcome rule at the start: the close tried ahead fails ({text}), and the branch changes "
          f"nothing ({np.abs(sim_state() - plain).max():.1e})", outcome.branches == 1 and "down" in text.lower()
          and np.array_equal(sim_state(), plain), text)
    # Where the expert closes and opens, the grasp and the release tried ahead hold.
    expert = L.PickPlaceExpert(env, *goal)
    before.restore()
    obs = env.env._get_observations(force_update=True)
    held = {}
    for _ in range(160):
        if expert.phase in (2, 6) and expert.t_phase == 0 and expert.phase not in held:
            held[expert.phase] = L.branch_outcome(env, goal, "close" if expert.phase == 2 else "open")
        obs, _, done, _ = env.step(expert.act(obs).tolist())
        if done:
            break
    check(f"the outcome rule holds where the expert closes and opens ({held}; the expert succeeded: {done})",
          held == {2: True, 6: True} and done, held)
    env.close()
    out3 = os.path.join(tmp, "eval_oracle")
    # (another Small step, corrections over 2 steps and lifted; no-supervisor's episode taken from
    # the first eval folder: it asks no supervisor)
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--configs", "fpc-oracle,no-supervisor", "--small-step", 0.02, "--lift", 0.02, "--correction-steps", 2, "--reuse", out,
               "--out", out3)
    res = json.load(open(os.path.join(out3, "results.json"))) if r.returncode == 0 else {}
    eps = {e["config"]: e for e in res.get("episodes", [])}
    calls = eps.get("fpc-oracle", {}).get("calls", [])
    check(f"eval fpc-oracle: the oracle answers the expert's keyframes ({[c['text'] for c in calls]}) and it succeeds",
          r.returncode == 0 and len(calls) >= 2 and calls[0]["text"] == "Yes." and
          eps["fpc-oracle"]["success"] is True, r.stdout + r.stderr)
    header = open(os.path.join(out3, "results.md")).readline() if r.returncode == 0 else ""
    check(f"results.md names the settings that are not the defaults ({header.strip()})",
          "Small/Large steps 0.02/0.1 m" in header and "corrections over 2 steps" in header and
          "lifted 0.02 m a step at a close" in header,
          header)
    reused = dict(eps.get("no-supervisor", {}))
    md3 = open(os.path.join(out3, "results.md")).read() if r.returncode == 0 else ""
    check("eval --reuse: no-supervisor's episode comes from the other folder, as it was, and results.md says so",
          reused.pop("reused_from", None) == out and reused == eps2.get("no-supervisor") and
          f"1 of 1 no-supervisor episodes come from {out} (--reuse" in md3 and "twins' of" not in md3,
          json.dumps(reused)[:500] + md3)
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert", "--history", 2,
               "--configs", "no-supervisor", "--reuse", out, "--out", out3 + "_h2")
    check("eval --reuse of a run with another fusion history is refused, naming it",
          r.returncode != 0 and "--reuse" in r.stderr and "history" in r.stderr, r.stdout + r.stderr)
    fail = os.path.join(tmp, "failures")
    r = libero("failures", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--out", fail)
    st = json.load(open(os.path.join(fail, "stats.json"))) if r.returncode == 0 else {}
    lines = open(os.path.join(fail, "fpc_failure.jsonl")).read().splitlines() if r.returncode == 0 else []
    rec = json.loads(lines[0]) if lines else {}
    image = os.path.join(fail, rec.get("images", [""])[0]) if rec else ""
    check(f"failures --policy expert: gen-data's output, a record a keyframe ({st.get('keyframes')} records, "
          f"answers {st.get('answers')})", r.returncode == 0 and st.get("keyframes", 0) >= 2 and
          len(lines) == st["keyframes"] and st.get("rollouts_succeeded") == 1 and os.path.isfile(image) and
          "gripper" in json.dumps(rec).lower(), r.stdout + r.stderr + json.dumps(rec)[:1500])
    r = libero("failures", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--out", fail)
    check("failures into a finished output is refused", r.returncode != 0 and "another --out" in r.stderr, r.stderr)
    sup = os.path.join(tmp, "sup")
    r = subprocess.run([FPC, "train", "supervisor", "--data", fail, "--out", sup, "--steps", "3", "--batch", "2"],
                       capture_output=True, text=True, timeout=600)
    check("train supervisor reads the LIBERO records", r.returncode == 0 and
          os.path.isfile(os.path.join(sup, "config.json")), r.stdout + r.stderr)
    # Two records, both Yes: there is nothing to learn but that answer. train supervisor says so,
    # and eval warns when it loads the model.
    tr = json.load(open(os.path.join(sup, "train_result.json"))) if r.returncode == 0 else {}
    check("train supervisor: records of one answer have taught it nothing, and it says so",
          tr.get("learned") is False and tr.get("answers") == 1 and tr.get("frequency_loss") == 0 and
          "has not learned: every record answers Yes." in r.stderr, r.stderr + json.dumps(tr))
    r = libero("eval", "--suite", "libero_spatial", "--tasks", 0, "--inits", 0, "--policy", "expert",
               "--supervisor", sup, "--configs", "fpc", "--max-steps", 5, "--out", os.path.join(tmp, "eval_unlearned"))
    check("eval warns of a supervisor that has not learned", r.returncode == 0 and
          "has not learned" in r.stderr and sup in r.stderr, r.stdout + r.stderr)

    # 6. The knob, push and drawer experts: libero_goal's "turn on the stove", "push the plate to the
    #    front of the stove" and "open the middle drawer of the cabinet" by LIBERO's own success check.
    exp = os.path.join(tmp, "expert_goal")
    r = libero("expert", "--suite", "libero_goal", "--tasks", "0,5,7", "--inits", 0, "--jobs", 2, "--out", exp)
    res = json.load(open(os.path.join(exp, "expert.json"))) if r.returncode == 0 else {"tasks": []}
    eps = {t["task"]: t["episodes"][0] for t in res["tasks"]}
    check(f"expert: the stove knob turned on ({eps.get(7, {}).get('steps')} steps), the plate pushed "
          f"({eps.get(5, {}).get('steps')} steps), the middle drawer opened ({eps.get(0, {}).get('steps')} steps)",
          r.returncode == 0 and all(eps.get(t, {}).get("success") is True for t in (0, 5, 7)), r.stdout + r.stderr)
    check(f"expert --jobs 2: the tasks in their order ({[t['task'] for t in res['tasks']]})",
          [t["task"] for t in res["tasks"]] == [0, 5, 7], r.stdout + r.stderr)
    # A long task (libero_10, at its 520 steps): "put the black bowl in the bottom drawer of the cabinet
    # and close it" is a chain (the bowl into the open part of the drawer, then the drawer pushed
    # shut) that LIBERO's check passes.
    t0 = time.time()
    exp10 = os.path.join(tmp, "expert_libero_10")
    r = libero("expert", "--suite", "libero_10", "--tasks", 3, "--inits", 0, "--out", exp10)
    res = json.load(open(os.path.join(exp10, "expert.json"))) if r.returncode == 0 else {"tasks": []}
    eps = {t["task"]: t["episodes"][0] for t in res["tasks"]}
    check(f"expert on libero_10 ({time.time() - t0:.0f} s): the bowl in the drawer and the drawer closed "
          f"({eps.get(3, {}).get('steps')} of {res.get('max_steps')} steps)",
          r.returncode == 0 and res.get("max_steps") == 520 and eps.get(3, {}).get("success") is True,
          r.stdout + r.stderr)
    # A part of a goal the expert has no plan for (opening the microwave's hinged door: it closes
    # doors, it does not open them) is refused by name.
    from fpc.libero.articulated import articulation_expert
    env10, _ = L.make_env(L.load_suite("libero_10"), 9, 0)
    expert, why = articulation_expert(env10, ["open", "microwave_1"])
    closer, _ = articulation_expert(env10, ["close", "microwave_1"])
    env10.close()
    check(f"a hinged door: opening it refused by name ({why}), closing it planned ({type(closer).__name__})",
          expert is None and "hinged door" in why and closer is not None, why)
    # eval --jobs 2: the tasks dealt between two processes, the same episodes as one process runs.
    runs = {}
    for jobs in (2, 1):
        out_j = os.path.join(tmp, f"eval_jobs{jobs}")
        r = libero("eval", "--suite", "libero_spatial", "--tasks", "0,1", "--inits", 0, "--policy", "expert",
                   "--supervisor", SIM_SUPERVISOR, "--configs", "fpc,no-supervisor", "--jobs", jobs, "--out", out_j)
        got = json.load(open(os.path.join(out_j, "results.json"))) if r.returncode == 0 else {"episodes": []}
        runs[jobs] = {(e["config"], e["task"], e["init"]): (e["success"], e["steps"], e["keyframes"],
                                                             [c.get("text") for c in e.get("calls", [])])
                      for e in got["episodes"]}
        check(f"eval --jobs {jobs}: rc 0, 4 episodes", r.returncode == 0 and len(runs[jobs]) == 4,
              r.stdout[-1500:] + r.stderr[-3000:])
    check(f"eval --jobs 2 gives the episodes of one process ({runs[2]})", runs[2] and runs[2] == runs[1],
          f"{runs[2]} vs {runs[1]}")
    # 7. The scene of an episode: LIBERO's reset draws the fixtures' places from numpy's global RNG,
    #    which the init state does not hold; fpc seeds it per episode, so a task and init state
    #    give one scene whatever drew from the RNG before.
    env, _ = L.make_env(suite, 0, 0)

    def fixtures():
        e = env.env
        return np.array([e.sim.data.body_xpos[e.obj_body_id[n]] for n in sorted(e.fixtures_dict)])
    L.reset_scene(env, L.scene_seed(0, 1))
    first = fixtures()
    np.random.seed(123)
    np.random.uniform(size=17)  # what an earlier episode (or anything else) drew
    env.reset()
    unseeded = fixtures()
    L.reset_scene(env, L.scene_seed(0, 1))
    again = fixtures()
    env.close()
    check(f"a seeded scene is the same after other draws ({len(first)} fixtures; an unseeded reset moved them "
          f"{np.abs(unseeded - first).max() * 1000:.1f} mm)", len(first) > 0 and np.array_equal(first, again) and
          not np.array_equal(first, unseeded), (first, again, unseeded))
    # 8. The shipped LIBERO models: eval with neither --policy nor --supervisor runs the suite's
    #    models/libero/SUITE (run.json names them), and a suite fpc ships none for is refused,
    #    naming the suites that have one.
    shipped = L.shipped_suites()
    check(f"fpc ships LIBERO models ({shipped})", "libero_object" in shipped, shipped)
    out_s = os.path.join(tmp, "eval_shipped")
    r = libero("eval", "--suite", "libero_object", "--tasks", 0, "--inits", 0, "--configs", "fpc", "--max-steps", 20,
               "--out", out_s)
    run = json.load(open(os.path.join(out_s, "run.json"))) if r.returncode == 0 else {}
    check(f"eval's default models are the suite's shipped ones ({run.get('policy')}, {run.get('supervisor')})",
          r.returncode == 0 and run.get("policy", "").endswith(os.path.join("libero", "libero_object", "policy")) and
          run.get("supervisor", "").endswith(os.path.join("libero", "libero_object", "supervisor")),
          r.stdout[-1500:] + r.stderr[-3000:])
    r = libero("eval", "--suite", "libero_90", "--tasks", 0, "--inits", 0, "--configs", "no-supervisor",
               "--out", os.path.join(tmp, "eval_unshipped"))
    check("a suite with no shipped model is refused, naming those that have one",
          r.returncode == 1 and "ships no LIBERO policy for libero_90" in r.stderr and "libero_object" in r.stderr and
          not os.path.exists(os.path.join(tmp, "eval_unshipped")), r.stdout + r.stderr)
finally:
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
peer_harness.finish(failures, "libero_eval_test: all passed")
