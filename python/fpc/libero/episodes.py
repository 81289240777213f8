"""An eval's episode records: every field fpc.libero reads checked when it reads them back (the
logs a run resumes from, a results.json), the episodes --reuse takes from another folder, and the
twins an unsupervised configuration shares with a supervised one that said Yes at every keyframe.
"""
import os

from .checks import (BOOL, BOOLS, COUNT, NUMBER, NUMBERS, OBJECT, STRING, STRINGS, LiberoError, check_fields,
                     first_line, list_of, parse_json, read_text)
from .settings import CONFIGS, SUPERVISOR_SETTINGS, run_settings
from .taxonomy import EPISODE_FIELDS as FAILURE_FIELDS
from .taxonomy import FACT_FIELDS


# What every episode record of an eval has had (run_controller_episode's, and config, task, init),
# and what some have.
EPISODE_FIELDS = {"config": STRING, "task": COUNT, "init": COUNT, "success": BOOL, "steps": COUNT,
                  "keyframes": COUNT, "corrections": COUNT, "supervisor_failures": COUNT, "policy_failures": COUNT,
                  "stopped": BOOL, "calls": list_of(OBJECT)}
# (failure and failure_facts: the taxonomy's, in the episodes of runs since it was made; an episode
# of an older log has neither, and counts as not classified.)
EPISODE_OPTIONAL = {"policy": STRING, "shared_from": STRING, "reused_from": STRING, "oracle": STRINGS,
                    "oracle_ms": NUMBER, "render_ms_reset": NUMBER, "timing_ms": OBJECT, "regrasps": COUNT,
                    "commits": COUNT, "unasked_closes": COUNT, "disturbances": COUNT, "disturbance_offsets": list_of(NUMBERS),
                    "disturbance_steps": COUNT, **FAILURE_FIELDS}
CALL_FIELDS = {"kind": STRING, "text": STRING}
CALL_OPTIONAL = {"step": COUNT, "event": STRING}
TIMING_FIELDS = {"physics": NUMBERS, "render": NUMBERS, "controller": NUMBERS, "policy": NUMBERS,
                 "supervisor": NUMBERS, "keyframe": BOOLS}
JUDGED_KINDS = ("yes", "no_correction", "no_bare")  # the calls judge_summary compares with the oracle's


def check_episode(e, where):
    """An episode record read from a file (eval's logs, a results.json), each field that fpc.libero
    reads checked; raises LiberoError naming `where` and the field."""
    check_fields(e, where, EPISODE_FIELDS, EPISODE_OPTIONAL)
    for i, call in enumerate(e["calls"]):
        check_fields(call, f"{where}: calls[{i}]", CALL_FIELDS, CALL_OPTIONAL)
    if "timing_ms" in e:
        tm = check_fields(e["timing_ms"], f"{where}: timing_ms", TIMING_FIELDS)
        lengths = {k: len(tm[k]) for k in TIMING_FIELDS}
        if len(set(lengths.values())) > 1:
            raise LiberoError(f"{where}: timing_ms: expected lists of one length, a value a step "
                              f"(lengths {', '.join(f'{k} {n}' for k, n in lengths.items())})")
    if ("failure" in e) != ("failure_facts" in e):
        raise LiberoError(f"{where}: {'failure' if 'failure' in e else 'failure_facts'} without "
                          f"{'failure_facts' if 'failure' in e else 'failure'} (the taxonomy writes both)")
    if "failure" in e:
        check_fields(e["failure_facts"], f"{where}: failure_facts", FACT_FIELDS)
        if e["success"] != (e["failure"] is None):
            raise LiberoError(f"{where}: failure: {e['failure']!r} in an episode of success {e['success']} "
                              "(expected null for a success, a class for a failure)")
    if e.get("oracle"):  # the answers judge_summary reads: the oracle's, and the supervisor's beside them
        import fpc
        texts = [(f"oracle[{i}]", t) for i, t in enumerate(e["oracle"])]
        texts += [(f"calls[{i}].text", c["text"]) for i, c in enumerate(e["calls"]) if c["kind"] in JUDGED_KINDS]
        for field, text in texts:
            try:
                fpc.parse_answer(text)
            except ValueError as err:
                raise LiberoError(f"{where}: {field}: not a supervisor's answer ({first_line(err)})") from None
    return e


def read_episode_log(path, cut_last_ok=False):
    """The episode records of an eval folder's episodes.jsonl (or, cut_last_ok, of an interrupted
    run's episodes.partial.jsonl, whose last line may be cut short: that episode runs again), each
    checked (check_episode), and the number of the line cut short (None: none)."""
    lines = read_text(path).splitlines() if os.path.lexists(path) else []
    records, cut = [], None
    for n, line in enumerate(lines):
        if line.strip():
            where = f"{path} line {n + 1}"
            try:
                e = parse_json(line, where, whole_file=False)
            except LiberoError:
                if cut_last_ok and n == len(lines) - 1 and line.lstrip().startswith("{"):
                    cut = n + 1
                    continue
                raise
            records.append(check_episode(e, where))
    return records, cut


def episode_log(path, cut_last_ok=False):
    """read_episode_log's records."""
    return read_episode_log(path, cut_last_ok)[0]


def reused_episodes(folder, settings, configs):
    """The episodes of `configs` that ask no supervisor from another eval folder (eval --reuse),
    whose settings may differ from this run's only in SUPERVISOR_SETTINGS."""
    run_file = folder / "run.json"
    if not run_file.exists():
        raise SystemExit(f"fpc.libero eval: --reuse {folder}: no run.json (not an eval folder)")
    theirs = run_settings(run_file)
    changed = sorted(k for k in settings if k not in SUPERVISOR_SETTINGS and theirs.get(k) != settings[k])
    if changed:
        raise SystemExit(f"fpc.libero eval: --reuse {folder}: its run has other settings "
                         f"({', '.join(f'{k} {theirs.get(k)!r}, here {settings[k]!r}' for k in changed)})")
    path = folder / "episodes.jsonl"
    if not path.exists():
        raise SystemExit(f"fpc.libero eval: --reuse {path}: no such file (an unfinished eval?)")
    unsupervised = {c for c in configs if CONFIGS[c][1] is False}
    return [dict(e, reused_from=str(folder)) for e in episode_log(path) if e["config"] in unsupervised]


def all_yes(ep):
    """Whether a supervised episode went as its unsupervised twin would: every keyframe answered
    Yes, nothing corrected, held or stopped (the supervisor changes no action then)."""
    return (ep["corrections"] == 0 and ep["supervisor_failures"] == 0 and
            ep["policy_failures"] == 0 and not ep["stopped"] and all(c["kind"] == "yes" for c in ep["calls"]))


def shared_episode(c, source, ep):
    """The unsupervised configuration c's episode taken from `source`'s all-Yes episode `ep` (eval
    shares them): the same steps and outcome, no supervisor calls; its timings were not measured
    for c, so the step costs leave it out."""
    out = {k: v for k, v in ep.items() if k not in ("oracle", "oracle_ms", "timing_ms", "render_ms_reset")}
    out.update({"config": c, "calls": [], "shared_from": source})
    return out


def can_share(policy):
    """Whether a policy's episodes are the same for the same seed and scene: the expert and an embedded
    model (a folder or TorchScript file here, its noise drawn from the controller's seed); a server's
    policy may draw its own."""
    return policy == "expert" or os.path.exists(policy)
