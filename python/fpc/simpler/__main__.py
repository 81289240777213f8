"""python -m fpc.simpler: fpc on SIMPLER's WidowX tasks (run on .venv-simpler's python:
scripts/setup.sh --simpler).

  python -m fpc.simpler expert --tasks all --episodes 0-23 --out out/simpler/expert [--through fpc] [--jobs 2]

runs the scripted expert (privileged state) in SimplerEnv's evaluation loop on each task's
episodes (its 24 object placements), alone (--through bare, the default: the expert's own
success) or as the chunk policy of fpc.Controller (--through fpc: fusion, triggers, safety; no
supervisor), and writes episodes.jsonl (a record an episode, resumed from
episodes.partial.jsonl), results.json, results.md (success per task with 95% intervals, what a
step costs) and results.png. Tasks on bridge_table_1_v1 stand on fpc's stand-in table (SIMPLER's
own table mesh is not here): every table says so.

  python -m fpc.simpler record --tasks all --demos 24 --seed 1000 --jobs 2 --out out/simpler/demos

records the expert's demos from object placements drawn (seeded) from the tasks' workspace, not
SimplerEnv's 24 episodes, and writes the successful ones as an RLDS dataset in the Bridge shard's
layout (bridge_simpler: image_0 at --size, state, action with gripper 1 open), which `fpc
gen-data --spec bridge` and `fpc train policy --data` read; OUT.partial holds the staged demos
while it runs (a rerun resumes) and is gone when OUT is complete.

  python -m fpc.simpler eval --policy out/simpler/policy_s0 --supervisor out/simpler/supervisor \
      --configs no-supervisor,fpc,latest,mean --episodes 0-23 --jobs 2 --out out/simpler/eval

runs the policy through fpc.Controller in SimplerEnv's loop, each configuration on the same
episodes (evaluate.py says what it writes).
"""
import argparse
import json
import os
import pathlib
import shutil
import sys
import time

import numpy as np

from fpc.libero.checks import parse_range
from fpc.libero.report import wilson

from .env import EPISODES, ON_TABLE, STAND_IN_BOUNDS, TASKS, SimplerError
from .loop import run_job
from .runs import parse_tasks, read_partial, run_resumable, write_atomic


def results_tables(records, through):
    lines = [f"The scripted expert on SIMPLER's WidowX tasks ({'alone' if through == 'bare' else 'through fpc.Controller, no supervisor'}; "
             "SimplerEnv's evaluation loop, 5 Hz, each task's step limit: 60, the eggplant's 120). Tasks marked * stand on fpc's stand-in table "
             f"(a box, top at {STAND_IN_BOUNDS[1][2]} m: SIMPLER's bridge_table_1_v1 mesh is not here), not on SIMPLER's scene.",
             "", "| task | success | % [95% CI] | s an episode | s a step |", "| --- | ---: | ---: | ---: | ---: |"]
    tasks = [t for t in TASKS if any(r["task"] == t for r in records)]
    for task in tasks + ["all"]:
        rs = [r for r in records if task in ("all", r["task"])]
        k, n = sum(r["success"] for r in rs), len(rs)
        lo, hi = wilson(k, n)
        ci = f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]" if n else "-"
        name = task if task == "all" else task + (" *" if task in ON_TABLE else "")
        sec = np.mean([r["seconds"] for r in rs])
        step = np.sum([r["seconds"] for r in rs]) / max(1, np.sum([r["steps"] for r in rs]))
        lines.append(f"| {name} | {k}/{n} | {ci} | {sec:.1f} | {step:.3f} |")
    return "\n".join(lines) + "\n"


def results_picture(records, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tasks = [t for t in TASKS if any(r["task"] == t for r in records)]
    rates, errs = [], [[], []]
    for t in tasks:
        rs = [r for r in records if r["task"] == t]
        k, n = sum(r["success"] for r in rs), len(rs)
        lo, hi = wilson(k, n)
        rates.append(100 * k / n)
        errs[0].append(100 * (k / n - lo))
        errs[1].append(100 * (hi - k / n))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar([t.replace("widowx_", "") + ("*" if t in ON_TABLE else "") for t in tasks], rates, yerr=errs, capsize=4)
    ax.set_ylabel("success, % (95% CI)")
    ax.set_ylim(0, 105)
    ax.set_title("scripted expert on SIMPLER WidowX (* stand-in table)")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def expert_command(args):
    tasks = parse_tasks(args.tasks)
    episodes = parse_range(args.episodes, EPISODES, "episodes", "python -m fpc.simpler")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "episodes.partial.jsonl"
    done = [r for r in read_partial(partial) if r.get("through") == args.through]
    have = {(r["task"], r["episode_id"]) for r in done}
    jobs = [(t, e, args.through) for t in tasks for e in episodes if (t, e) not in have]
    run_resumable(partial, done, jobs, run_job, args.jobs, "expert")
    wanted = {(t, e) for t in tasks for e in episodes}
    records = sorted([r for r in done if (r["task"], r["episode_id"]) in wanted],
                     key=lambda r: (TASKS.index(r["task"]), r["episode_id"]))
    table = results_tables(records, args.through)
    result = {"through": args.through, "tasks": tasks, "episodes": episodes, "stand_in": STAND_IN_BOUNDS,
              "success": {t: [r["success"] for r in records if r["task"] == t] for t in tasks},
              "made": time.strftime("%Y-%m-%d %H:%M:%S")}
    write_atomic(out / "results.md", table)
    write_atomic(out / "results.json", json.dumps(result, indent=1) + "\n")
    results_picture(records, out / "results.png")
    write_atomic(out / "episodes.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    partial.unlink()
    print(table, end="")
    return 0


def record_command(args):
    from .record import record_job, staging_dir, write_dataset
    tasks = parse_tasks(args.tasks)
    if args.demos < 1 or args.size < 16:
        raise SimplerError("--demos: at least 1; --size: at least 16")
    out = pathlib.Path(args.out)
    staging = staging_dir(out)
    staging.mkdir(parents=True, exist_ok=True)
    log = staging / "demos.partial.jsonl"
    done = [r for r in read_partial(log) if r.get("seed") == args.seed]
    have = {(r["task"], r["index"]) for r in done}
    jobs = [(t, i, args.seed, args.size, str(staging)) for t in tasks for i in range(args.demos) if (t, i) not in have]
    run_resumable(log, done, jobs, record_job, args.jobs, "record")
    records = sorted([r for r in done if r["task"] in tasks and r["index"] < args.demos],
                     key=lambda r: (TASKS.index(r["task"]), r["index"]))
    n = write_dataset(out, staging, records)
    # The staged demos of other tasks or counts (an earlier, wider run's) stay for a later run: the
    # staging folder goes only when nothing but this dataset's demos was in it.
    others = [r for r in done if r not in records]
    if others:
        from .record import stage_path
        for r in records:
            stage_path(staging, r["task"], r["index"]).unlink(missing_ok=True)
        write_atomic(log, "".join(json.dumps(r) + "\n" for r in others))
    else:
        shutil.rmtree(staging)
    lines = ["| task | demos | succeeded |", "| --- | ---: | ---: |"]
    for t in tasks:
        rs = [r for r in records if r["task"] == t]
        lines.append(f"| {t}{' *' if t in ON_TABLE else ''} | {len(rs)} | {sum(r['success'] for r in rs)} |")
    print("\n".join(lines) + f"\n{n} demos in {out} (* on fpc's stand-in table)")
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m fpc.simpler", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("expert", help="the scripted expert in SimplerEnv's loop, alone or through fpc.Controller")
    e.add_argument("--tasks", default="all", help=f"all, or a comma list of: {', '.join(TASKS)}")
    e.add_argument("--episodes", default=f"0-{EPISODES - 1}",
                   help=f"the episodes of each task (SimplerEnv's episode_id, 0-{EPISODES - 1}), e.g. 0-23 or 0,5")
    e.add_argument("--through", choices=("bare", "fpc"), default="bare",
                   help="bare: the expert alone (its success); fpc: as fpc.Controller's chunk policy, no supervisor")
    e.add_argument("--jobs", type=int, default=1, help="processes (an env each, about 700 MB)")
    e.add_argument("--out", required=True, help="the folder for episodes.jsonl, results.{json,md,png}")
    r = sub.add_parser("record", help="the expert's demos from drawn placements, as RLDS in Bridge's layout")
    r.add_argument("--tasks", default="all", help=f"all, or a comma list of: {', '.join(TASKS)}")
    r.add_argument("--demos", type=int, default=24, help="episodes a task (the successful ones are written)")
    r.add_argument("--seed", type=int, default=1000, help="draws the placements (SimplerEnv's 24 episodes stay the test)")
    r.add_argument("--size", type=int, default=256, help="the images' side, resized from 640 x 480 (Bridge's: 256)")
    r.add_argument("--jobs", type=int, default=1, help="processes (an env each, about 700 MB)")
    r.add_argument("--out", required=True, help="the RLDS dataset's folder (OUT.partial while it runs; resumes)")
    v = sub.add_parser("eval", help="a policy through fpc.Controller in SimplerEnv's loop, Table 7's configurations")
    v.add_argument("--policy", required=True, help="a model directory (fpc train policy), a served policy's URL, or expert")
    v.add_argument("--supervisor", default="", help="the embedded supervisor's model directory (fpc train supervisor)")
    v.add_argument("--configs", default="no-supervisor,fpc,latest,mean",
                   help="a comma list of: no-supervisor, fpc, latest, mean, latest-no-supervisor, mean-no-supervisor")
    v.add_argument("--tasks", default="all", help=f"all, or a comma list of: {', '.join(TASKS)}")
    v.add_argument("--episodes", default=f"0-{EPISODES - 1}", help="SimplerEnv's episodes of each task, e.g. 0-23")
    v.add_argument("--seed", type=int, default=0, help="the controller's seed (a policy's diffusion noise) + episode")
    v.add_argument("--jobs", type=int, default=1, help="processes (an env each, about 700 MB)")
    v.add_argument("--out", required=True, help="the folder for episodes.jsonl, results.{json,md,png} (resumes)")
    args = p.parse_args(argv)
    try:
        if args.command == "eval":
            from .evaluate import eval_command
            return eval_command(args)
        return expert_command(args) if args.command == "expert" else record_command(args)
    except SimplerError as err:
        print(f"python -m fpc.simpler: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
