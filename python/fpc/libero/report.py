"""What fpc.libero shows and writes of its results: progress on a terminal, expert.md (and `table`,
which writes it again), an eval's results.md, results.png, failures.png (taxonomy's) and results.json, and
the statistics in them (Wilson intervals, paired differences, the supervisor against the oracle, the step
costs).
"""
import json
import os
import pathlib
import sys
import time

import numpy as np

from .checks import BOOL, COUNT, INT, OBJECT, STRING, LiberoError, check_fields, list_of, read_json
from .settings import CONFIGS, SETTING_DEFAULTS, SETTING_PHRASES
from .taxonomy import failure_picture, failure_table


class Progress:
    """episodes/s and ETA on a terminal (stderr), nothing otherwise."""

    def __init__(self, what, total, tool="fpc.libero"):
        self.what, self.total, self.done, self.t0, self.tty = what, total, 0, time.time(), sys.stderr.isatty()
        self.tool = tool

    def step(self):
        self.done += 1
        if self.tty:
            rate = self.done / max(time.time() - self.t0, 1e-9)
            print(f"\r{self.tool} {self.what}: {self.done}/{self.total} episodes, {rate:.2f}/s, "
                  f"ETA {(self.total - self.done) / rate:.0f} s ", end="", file=sys.stderr, flush=True)
            if self.done == self.total:
                print(file=sys.stderr)


def wilson(k, n, z=1.96):
    """Wilson's 95% interval of k successes in n; (None, None) for n = 0 (no interval)."""
    if n == 0:
        return (None, None)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def write_table(result, out, inits):
    """expert.md: success per task with Wilson 95% intervals, and why each failure failed."""
    max_steps = result["max_steps"]
    lines = [f"Scripted expert on {result['suite']} (max {max_steps} steps, LIBERO's fixed init states {inits})", "",
             "| task | instruction | success | % [95% CI] | mean steps (successes) | failures |",
             "| ---: | --- | ---: | --- | ---: | --- |"]
    k_all = n_all = 0
    for t in result["tasks"]:
        eps = t["episodes"]
        k = sum(e["success"] for e in eps)
        k_all, n_all = k_all + k, n_all + len(eps)
        lo, hi = wilson(k, len(eps))
        steps = [e["steps"] for e in eps if e["success"]]
        reasons = {}
        for e in eps:
            if not e["success"]:
                reasons.setdefault(e["reason"], []).append(str(e["init"]))
        fails = "; ".join(f"init {','.join(v)}: {r}" for r, v in reasons.items())
        lines.append(f"| {t['task']} | {t['language']} | {k}/{len(eps)} | {100 * k / len(eps):.0f} "
                     f"[{max(0.0, 100 * lo):.0f}, {min(100.0, 100 * hi):.0f}] | "
                     f"{f'{np.mean(steps):.0f}' if steps else '-'} | {fails} |")
    lo, hi = wilson(k_all, n_all)
    lines.append(f"| all | | {k_all}/{n_all} | {100 * k_all / max(n_all, 1):.1f} [{max(0.0, 100 * lo):.1f}, "
                 f"{min(100.0, 100 * hi):.1f}] | | |")
    (out / "expert.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def table_command(args):
    """expert.md again from an expert run's expert.json."""
    d = pathlib.Path(args.dir)
    path = d / "expert.json"
    result = check_fields(read_json(path), str(path), {"suite": STRING, "max_steps": INT, "tasks": list_of(OBJECT)})
    for i, t in enumerate(result["tasks"]):
        check_fields(t, f"{path}: tasks[{i}]", {"task": COUNT, "language": STRING, "episodes": list_of(OBJECT)})
        for j, e in enumerate(t["episodes"]):
            check_fields(e, f"{path}: tasks[{i}].episodes[{j}]", {"init": COUNT, "success": BOOL, "steps": COUNT,
                                                                   "reason": STRING})
        if not t["episodes"]:
            raise LiberoError(f"{path}: tasks[{i}].episodes: expected at least one episode")
    inits = sorted({e["init"] for t in result["tasks"] for e in t["episodes"]})
    if not inits:
        raise LiberoError(f"{path}: no episodes")
    write_table(result, d, f"{inits[0]}-{inits[-1]}" if inits == list(range(inits[0], inits[-1] + 1)) else
                ",".join(map(str, inits)))
    return 0


def paired_difference(a, b, z=1.96):
    """Mean of a - b over pairs (successes as 0/1) with a normal 95% interval: (mean, lo, hi), the
    interval (None, None) for one pair and everything None for none (no interval, never NaN)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if len(d) == 0:
        return (None,) * 3
    m = float(d.mean())
    if len(d) == 1:
        return m, None, None
    h = float(z * d.std(ddof=1) / np.sqrt(len(d)))
    return m, m - h, m + h


def step_costs(episodes):
    """Mean ms per step of each part, over keyframe and other steps, and fpc's own share."""
    rows = {}
    for kind in ("other", "keyframe"):
        parts = {k: [] for k in ("physics", "render", "policy", "supervisor", "fpc", "step")}
        for ep in episodes:
            if "timing_ms" not in ep:  # an episode shared from its supervised twin: not timed itself
                continue
            tm = ep["timing_ms"]
            for i, key in enumerate(tm["keyframe"]):
                if key != (kind == "keyframe"):
                    continue
                own = tm["controller"][i] - tm["policy"][i] - tm["supervisor"][i]
                parts["physics"].append(tm["physics"][i])
                parts["render"].append(tm["render"][i])
                parts["policy"].append(tm["policy"][i])
                parts["supervisor"].append(tm["supervisor"][i])
                parts["fpc"].append(own)
                parts["step"].append(tm["physics"][i] + tm["render"][i] + tm["controller"][i])
        rows[kind] = {k: (float(np.mean(v)) if v else float("nan")) for k, v in parts.items()}
        rows[kind]["steps"] = len(parts["step"])
    return rows


def settings_text(result):
    """The loop's settings that are not the defaults (SETTING_DEFAULTS, correction mode hold), for
    results.md's first line: ', Small/Large steps 0.05/0.1 m, 3 settle steps', or ''."""
    r = {**SETTING_DEFAULTS, **result}
    text = ""
    if (r["small_step"], r["large_step"]) != (SETTING_DEFAULTS["small_step"], SETTING_DEFAULTS["large_step"]):
        text += f", Small/Large steps {r['small_step']:g}/{r['large_step']:g} m"
    for key, phrase in SETTING_PHRASES:
        if r[key] != SETTING_DEFAULTS[key]:
            text += ", " + phrase.format(r[key])
    return text


def eval_tables(result):
    """results.md: success per configuration and task with Wilson 95% intervals, each
    configuration's paired difference from no-supervisor, what failed (taxonomy.failure_table), and the
    step costs."""
    configs, tasks = result["configs"], result["tasks"]
    eps = result["episodes"]
    lines = [f"fpc on {result['suite']} ({len(result['inits'])} init states a task: {result['inits_text']}; "
             f"policy {result['policy']}, supervisor {result['supervisor']}, render {result['render_mode']} "
             f"{result['render']}, max {result['max_steps']} steps"
             f"{settings_text(result)})", "",
             "| task | " + " | ".join(configs) + " |", "| ---: |" + " ---: |" * len(configs)]
    for t in tasks:
        cells = []
        for c in configs:
            s = [e["success"] for e in eps if e["task"] == t["task"] and e["config"] == c]
            cells.append(f"{sum(s)}/{len(s)}")
        lines.append(f"| {t['task']} | " + " | ".join(cells) + " |")
    cells = []
    for c in configs:
        s = [e["success"] for e in eps if e["config"] == c]
        lo, hi = wilson(sum(s), len(s))
        cells.append(f"{100 * sum(s) / len(s):.1f} [{100 * lo:.1f}, {100 * hi:.1f}]" if s else "- (no episodes)")
    lines.append("| all, % [95% CI] | " + " | ".join(cells) + " |")
    base = "no-supervisor"

    def pair(e):  # the same policy (a merge's several seeds), task and init state
        return e.get("policy"), e["task"], e["init"]

    def base_of(c):  # a disturbed configuration is paired with the disturbed no-supervisor, when there is one
        disturbed = CONFIGS.get(c, (None, None, False))[2]
        return base + "+perturb" if disturbed and base + "+perturb" in configs else base

    def paired_line(c, against, of=""):  # c's success minus `against`'s, paired, as a line
        key = {pair(e): e["success"] for e in eps if e["config"] == against}
        pairs = [(e["success"], key[pair(e)]) for e in eps if e["config"] == c and pair(e) in key]
        m, lo, hi = paired_difference([p[0] for p in pairs], [p[1] for p in pairs])
        if m is None:
            return f"- {c}: no pairs (no episode of both on the same task and init state){of}"
        if lo is None:
            return f"- {c}: {100 * m:+.1f} (one pair: no interval){of}"
        return f"- {c}: {100 * m:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] over {len(pairs)} pairs{of}"

    if base in configs:
        lines += ["", f"Paired difference from {base} (same task and init state; a +perturb configuration from "
                  f"{base}+perturb where it ran), points [95% CI]:", ""]
        lines += [paired_line(c, base_of(c), "" if base_of(c) == base else f" (from {base_of(c)})")
                  for c in configs if c != base_of(c)]
    drops = [c for c in ("no-supervisor", "fpc", "fpc-oracle") if c in configs and c + "+perturb" in configs]
    if drops:  # the paper's disturbance experiment: how much the disturbance costs each
        lines += ["", "Drop under the motion disturbance (+perturb, "
                  f"{result.get('perturb', SETTING_DEFAULTS['perturb'])} m at each gripper change), the undisturbed "
                  "configuration's success minus the disturbed one's on the same task and init state, points [95% CI]:",
                  ""]
        lines += [paired_line(c, c + "+perturb") for c in drops]
    lines += failure_table(result)
    lines += ["", "Pictures: results.png (success per configuration, 95% intervals), failures.png (what failed, a "
              "stacked bar per configuration)."]
    for c in configs:
        n = sum(e["config"] == c for e in eps)
        reused = [e for e in eps if e["config"] == c and e.get("reused_from")]
        twins = [e["shared_from"] for e in eps if e["config"] == c and e.get("shared_from") and
                 not e.get("reused_from")]
        if twins:
            lines += ["", f"{len(twins)} of {n} {c} episodes are their twins' of {', '.join(sorted(set(twins)))} "
                      "(Yes at every keyframe: the same actions; not timed, not run again)"]
        if reused:
            # --reuse: episodes of another folder's run; a twin there was the twin of that folder's
            # supervised configuration, not of this one's
            there = [e["shared_from"] for e in reused if e.get("shared_from")]
            where = ", ".join(sorted({e["reused_from"] for e in reused}))
            lines += ["", f"{len(reused)} of {n} {c} episodes come from {where} (--reuse: that run's, as they were" +
                      (f"; {len(there)} of them were there the twins of {', '.join(sorted(set(there)))}, which said "
                       "Yes at every keyframe of that run)" if there else ")")]
    judged = [(c, judge_summary([e for e in eps if e["config"] == c])) for c in configs]
    judged = [(c, j) for c, j in judged if j["calls"]]
    if judged:
        rule = result.get("oracle_rule", SETTING_DEFAULTS["oracle_rule"])
        lines += ["", f"The supervisor against the oracle at the keyframes the policy reached (the oracle's {rule} "
                  "rule on the same scene):", "",
                  "| configuration | calls | Yes/No agree | oracle No caught | of them, the oracle's direction | "
                  "oracle Yes passed |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
        for c, j in judged:
            def pct(k, n):
                return f"{k}/{n} ({100 * k / n:.0f}%)" if n else "-"
            lines.append(f"| {c} | {j['calls']} | {pct(j['agree'], j['calls'])} | {pct(j['caught'], j['oracle_no'])} "
                         f"| {pct(j['same_direction'], j['caught'])} | {pct(j['passed'], j['oracle_yes'])} |")
    lines += ["", "Mean ms a step (this machine), over the steps of all episodes:", "",
              "| steps | n | render | physics | policy | supervisor | fpc (fusion, trigger, correction, safety) "
              "| step | fpc's share |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for c in configs:
        costs = step_costs([e for e in eps if e["config"] == c])
        for kind, r in costs.items():
            if r["steps"]:
                share = f"{100 * (r['fpc'] + r['supervisor']) / r['step']:.2f}%" if r["step"] else "-"
                render = "in physics" if result["render_mode"] == "libero" else f"{r['render']:.1f}"
                lines.append(f"| {c}, {kind} | {r['steps']} | {render} | {r['physics']:.1f} | "
                             f"{r['policy']:.1f} | {r['supervisor']:.1f} | {r['fpc']:.2f} | {r['step']:.1f} | "
                             f"{share} |")
    return "\n".join(lines) + "\n"


def eval_picture(result, path):
    """Success per configuration with its 95% interval, one bar each (results.png)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    configs, eps = result["configs"], result["episodes"]
    rates, errs = [], [[], []]
    for c in configs:
        s = [e["success"] for e in eps if e["config"] == c]
        p = sum(s) / max(len(s), 1)
        lo, hi = wilson(sum(s), len(s))
        rates.append(100 * p)
        errs[0].append(100 * (p - lo) if s else 0.0)  # no episodes: no bar, no interval
        errs[1].append(100 * (hi - p) if s else 0.0)
    fig, ax = plt.subplots(figsize=(1.4 * len(configs) + 2, 3.2))
    ax.bar(configs, rates, yerr=errs, capsize=4, color="#4c72b0")
    ax.set_ylim(0, 100)
    ax.set_ylabel("success, % (95% CI)")
    ax.set_title(f"{result['suite']}, {len(result['tasks'])} tasks x {len(result['inits'])} init states")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def judge_summary(episodes):
    """The supervisor's answers against the oracle's at the same keyframes: how often Yes/No agree,
    how many of the oracle's No it caught (and with the oracle's direction on every axis the
    oracle named), how many of the oracle's Yes it let through."""
    import fpc
    n = agree = oracle_no = caught = same_direction = oracle_yes = passed = 0
    for ep in episodes:
        for call, judged in zip(ep.get("calls", []), ep.get("oracle", [])):
            if call["kind"] not in ("yes", "no_correction", "no_bare"):
                continue
            said, truth = fpc.parse_answer(call["text"]), fpc.parse_answer(judged)
            n += 1
            agree += said.approve == truth.approve
            if truth.approve:
                oracle_yes += 1
                passed += said.approve
            else:
                oracle_no += 1
                caught += not said.approve
                same_direction += (not said.approve and all(said.axes.get(a, (0,))[0] == v[0]
                                                            for a, v in truth.axes.items()))
    return {"calls": n, "agree": agree, "oracle_no": oracle_no, "caught": caught, "same_direction": same_direction,
            "oracle_yes": oracle_yes, "passed": passed}


def write_results(result, out):
    """results.json, results.md, results.png and failures.png of an eval (or a merge), the JSON last."""
    table = eval_tables(result)
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(result))
    (out / "results.md").write_text(table)
    eval_picture(result, out / "results.png")
    failure_picture(result, out / "failures.png")
    os.replace(tmp, out / "results.json")
    print(table)


# LIBERO's suites and their tasks, for the summary's "6 of 10".
SUITE_TASKS = {"libero_spatial": 10, "libero_object": 10, "libero_goal": 10, "libero_10": 10, "libero_90": 90}
SUMMARY_CONFIGS = ("no-supervisor", "fpc", "latest", "mean")


def summary_rows(results):
    """The README's LIBERO table, one row an eval folder's results (dicts of results.json): the
    suite, its tasks, the policies (training seeds), each of SUMMARY_CONFIGS' success in % with its
    Wilson 95% interval (empty where the run has not that configuration) and FPC's paired difference
    from no-supervisor, in points, over its pairs."""
    lines = ["| suite | tasks | policies | init states | no supervisor | FPC | latest | mean | FPC's gain, points |",
             "| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in results:
        eps = r["episodes"]
        cells = []
        for c in SUMMARY_CONFIGS:
            s = [e["success"] for e in eps if e["config"] == c]
            lo, hi = wilson(sum(s), len(s))
            cells.append(f"{100 * sum(s) / len(s):.1f} [{100 * lo:.1f}, {100 * hi:.1f}]" if s else "")
        def pair(e):
            return e.get("policy", r["policy"]), e["task"], e["init"]
        base = {pair(e): e["success"] for e in eps if e["config"] == "no-supervisor"}
        pairs = [(e["success"], base[pair(e)]) for e in eps if e["config"] == "fpc" and pair(e) in base]
        m, lo, hi = paired_difference([p[0] for p in pairs], [p[1] for p in pairs])
        gain = ("" if m is None else f"{100 * m:+.1f} (one pair: no interval)" if lo is None else
                f"{100 * m:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] ({len(pairs)} pairs)")
        n_tasks, of = len(r["tasks"]), SUITE_TASKS.get(r["suite"])
        tasks = f"{n_tasks}" if of in (None, n_tasks) else f"{n_tasks} of {of}"
        policies = len({e.get("policy", r["policy"]) for e in eps})
        inits = r.get("inits_text") or ",".join(map(str, sorted({e["init"] for e in eps})))
        lines.append(f"| {r['suite']} | {tasks} | {policies} | {inits} | " + " | ".join(cells) +
                     f" | {gain} |")
    return "\n".join(lines) + "\n"


def summary_command(args):
    """The README's LIBERO table from eval (or merge) folders, on stdout and in --out when given."""
    from .merge import read_results
    results = []
    for d in args.dirs:
        path = pathlib.Path(d) / "results.json"
        if not path.is_file():
            raise LiberoError(f"{path}: no such file (an unfinished eval?)")
        results.append(read_results(path))
    table = summary_rows(results)
    if args.out:
        out = pathlib.Path(args.out)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(table)
        os.replace(tmp, out)
    print(table, end="")
    return 0
