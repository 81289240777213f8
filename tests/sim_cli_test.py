#!/usr/bin/python3
"""`fpc sim render | record | failures` as a user runs them. Usage: sim_cli_test.py PATH_TO_FPC"""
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


def fpc(*args):
    return subprocess.run([FPC] + list(args), capture_output=True, text=True)


tmp = tempfile.mkdtemp(prefix="fpc_sim_cli_")
try:
    png = os.path.join(tmp, "scene.png")
    r = fpc("sim", "render", "--task", "drawer", "--seed", "4", "--out", png, "--size", "96")
    check("render", r.returncode == 0 and "open the drawer" in r.stdout, r.stderr)
    data = open(png, "rb").read() if os.path.exists(png) else b""
    check("render png", data[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(data[16:20], "big") == 96, len(data))
    r = fpc("sim", "render", "--task", "juggle", "--out", png)
    check("render bad task", r.returncode != 0 and "juggle" in r.stderr, r.stderr)

    out = os.path.join(tmp, "rec")
    r = fpc("sim", "record", "--task", "pick_place", "--episodes", "2", "--seed", "3", "--out", out, "--video",
            "--variant", "--noise", "0.002", "--size", "64")
    check("record", r.returncode == 0 and "pick_place" in r.stdout and "task success" in r.stdout, r.stdout + r.stderr)
    videos = sorted(os.listdir(os.path.join(out, "videos"))) if os.path.isdir(os.path.join(out, "videos")) else []
    check("videos", videos == ["ep000000_pick_place.mp4", "ep000001_pick_place.mp4"], videos)
    for v in videos:
        head = open(os.path.join(out, "videos", v), "rb").read(12)
        check(f"mp4 {v}", head[4:8] == b"ftyp", head)
    check("contact sheet", open(os.path.join(out, "contact_sheet.png"), "rb").read(4) == b"\x89PNG")
    summary = json.load(open(os.path.join(out, "fpc_sim_summary.json")))
    check("summary", summary["tasks"]["pick_place"]["episodes"] == 2, summary)
    info = json.load(open(os.path.join(out, "dataset_info.json")))
    check("dataset_info", info["splits"][0]["shardLengths"] == ["2"], info)
    r = fpc("inspect", out)
    check("inspect", r.returncode == 0 and "fpc_sim" in r.stdout and "4 keyframes" in r.stdout, r.stdout + r.stderr)
    r = fpc("gen-data", "--rlds", out, "--out", os.path.join(tmp, "vqa"), "--delta", "state", "--quiet")
    check("gen-data on sim data", r.returncode == 0, r.stderr)

    r = fpc("sim", "record", "--task", "all", "--episodes", "1", "--out", os.path.join(tmp, "bad"), "--perturb", "1:2")
    check("bad perturb", r.returncode != 0 and "perturb" in r.stderr, r.stderr)

    fo = os.path.join(tmp, "fail")
    r = fpc("sim", "failures", "--task", "stack", "--episodes", "3", "--out", fo)
    check("failures", r.returncode == 0 and "records" in r.stdout, r.stdout + r.stderr)
    lines = open(os.path.join(fo, "fpc_failure.jsonl")).read().splitlines() if r.returncode == 0 else []
    check("failures records", len(lines) == 6, len(lines))
    check("failures preview", os.path.exists(os.path.join(fo, "preview.svg")))

    # Failure data from the shipped policy's own rollouts: every keyframe it reaches, labelled by
    # physics (Yes) or the oracle's correction (No), the same records for any --jobs.
    policy = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "policy")
    outs = []
    for jobs in ("1", "2"):
        ro = os.path.join(tmp, "rollouts" + jobs)
        r = fpc("sim", "failures", "--policy", policy, "--task", "pick_place", "--episodes", "2", "--camera",
                "wrist", "--out", ro, "--jobs", jobs)
        check("rollout failures", r.returncode == 0 and "rollouts of" in r.stdout, r.stdout + r.stderr)
        outs.append(ro)
    lines = open(os.path.join(outs[0], "fpc_failure.jsonl")).read().splitlines()
    check("rollout failures: same records for 1 and 2 jobs",
          lines == open(os.path.join(outs[1], "fpc_failure.jsonl")).read().splitlines())
    stats = json.load(open(os.path.join(outs[0], "stats.json")))
    recs = [json.loads(x) for x in lines]
    check("rollout failures: a record per keyframe the policy reached", len(recs) == stats["keyframes"] >= 2 and
          stats["camera"] == "image_1" and stats["inputs"][0]["seed"] == 300000, stats)
    answers = [rec["messages"][1]["content"] for rec in recs]
    check("rollout failures: Yes or No with the oracle's correction",
          all(a == "Yes." or a.startswith("No.") for a in answers) and
          stats["answers_yes"] + stats["answers_no"] == len(recs), answers)
    img = open(os.path.join(outs[0], recs[0]["images"][0]), "rb").read()
    check("rollout failures: the wrist image as JPEG", img[:2] == b"\xff\xd8" and "_wrist.jpg" in recs[0]["images"][0],
          recs[0]["images"][0])
    r = fpc("sim", "failures", "--policy", os.path.join(tmp, "nowhere"), "--task", "drawer", "--out", outs[0])
    check("rollout failures: a missing policy", r.returncode != 0 and "nowhere" in r.stderr, r.stderr)
    # --label pose: the same rollouts (steered by physics), the records labelled by the pose rule in
    # x, y and z, Large corrections left out.
    rp = os.path.join(tmp, "rollouts_pose")
    r = fpc("sim", "failures", "--policy", policy, "--label", "pose", "--task", "pick_place", "--episodes", "2",
            "--camera", "wrist", "--out", rp, "--quiet")
    pstats = json.load(open(os.path.join(rp, "stats.json"))) if r.returncode == 0 else {}
    precs = [json.loads(x) for x in open(os.path.join(rp, "fpc_failure.jsonl"))] if r.returncode == 0 else []
    check("rollout failures --label pose: the same keyframes, Large ones left out",
          pstats.get("label") == "pose" and pstats.get("keyframes", 0) + pstats.get("dropped_large", 0) == len(recs) and
          [p["images"] for p in precs] == [q["images"] for q in recs if q["images"] in [p["images"] for p in precs]],
          r.stderr + str(pstats))
    def stats_ok(st, records):
        return st.get("keyframes") == len(records) and st.get("answers_yes", 0) + st.get("answers_no", 0) == len(records)
    def pose_ok(rec):
        a, d = rec["messages"][1]["content"], rec["meta"]["delta"]
        off = any(abs(v) > 0.01 for v in d[:3])
        return (a.startswith("No.") == off and "Rotate" not in a and "Large" not in a and
                all(abs(v) <= 0.1 for v in d[:3]))
    check("rollout failures --label pose: No exactly when x, y or z is off by more than 1 cm, no rotation",
          precs and all(pose_ok(p) for p in precs), [p["messages"][1]["content"] for p in precs])
    # --large: which keyframes with a Large correction are kept (stack, where the policy closes on
    # the block to stack on). drop (the default) is a subset of wrong-block, which is a subset of
    # keep; keep records every keyframe.
    by_large = {}
    for large in ("drop", "wrong-block", "keep"):
        rl = os.path.join(tmp, "rollouts_large_" + large)
        r = fpc("sim", "failures", "--policy", policy, "--label", "pose", "--large", large, "--task", "stack",
                "--episodes", "2", "--camera", "wrist", "--out", rl, "--quiet")
        lstats = json.load(open(os.path.join(rl, "stats.json"))) if r.returncode == 0 else {}
        lrecs = [json.loads(x) for x in open(os.path.join(rl, "fpc_failure.jsonl"))] if r.returncode == 0 else []
        by_large[large] = (lstats, [(q["images"][0], q["messages"][1]["content"]) for q in lrecs])
        check("rollout failures --large " + large, lstats.get("large") == large and stats_ok(lstats, lrecs), r.stderr)
    (drop_stats, drop), (wb_stats, wb), (keep_stats, keep) = by_large["drop"], by_large["wrong-block"], by_large["keep"]
    check("rollout failures --large: drop within wrong-block within keep",
          set(drop) <= set(wb) <= set(keep) and keep_stats.get("dropped_large") == 0 and
          len(keep) == len(drop) + drop_stats.get("dropped_large", -1) and
          len(wb) == len(drop) + sum("Large" in a for _, a in wb) and
          0 < wb_stats.get("wrong_block_no_records", -1) <= wb_stats.get("wrong_block_keyframes", -1),
          str(wb_stats) + str(keep_stats))
    check("rollout failures --large keep: Large corrections recorded", any("Large" in a for _, a in keep), keep)
    check("rollout failures --large drop: none", not any("Large" in a for _, a in drop), drop)
    # --steer: the rollouts go on with a learned supervisor's answers (DAgger's next iteration);
    # the labels stay the pose rule's.
    supervisor = os.path.join(os.path.dirname(policy), "supervisor")
    rs = os.path.join(tmp, "rollouts_steered")
    r = fpc("sim", "failures", "--policy", policy, "--label", "pose", "--steer", supervisor, "--task", "pick_place",
            "--episodes", "2", "--camera", "wrist", "--out", rs, "--quiet")
    sstats = json.load(open(os.path.join(rs, "stats.json"))) if r.returncode == 0 else {}
    srecs = [json.loads(x) for x in open(os.path.join(rs, "fpc_failure.jsonl"))] if r.returncode == 0 else []
    check("rollout failures --steer: steered by the supervisor, labelled by the pose rule",
          sstats.get("inputs", [{}])[0].get("steered_by") == supervisor and
          stats_ok(sstats, srecs) and srecs and all(pose_ok(p) for p in srecs), r.stderr + str(sstats))
    r = fpc("sim", "failures", "--policy", policy, "--steer", os.path.join(tmp, "no_supervisor"), "--task", "drawer",
            "--episodes", "1", "--out", rs)
    check("rollout failures --steer: a missing supervisor", r.returncode != 0 and "no_supervisor" in r.stderr, r.stderr)
    r = fpc("sim", "failures", "--policy", policy, "--steer", supervisor, "--task", "drawer", "--episodes", "1",
            "--out", rs)  # the third-person camera, the supervisor's is the wrist's
    check("rollout failures --steer: the supervisor's camera", r.returncode != 0 and "image_1" in r.stderr, r.stderr)
    r = fpc("sim", "failures", "--steer", supervisor, "--task", "drawer", "--out", rs)
    check("failures --steer without --policy", r.returncode != 0 and "--steer" in r.stderr, r.stderr)
    r = fpc("sim", "failures", "--task", "drawer", "--label", "pose", "--large", "keep", "--out", outs[0])
    check("failures --large without --policy", r.returncode != 0 and "--large" in r.stderr, r.stderr)
    # fpc's triggers in the rollouts: records at hesitation and after-grasp questions beside the
    # paper's keyframes, named in meta.trigger; after-grasp's labelled by physics (whether the grasp
    # holds) under --label pose too; regrasp steers the rollouts on.
    rt = os.path.join(tmp, "rollouts_triggers")
    r = fpc("sim", "failures", "--policy", policy, "--label", "pose", "--triggers", "gripper,hesitation,after-grasp",
            "--regrasp", "--task", "pick_place", "--episodes", "4", "--camera", "wrist", "--out", rt, "--quiet")
    tstats = json.load(open(os.path.join(rt, "stats.json"))) if r.returncode == 0 else {}
    trecs = [json.loads(x) for x in open(os.path.join(rt, "fpc_failure.jsonl"))] if r.returncode == 0 else []
    by = {}
    for q in trecs:
        by.setdefault(q["meta"].get("trigger", "gripper"), []).append(q["messages"][1]["content"])
    counted = {t: {"yes": sum(a == "Yes." for a in v), "no": sum(a != "Yes." for a in v)} for t, v in by.items()}
    check("rollout failures --triggers: records per trigger, counted in stats.json",
          stats_ok(tstats, trecs) and tstats.get("triggers") == ["gripper", "hesitation", "after-grasp"] and
          tstats.get("regrasp") is True and "after-grasp" in by and "gripper" in by and
          tstats.get("records_by_trigger") == counted and
          all(q["meta"]["event"] == "close" for q in trecs if q["meta"].get("trigger") == "after-grasp"),
          r.stderr + str(tstats))
    check("rollout failures --triggers: the paper's keyframes under the pose rule",
          r.returncode == 0 and any("trigger" not in q["meta"] for q in trecs) and
          all(pose_ok(q) for q in trecs if "trigger" not in q["meta"]), by.get("gripper"))
    r = fpc("sim", "failures", "--policy", policy, "--triggers", "gripper", "--regrasp", "--task", "pick_place",
            "--episodes", "1", "--out", os.path.join(tmp, "bad"))
    check("rollout failures --regrasp without after-grasp", r.returncode != 0 and "after-grasp" in r.stderr, r.stderr)
    r = fpc("sim", "failures", "--triggers", "gripper,after-grasp", "--task", "drawer", "--out", os.path.join(tmp, "bad"))
    check("failures --triggers without --policy", r.returncode != 0 and "--policy" in r.stderr, r.stderr)
    # eval-supervisor on them: balanced accuracy and ROC-AUC (from the embedded supervisor's
    # p_no, recomputed here from the answers file), per trigger, always-Yes at one half.
    ej = os.path.join(tmp, "eval_triggers.json")
    r = fpc("eval-supervisor", "--data", rt, "--out", ej)
    ev = json.load(open(ej)) if r.returncode == 0 else {}
    rows = [json.loads(x) for x in open(ej[:-5] + ".jsonl")] if r.returncode == 0 else []
    def auc(rows):
        no = [x["p_no"] for x in rows if x["reference"] != "Yes."]
        yes = [x["p_no"] for x in rows if x["reference"] == "Yes."]
        if not no or not yes:
            return None
        return sum((a > b) + 0.5 * (a == b) for a in no for b in yes) / (len(no) * len(yes))
    def bal(rows):
        no = [x for x in rows if x["reference"] != "Yes."]
        yes = [x for x in rows if x["reference"] == "Yes."]
        if not no or not yes:
            return None
        return (sum(x["yes_no_correct"] for x in no) / len(no) + sum(x["yes_no_correct"] for x in yes) / len(yes)) / 2
    def close(a, b):
        return (a is None and b is None) or (a is not None and b is not None and abs(a - b) < 1e-9)
    sup = ev.get("supervisor", {})
    per = ev.get("by_trigger", {})
    check("eval-supervisor: balanced accuracy and ROC-AUC, over all records and per trigger",
          r.returncode == 0 and len(rows) == len(trecs) and all(0 <= x["p_no"] <= 1 for x in rows) and
          close(sup.get("roc_auc"), auc(rows)) and close(sup.get("balanced_accuracy"), bal(rows)) and
          ev["always_yes"]["balanced_accuracy"] == 0.5 and sorted(per) == sorted(by) and
          all(per[t]["records"] == len(by[t]) and
              close(per[t]["supervisor"]["roc_auc"], auc([x for x in rows if x["trigger"] == t])) for t in per) and
          "balanced" in r.stdout and "roc-auc" in r.stdout and "after-grasp (" in r.stdout,
          r.stdout + r.stderr + str(ev.get("by_trigger")))
    r = fpc("sim", "failures", "--label", "outcome", "--task", "drawer", "--out", outs[0])
    check("failures: an unknown --label", r.returncode != 0 and "--label" in r.stderr, r.stderr)
    fp = os.path.join(tmp, "fail_pose")
    r = fpc("sim", "failures", "--task", "drawer", "--episodes", "2", "--label", "pose", "--out", fp, "--quiet")
    stats = json.load(open(os.path.join(fp, "stats.json"))) if r.returncode == 0 else {}
    check("failures --label pose", stats.get("label") == "pose" and stats.get("keyframes") == 4, r.stderr)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("sim CLI test: all checks passed")
