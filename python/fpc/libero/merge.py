"""`merge`: one table from several eval folders (task splits of a run, or a run per policy seed),
every input read and checked before anything is written, and never written over an input.
"""
import os
import pathlib

from .checks import (COUNT, COUNTS, INT, LIST, OBJECT, STRING, STRINGS, LiberoError, check_fields, list_of,
                     make_out_dir, read_json)
from .episodes import check_episode
from .report import write_results
from .settings import SETTING_DEFAULTS, SETTING_TYPES, SUPERVISOR_SETTINGS


# What merge reads of an eval's results.json (eval_command's `result`): required, and read when there.
RESULT_FIELDS = {"suite": STRING, "configs": STRINGS, "tasks": list_of(OBJECT), "episodes": LIST, "policy": STRING,
                 "supervisor": STRING, "render_mode": STRING, "render": INT, "max_steps": INT}
RESULT_OPTIONAL = {"history": INT, "inits": COUNTS, "inits_text": STRING, "merged_from": STRINGS,
                   **{k: v for k, v in SETTING_TYPES.items() if k in SETTING_DEFAULTS}}


def read_results(path):
    """An eval folder's results.json, every field merge reads checked, its episodes too."""
    r = check_fields(read_json(path), str(path), RESULT_FIELDS, RESULT_OPTIONAL)
    if not r["configs"]:
        raise LiberoError(f"{path}: configs: expected at least one configuration")
    for i, t in enumerate(r["tasks"]):
        check_fields(t, f"{path}: tasks[{i}]", {"task": COUNT, "language": STRING})
    for i, e in enumerate(r["episodes"]):
        check_episode(e, f"{path}: episodes[{i}]")
    return r


def check_merge_out(out, dirs):
    """merge --out: never one of its inputs or a folder inside one (its results would be overwritten,
    or it would gain a folder), by their real paths, nor an eval folder of its own; an input inside
    --out is fine (task splits merged into the folder that holds them)."""
    real_out = os.path.realpath(out)
    for d in dirs:
        real = os.path.realpath(d)
        if real_out == real:
            raise LiberoError(f"--out {out} is the input {d}: merging there would overwrite its results.json; "
                              "use another --out")
        if real_out.startswith(real.rstrip(os.sep) + os.sep):
            raise LiberoError(f"--out {out} is inside the input {d}: use a folder outside the inputs")
    if os.path.lexists(out) and not os.path.isdir(out):
        raise LiberoError(f"--out {out}: exists and is not a folder")
    for name in ("run.json", "episodes.jsonl", "episodes.partial.jsonl"):
        if os.path.lexists(os.path.join(out, name)):
            raise LiberoError(f"--out {out} holds an eval run ({name}): merging there would overwrite its results; "
                              "use another --out")


def merge_command(args):
    """One table from several eval folders (task splits of a run, or one run per policy seed):
    their episodes together, paired within each policy; their settings other than the policy
    and the tasks must agree. Everything is read and checked before anything is written."""
    check_merge_out(args.out, args.dirs)
    results = []
    for d in args.dirs:
        path = pathlib.Path(d) / "results.json"
        if not path.exists():
            raise SystemExit(f"fpc.libero merge: {path}: no such file (an unfinished eval?)")
        results.append((path, read_results(path)))
    first_path, first = results[0]
    configs = [c for c in args.configs.split(",") if c] if args.configs else None
    if configs:  # only these configurations, each folder holding them all (seeds run with fewer ablations)
        for path, r in results:
            missing = [c for c in configs if c not in r["configs"]]
            if missing:
                raise SystemExit(f"fpc.libero merge: {path}: no {', '.join(missing)} (its configurations: "
                                 f"{', '.join(r['configs'])})")
        results = [(path, dict(r, configs=configs, episodes=[e for e in r["episodes"] if e["config"] in configs]))
                   for path, r in results]
        first = results[0][1]
    same = ("suite", "configs", "render_mode", "render", "max_steps", "history", "perturb") + SUPERVISOR_SETTINGS
    def setting(r, k):
        return r.get(k, SETTING_DEFAULTS.get(k))
    for path, r in results[1:]:
        for k in same:
            if setting(r, k) != setting(first, k):
                raise SystemExit(f"fpc.libero merge: {path}: {k} {setting(r, k)!r} differs from {first_path}'s "
                                 f"{setting(first, k)!r}")
    episodes, seen, tasks = [], set(), {}
    for path, r in results:
        for e in r["episodes"]:
            e.setdefault("policy", r["policy"])
            k = (e["policy"], e["config"], e["task"], e["init"])
            if k in seen:
                raise SystemExit(f"fpc.libero merge: {path}: episode {k} is in another folder too")
            seen.add(k)
            episodes.append(e)
        for t in r["tasks"]:
            tasks[t["task"]] = t
    if not episodes:
        raise LiberoError(f"no episodes in {', '.join(str(p) for p, _ in results)}: nothing to merge")
    policies = sorted({r["policy"] for _, r in results})
    inits = sorted({e["init"] for e in episodes})
    merged = dict(first, episodes=episodes, tasks=[tasks[k] for k in sorted(tasks)], inits=inits,
                  inits_text=f"{inits[0]}-{inits[-1]}" if inits == list(range(inits[0], inits[-1] + 1)) else
                  ",".join(map(str, inits)),
                  policy=policies[0] if len(policies) == 1 else f"{len(policies)} policies ({', '.join(policies)})",
                  merged_from=[str(p.parent) for p, _ in results])
    write_results(merged, make_out_dir(args.out))
    return 0
