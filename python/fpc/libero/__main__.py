"""The command line of fpc.libero (python -m fpc.libero COMMAND: the package's docstring says what
each command does): its parser, and main, which runs a command and turns a LiberoError into one line
on stderr and exit 1.
"""
import argparse
import os
import sys

from .checks import LiberoError
from .evaluate import eval_command, expert_command
from .failures import failures_command
from .merge import merge_command
from .oracle import ORACLE_RULES
from .record import record_command
from .render import RENDER_MODES
from .report import summary_command, table_command
from .settings import CONFIGS
from .shipped import shipped_command


SUITE_HELP = "LIBERO's benchmark suite (libero_spatial, libero_object, libero_goal, libero_10, libero_90)"
TASKS_HELP = "task ids of the suite: N, N-M or a comma list"


def add_trigger_options(p):
    """The supervisor's triggers, fpc.Controller's keywords of the same names (eval, failures)."""
    p.add_argument("--triggers", default="gripper",
                   help="when the supervisor is asked: gripper (the paper's: a gripper change), and fpc's additions "
                        "hesitation (the hand stalls with the gripper unchanged) and after-grasp (the close question "
                        "again after a close), a comma list with gripper first")
    p.add_argument("--hesitation-steps", type=int, default=8, help="hesitation: the window without a gripper change")
    p.add_argument("--hesitation-motion", type=float, default=0.01,
                   help="hesitation (still rule): the net commanded translation over the window below this (m)")
    p.add_argument("--hesitation-cooldown", type=int, default=20, help="hesitation: at most one question in N steps")
    p.add_argument("--hesitation-rule", choices=["still", "disagree", "either"], default="still",
                   help="hesitation: the hand still, the policy's chunks disagreeing, or either")
    p.add_argument("--hesitation-agreement", type=float, default=0.0,
                   help="hesitation (disagree rule): the fusion's mean agreement over the window below this")
    p.add_argument("--after-grasp-steps", type=int, default=5, help="after-grasp: asked this many steps after a close")
    p.add_argument("--after-grasp-closure", type=float, default=0.0,
                   help="after-grasp, fpc's closure gate: asked only when the fingers closed at least this far (the "
                        "measured closure, 1 = shut: nothing between them); 0: always")


def add_lasting_options(p):
    """fpc's corrections that last, fpc.Controller's keywords of the same names (eval, failures)."""
    p.add_argument("--regrasp", action="store_true",
                   help="fpc's, hold / still mode, with the after-grasp trigger: its No (the grasp failed) opens the "
                        "gripper in place, backs off up with it open, moves across by the correction, and the "
                        "policy resumes with its chunk history cleared")
    p.add_argument("--regrasp-open-steps", type=int, default=5,
                   help="regrasp: steps with the gripper commanded open and no motion (the fingers release)")
    p.add_argument("--regrasp-lift", type=float, default=0.02,
                   help="regrasp: the back-off, m in z a step with the gripper open (fpc's metres, as --lift; "
                        "LIBERO's OSC takes 0.05 m a unit and reaches a step's delta over several)")
    p.add_argument("--regrasp-lift-steps", type=int, default=5, help="regrasp: steps of the back-off (0: none)")
    p.add_argument("--max-regrasps", type=int, default=2,
                   help="regrasp: at most this many an episode (then an after-grasp No moves the hand as without "
                        "--regrasp)")
    p.add_argument("--regrasp-close-unasked", action="store_true",
                   help="regrasp: the policy's first close after a regrasp goes ahead without the gripper trigger's "
                        "question (still a keyframe); the after-grasp question judges it (fewer calls)")
    p.add_argument("--commit", action="store_true",
                   help="fpc's, hold / still mode: a gripper change's No with a correction executes the change once "
                        "the correction is carried out, not asked again")


def make_parser():
    """The command line of python -m fpc.libero."""
    # the description: the first paragraph of the package's docstring (what fpc.libero is)
    p = argparse.ArgumentParser(prog="python -m fpc.libero",
                                description=sys.modules[__package__].__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("expert", help="run the scripted expert over a suite's init states")
    e.add_argument("--suite", default="libero_spatial", help=SUITE_HELP)
    e.add_argument("--tasks", default="0-9", help=TASKS_HELP)
    e.add_argument("--inits", default="0-49", help="init state ids of each task (N, N-M or a comma list; LIBERO "
                   "has 50 a task)")
    e.add_argument("--max-steps", type=int, default=0, help="default: the harness's limit for the suite")
    e.add_argument("--render", type=int, default=0, help="camera size (0: physics only, no cameras)")
    e.add_argument("--grasp-offset", type=float, default=None,
                   help="grasp point's sideways offset (m; default: the rim of objects wider than the gripper, else 0)")
    e.add_argument("--jobs", type=int, default=1, help="processes, one task each (default 1)")
    e.add_argument("--out", required=True, help="folder: expert.json and expert.md")
    r = sub.add_parser("record", help="the expert's successful episodes as demos in LIBERO's HDF5 layout")
    r.add_argument("--suite", default="libero_spatial", help=SUITE_HELP)
    r.add_argument("--tasks", default="0-9", help=TASKS_HELP)
    r.add_argument("--inits", default="0-49", help="init state ids of each task (N, N-M or a comma list)")
    r.add_argument("--max-steps", type=int, default=0, help="the expert's step limit (default: the harness's "
                   "limit for the suite)")
    r.add_argument("--render", type=int, default=128, help="camera size (LIBERO's released demos: 128)")
    r.add_argument("--grasp-offset", type=float, default=None,
                   help="grasp point's sideways offset (m; default: the rim of objects wider than the gripper, else 0)")
    r.add_argument("--render-mode", choices=RENDER_MODES, default="libero",
                   help="libero: robosuite's renders, as LIBERO's datasets; fast: fpc's drawing, 3x cheaper, "
                        "2.7/255 from LIBERO's pixels (docs/libero-notes.md)")
    r.add_argument("--preprocess", choices=["none", "openvla"], default="none",
                   help="openvla: drop no-op actions and turn the images upright, as OpenVLA's and the paper's "
                        "regenerated LIBERO data (use --render 256 for their size)")
    r.add_argument("--out", required=True, help="folder: one TASK_demo.hdf5 per task")
    r.add_argument("--lerobot", default="", help="also a LeRobot dataset of all the demos in openpi's LIBERO layout "
                   "(image, wrist_image, state, actions), written by the lerobot library into this new directory "
                   "(through DIR.partial)")
    v = sub.add_parser("eval", help="fpc.Controller in LIBERO episodes, configurations paired on init states")
    v.add_argument("--suite", default="libero_spatial", help=SUITE_HELP)
    v.add_argument("--tasks", default="0-9", help=TASKS_HELP)
    v.add_argument("--inits", default="0-9", help="init state ids of each task (N, N-M or a comma list)")
    v.add_argument("--max-steps", type=int, default=0, help="default: the harness's limit for the suite")
    v.add_argument("--policy", default="shipped",
                   help="a model directory, TorchScript file, server URL, 'expert' (the scripted expert's chunks), or "
                   "'shipped' (the default: the suite's models/libero/SUITE/policy)")
    v.add_argument("--policy-spec", default="auto", help="a server policy's spec (e.g. openpi-libero)")
    v.add_argument("--horizon", type=int, default=8, help="chunk length of the expert policy")
    v.add_argument("--supervisor", default="shipped",
                   help="an embedded supervisor directory, none, or 'shipped' (the default: the suite's "
                   "models/libero/SUITE/supervisor)")
    v.add_argument("--configs", default="fpc,no-supervisor,latest,mean", help=", ".join(CONFIGS))
    v.add_argument("--history", type=int, default=4, help="fusion history (chunks)")
    v.add_argument("--perturb", default="0.01:0.1",
                   help="the +perturb configurations' motion disturbance: MIN:MAX m, the hand carried that far in a "
                        "random horizontal direction at each gripper change before the supervisor looks (the paper's "
                        "0.01:0.1; 0 or none: no disturbance)")
    v.add_argument("--correction-mode", default="hold", choices=["hold", "paper", "still"],
                   help="paper: Algorithm 2; hold: keep the gripper on a No, ask again; still: hold, the hand "
                        "moving by the correction alone")
    v.add_argument("--threads", type=int, default=1, help="the embedded policy's threads")
    v.add_argument("--jobs", type=int, default=1,
                   help="processes, the tasks dealt among them (each its own env, policy and supervisor; the same "
                        "episodes as one process, which resume the same)")
    v.add_argument("--small-step", type=float, default=0.01,
                   help="what a Small clause adds to the action (m; the paper's delta_small). Under LIBERO's OSC "
                        "controller one step of +1 cm moves the hand about 2 mm (docs/libero-notes.md)")
    v.add_argument("--large-step", type=float, default=0.1, help="what a Large clause adds (m)")
    v.add_argument("--oracle-tolerance", type=float, default=0.01,
                   help="the oracle's Yes (fpc-oracle, and the judge of the others): within this on every axis (m)")
    v.add_argument("--oracle-rule", choices=ORACLE_RULES, default="pose",
                   help="when the oracle says No: pose (the expert's target missed by more than the tolerance) or "
                        "outcome (the gripper change tried ahead in the physics fails)")
    v.add_argument("--settle-steps", type=int, default=0,
                   help="hold / still mode: steps of no motion after a corrected No before asking again (0: at once)")
    v.add_argument("--correction-steps", type=int, default=1,
                   help="hold / still mode: a corrected No's motion lasts N steps, the correction in each, the "
                        "policy's motion waiting (1: Algorithm 2's one step; OSC reaches a delta over several)")
    v.add_argument("--lift", type=float, default=0.0,
                   help="hold / still mode, at a close: the correction's steps between as many up (+LIFT m in z "
                        "each) and down, instead of a sideways move with the fingers around the object (0: off)")
    v.add_argument("--max-retries", type=int, default=3,
                   help="hold / still mode: Nos in a row before the gripper change goes ahead anyway")
    add_trigger_options(v)
    add_lasting_options(v)
    v.add_argument("--render", type=int, default=128, help="camera size")
    v.add_argument("--render-mode", choices=RENDER_MODES, default="fast",
                   help="fast: fpc's drawing of the cameras (default); libero: robosuite's renders")
    v.add_argument("--reuse", action="append", metavar="DIR",
                   help="take the episodes of configurations that ask no supervisor (no-supervisor, "
                        "latest-no-supervisor, mean-no-supervisor) from another eval folder instead of running "
                        "them again; its settings may differ only in what a supervisor alone reads (--supervisor, "
                        "the step sizes, --correction-mode, --settle-steps, --oracle-tolerance, --oracle-rule, "
                        "--correction-steps, --lift, --max-retries, the triggers, --regrasp, --commit; "
                        "repeatable)")
    v.add_argument("--no-share", dest="share", action="store_false",
                   help="run every unsupervised episode, even where a supervised configuration of the same "
                        "fusion said Yes at every keyframe (by default such an episode is that one's twin, "
                        "taken from it: the same actions, seeds and scene; an embedded policy or the expert)")
    v.add_argument("--out", required=True, help="folder: results.json, results.md, results.png, failures.png, "
                   "episodes.jsonl; an unfinished run resumes from its episodes.partial.jsonl")
    f = sub.add_parser("failures", help="supervisor training data: the policy's rollouts, keyframes labelled by "
                       "the oracle (gen-data's format)")
    f.add_argument("--suite", default="libero_spatial", help=SUITE_HELP)
    f.add_argument("--tasks", default="0-9", help=TASKS_HELP)
    f.add_argument("--inits", default="10-29", help="init states (keep them apart from eval's and the demos')")
    f.add_argument("--max-steps", type=int, default=0, help="default: the harness's limit for the suite")
    f.add_argument("--policy", required=True, help="a model directory, TorchScript file or server URL (the policy "
                   "whose keyframes the supervisor will meet), or 'expert' (the scripted expert's own keyframes)")
    f.add_argument("--horizon", type=int, default=8, help="chunk length of the expert policy")
    f.add_argument("--policy-spec", default="auto", help="a server policy's spec (e.g. openpi-libero)")
    f.add_argument("--camera", default="image_1", help="the supervisor's camera: image_1 (wrist) or image_0")
    f.add_argument("--history", type=int, default=4, help="fusion history (chunks)")
    f.add_argument("--correction-mode", default="hold", choices=["hold", "paper", "still"],
                   help="the loop's answer to a No, as eval's")
    f.add_argument("--threads", type=int, default=1, help="the embedded policy's threads")
    f.add_argument("--small-step", type=float, default=0.01, help="the loop's Small step (m), as eval's")
    f.add_argument("--large-step", type=float, default=0.1, help="the loop's Large step (m)")
    f.add_argument("--settle-steps", type=int, default=0, help="the loop's settle steps after a corrected No")
    f.add_argument("--correction-steps", type=int, default=1, help="the loop's steps a corrected No moves for")
    f.add_argument("--lift", type=float, default=0.0, help="the loop's lift at a close (m a step)")
    f.add_argument("--max-retries", type=int, default=3, help="the loop's Nos in a row before a change goes ahead")
    add_trigger_options(f)
    add_lasting_options(f)
    f.add_argument("--oracle-tolerance", type=float, default=0.01,
                   help="the oracle's Yes: within this on every axis (m)")
    f.add_argument("--oracle-rule", choices=ORACLE_RULES, default="pose",
                   help="the labels' No: pose (the expert's target missed) or outcome (the change tried ahead fails)")
    f.add_argument("--render", type=int, default=128, help="camera size")
    f.add_argument("--seed", type=int, default=300000, help="the controller's seeds: SEED + 1000 task + init")
    f.add_argument("--out", required=True, help="folder: gen-data's output (fpc_failure.jsonl, images, stats.json)")
    m = sub.add_parser("merge", help="one table from several eval folders (task splits, policy seeds)")
    m.add_argument("--out", required=True, help="folder: results.json, results.md, results.png, failures.png (not "
                   "one of the inputs, nor inside one)")
    m.add_argument("--configs", default="", help="only these configurations (comma list; every folder must have "
                   "them); default: all, the same in every folder")
    m.add_argument("dirs", nargs="+", help="eval folders (each with its results.json)")
    s = sub.add_parser("summary", help="the README's LIBERO table: a row an eval or merge folder (success per "
                       "configuration with 95%% intervals, FPC's paired gain)")
    s.add_argument("--out", default="", help="also write the table to this file (Markdown)")
    s.add_argument("dirs", nargs="+", help="eval or merge folders (each with its results.json)")
    h = sub.add_parser("shipped", help="the suites fpc ships a LIBERO policy and supervisor for (models/libero/)")
    h.add_argument("--suite", default="", help="only this suite (an error naming those shipped when it is not one)")
    h.add_argument("--tasks", action="store_true", help="with --suite: print only the tasks its models were "
                   "trained for")
    t = sub.add_parser("table", help="expert.md again from an expert run's expert.json")
    t.add_argument("dir", help="an expert run's folder (its expert.json)")
    return p


def main(argv=None):
    args = make_parser().parse_args(argv)
    # LIBERO renders headless: EGL unless told otherwise (MUJOCO_GL=osmesa); the worker processes
    # of --jobs inherit it
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    try:
        return run_command(args)
    except LiberoError as e:
        print(f"fpc.libero {args.command}: {e}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as e:  # a python without LIBERO (or its HDF5, or the lerobot library)
        if (e.name or "").split(".")[0] not in PEERS:
            raise
        print(f"fpc.libero {args.command}: this python ({sys.executable}) has no {e.name}: "
              f"{PEERS[e.name.split('.')[0]]}", file=sys.stderr)
        return 1


# What a command may import that this python may lack, and where it comes from.
_LIBERO = "run scripts/setup.sh --libero and this command on .venv/bin/python"
PEERS = {"libero": _LIBERO, "robosuite": _LIBERO, "mujoco": _LIBERO, "h5py": _LIBERO, "bddl": _LIBERO,
         "matplotlib": _LIBERO, "lerobot": "record --lerobot writes through the lerobot library: run scripts/setup.sh "
         "--all (it adds lerobot and PyPI's torch to .venv)"}


def run_command(args):
    if args.command == "table":
        return table_command(args)
    if args.command == "summary":
        return summary_command(args)
    if args.command == "shipped":
        return shipped_command(args)
    if args.command == "eval":
        return eval_command(args)
    if args.command == "merge":
        return merge_command(args)
    if args.command == "failures":
        return failures_command(args)
    return expert_command(args) if args.command == "expert" else record_command(args)


if __name__ == "__main__":
    sys.exit(main())
