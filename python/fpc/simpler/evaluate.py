"""python -m fpc.simpler eval: a policy (a model directory, a served policy's URL, or the scripted
expert) in SimplerEnv's evaluation loop through fpc.Controller, each configuration of the paper's
Table 7 that fpc has (no supervisor, FPC, latest and mean fusion) on the same episodes, paired: the
records, the table (success per task and configuration with 95% intervals, each configuration's
paired difference from no supervisor) and its picture.
"""
import json
import os
import pathlib
import time

import numpy as np

from fpc.libero.checks import parse_range
from fpc.libero.report import paired_difference, wilson

from .env import EPISODES, ON_TABLE, STAND_IN_BOUNDS, TASKS, SimplerError
from .runs import parse_tasks, read_partial, run_resumable, write_atomic

# (fusion, supervised): the configurations of fpc.libero's table that need no LIBERO oracle.
CONFIGS = {"no-supervisor": ("dual-stream", False), "fpc": ("dual-stream", True), "latest": ("latest", True),
           "mean": ("mean", True), "latest-no-supervisor": ("latest", False), "mean-no-supervisor": ("mean", False)}


def eval_job(job):
    """One episode: (task, episode_id, config, policy, supervisor, seed) -> its record."""
    import fpc
    from .loop import ExpertPolicy, FpcInference, _task_env, run_episode
    task, episode_id, config, policy, supervisor, seed = job
    fusion, supervised = CONFIGS[config]
    sup = fpc.Supervisor.embedded(supervisor) if supervised else None
    expert = ExpertPolicy() if policy == "expert" else None
    # SIMPLER's WidowX has one camera, the third view: the policy's and the supervisor's
    controller = fpc.Controller(expert if expert else policy, sup, fusion=fusion, policy_cameras=["image_0"],
                                supervisor_camera="image_0")
    model = FpcInference(controller, seed=seed + episode_id, expert=expert)
    record, _, _ = run_episode(_task_env(task), model, episode_id)
    record.update({"task": task, "config": config, "stand_in": task in ON_TABLE})
    return record


def eval_table(records, configs, args):
    tasks = [t for t in TASKS if any(r["task"] == t for r in records)]
    lines = [f"fpc in SimplerEnv's evaluation loop (policy {args.policy}, supervisor {args.supervisor}; 5 Hz, each task's step limit: 60, the eggplant's 120, "
             f"episodes {args.episodes}). Tasks marked * stand on fpc's stand-in table (a box, top at "
             f"{STAND_IN_BOUNDS[1][2]} m: SIMPLER's bridge_table_1_v1 mesh is not here), not on SIMPLER's scene.", "",
             "| task | " + " | ".join(configs) + " |", "| --- |" + " ---: |" * len(configs)]
    by = {(r["task"], r["config"], r["episode_id"]): r for r in records}
    for task in tasks + ["all"]:
        cells = []
        for c in configs:
            rs = [r for r in records if r["config"] == c and task in ("all", r["task"])]
            k, n = sum(r["success"] for r in rs), len(rs)
            lo, hi = wilson(k, n)
            cells.append(f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]" if n else "")
        name = task if task == "all" else task + (" *" if task in ON_TABLE else "")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if "no-supervisor" in configs and len(configs) > 1:
        lines += ["", "Paired difference from no-supervisor (same task and episode), points [95% CI]:", ""]
        for c in configs:
            if c == "no-supervisor":
                continue
            pairs = [(by[k]["success"], by[(k[0], "no-supervisor", k[2])]["success"]) for k in by
                     if k[1] == c and (k[0], "no-supervisor", k[2]) in by]
            m, lo, hi = paired_difference([a for a, _ in pairs], [b for _, b in pairs])
            if m is None:
                lines.append(f"- {c}: no pairs")
            elif lo is None:
                lines.append(f"- {c}: {100 * m:+.1f} over 1 pair (too few for an interval)")
            else:
                lines.append(f"- {c}: {100 * m:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] over {len(pairs)} pairs")
    grasp = [f"{c} {100 * np.mean([r.get('grasp', False) for r in records if r['config'] == c]):.1f}%" for c in configs]
    lines += ["", "Grasp success (SimplerEnv's: the source held 5 steps running), all tasks: " + ", ".join(grasp)]
    calls = {c: np.mean([len(r.get("calls", [])) for r in records if r["config"] == c] or [0]) for c in configs}
    lines += ["", "Supervisor calls an episode: " + ", ".join(f"{c} {v:.2f}" for c, v in calls.items()),
              "Mean ms a step (this machine): " + "; ".join(
                  f"{c}: env {_mean_ms(records, c, 'env'):.0f}, policy {_mean_ms(records, c, 'policy'):.1f}, "
                  f"supervisor {_mean_ms(records, c, 'supervisor'):.1f}, fpc's own "
                  f"{_mean_ms(records, c, 'controller') - _mean_ms(records, c, 'policy') - _mean_ms(records, c, 'supervisor'):.2f}"
                  for c in configs),
              "Seconds an episode: " + ", ".join(
                  f"{c} {np.mean([r['seconds'] for r in records if r['config'] == c]):.1f}" for c in configs)]
    return "\n".join(lines) + "\n"


def _mean_ms(records, config, part):
    return float(np.mean([r.get("step_ms", {}).get(part, 0.0) for r in records if r["config"] == config] or [0.0]))


def eval_picture(records, configs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tasks = [t for t in TASKS if any(r["task"] == t for r in records)]
    fig, ax = plt.subplots(figsize=(8, 3.4))
    width = 0.8 / max(1, len(configs))
    for j, c in enumerate(configs):
        rates, errs = [], [[], []]
        for t in tasks:
            rs = [r for r in records if r["task"] == t and r["config"] == c]
            k, n = sum(r["success"] for r in rs), len(rs)
            lo, hi = wilson(k, n) if n else (0, 0)
            p = k / n if n else 0
            rates.append(100 * p)
            errs[0].append(100 * (p - lo))
            errs[1].append(100 * (hi - p))
        ax.bar(np.arange(len(tasks)) + j * width, rates, width, yerr=errs, capsize=3, label=c)
    ax.set_xticks(np.arange(len(tasks)) + width * (len(configs) - 1) / 2)
    ax.set_xticklabels([t.replace("widowx_", "") + ("*" if t in ON_TABLE else "") for t in tasks])
    ax.set_ylabel("success, % (95% CI)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    ax.set_title("fpc on SIMPLER WidowX (* stand-in table)")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def eval_command(args):
    tasks = parse_tasks(args.tasks)
    configs = args.configs.split(",")
    for c in configs:
        if c not in CONFIGS:
            raise SimplerError(f"--configs: unknown configuration '{c}' (fpc.simpler's: {', '.join(CONFIGS)})")
    if args.policy != "expert" and "://" not in args.policy and not os.path.isfile(os.path.join(args.policy,
                                                                                                "model.pt")):
        raise SimplerError(f"--policy {args.policy}: no model.pt there (a model directory, a served policy's URL, "
                           "or expert)")
    if any(CONFIGS[c][1] for c in configs) and not os.path.isfile(os.path.join(args.supervisor, "model.pt")):
        raise SimplerError(f"--supervisor {args.supervisor}: no model.pt there (fpc train supervisor makes one)")
    episodes = parse_range(args.episodes, EPISODES, "episodes", "python -m fpc.simpler")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "episodes.partial.jsonl"
    run = {"policy": args.policy, "supervisor": args.supervisor, "seed": args.seed}
    done = [r for r in read_partial(partial) if r.get("run") == run]
    have = {(r["task"], r["config"], r["episode_id"]) for r in done}
    jobs = [(t, e, c, args.policy, args.supervisor, args.seed) for t in tasks for e in episodes for c in configs
            if (t, c, e) not in have]
    run_resumable(partial, done, jobs, eval_job, args.jobs, "eval", tag={"run": run})
    wanted = {(t, c, e) for t in tasks for c in configs for e in episodes}
    records = sorted([r for r in done if (r["task"], r["config"], r["episode_id"]) in wanted],
                     key=lambda r: (TASKS.index(r["task"]), r["episode_id"], configs.index(r["config"])))
    table = eval_table(records, configs, args)
    write_atomic(out / "results.md", table)
    write_atomic(out / "results.json", json.dumps({"run": run, "tasks": tasks, "configs": configs,
                                                   "episodes": episodes, "made": time.strftime("%Y-%m-%d %H:%M:%S")},
                                                  indent=1) + "\n")
    eval_picture(records, configs, out / "results.png")
    write_atomic(out / "episodes.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    partial.unlink()
    print(table, end="")
    return 0
