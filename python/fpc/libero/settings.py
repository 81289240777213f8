"""What an eval's configurations and settings are: the configurations of the paper's LIBERO table,
the loop's settings (fpc.Controller's keyword arguments), those only a supervisor reads, their defaults
(for runs from before they were settings) and how results.md names them, and run.json's types.
"""
from .checks import BOOL, INT, NUMBER, STRING, check_fields, read_json


# The configurations of the paper's LIBERO table, as fpc eval names them.
# "fpc-oracle" is FPC with the privileged oracle (LiberoOracle) in the supervisor's seat: the ceiling
# a supervisor could reach with this policy.
# Each configuration: (fusion, supervised: True / False / "oracle", disturbed: the paper's motion
# disturbance at each gripper change, disturb.py, its range --perturb).
CONFIGS = {"fpc": ("dual-stream", True, False), "no-supervisor": ("dual-stream", False, False),
           "latest": ("latest", True, False), "mean": ("mean", True, False),
           "latest-no-supervisor": ("latest", False, False), "mean-no-supervisor": ("mean", False, False),
           "fpc-oracle": ("dual-stream", "oracle", False), "fpc+perturb": ("dual-stream", True, True),
           "no-supervisor+perturb": ("dual-stream", False, True), "fpc-oracle+perturb": ("dual-stream", "oracle", True)}


# How the loop answers a No: fpc.Controller's keyword arguments of the same names (eval, failures).
# The triggers (the paper's gripper change, and fpc's hesitation and after-grasp: docs/paper-notes.md)
# are among them, and so are fpc's corrections that last (regrasp, commit; off by default).
LOOP_SETTINGS = ("correction_mode", "small_step", "large_step", "settle_steps", "correction_steps", "lift",
                 "max_retries", "triggers", "hesitation_steps", "hesitation_motion", "hesitation_cooldown",
                 "hesitation_rule", "hesitation_agreement", "after_grasp_steps", "after_grasp_closure", "regrasp",
                 "regrasp_open_steps", "regrasp_lift", "regrasp_lift_steps", "max_regrasps", "regrasp_close_unasked",
                 "commit")
# What only a supervisor reads: a configuration that asks none runs the same episodes whatever they are.
SUPERVISOR_SETTINGS = ("supervisor", "oracle_tolerance", "oracle_rule") + LOOP_SETTINGS
# Settings a run from before they were settings had.
SETTING_DEFAULTS = {"correction_mode": "hold", "small_step": 0.01, "large_step": 0.1, "settle_steps": 0,
                    "oracle_tolerance": 0.01, "oracle_rule": "pose", "correction_steps": 1, "lift": 0.0,
                    "max_retries": 3, "triggers": "gripper", "hesitation_steps": 8, "hesitation_motion": 0.01,
                    "hesitation_cooldown": 20, "hesitation_rule": "still", "hesitation_agreement": 0.0,
                    "after_grasp_steps": 5, "after_grasp_closure": 0.0, "regrasp": False, "regrasp_open_steps": 5,
                    "regrasp_lift": 0.02, "regrasp_lift_steps": 5, "max_regrasps": 2, "regrasp_close_unasked": False,
                    "commit": False,
                    "perturb": "0.01:0.1"}
# results.md's first line names each setting off its default so (the step sizes together).
SETTING_PHRASES = (("correction_mode", "correction mode {}"), ("settle_steps", "{} settle steps"),
                   ("correction_steps", "corrections over {} steps"), ("lift", "lifted {:g} m a step at a close"),
                   ("max_retries", "at most {} retries"), ("oracle_tolerance", "the oracle's Yes within {:g} m"),
                   ("oracle_rule", "the oracle's {} rule"), ("triggers", "triggers {}"),
                   ("hesitation_steps", "hesitation over {} steps"), ("hesitation_motion", "hesitation below {:g} m"),
                   ("hesitation_cooldown", "hesitation at most once in {} steps"),
                   ("hesitation_rule", "hesitation rule {}"), ("hesitation_agreement", "hesitation below agreement {:g}"),
                   ("after_grasp_steps", "after-grasp {} steps after a close"),
                   ("after_grasp_closure", "after-grasp only at a closure of {:g} or more"),
                   ("regrasp", "a regrasp at an after-grasp No"), ("regrasp_open_steps", "regrasps open {} steps"),
                   ("regrasp_lift", "regrasps lift {:g} m a step"), ("regrasp_lift_steps", "regrasps lift {} steps"),
                   ("max_regrasps", "at most {} regrasps"),
                   ("regrasp_close_unasked", "a regrasp's close unasked"), ("commit", "a corrected change committed"))


def loop_settings(args):
    """The LOOP_SETTINGS of a command's arguments."""
    return {k: getattr(args, k) for k in LOOP_SETTINGS}


# The types of run.json's settings (eval_command's `settings`).
SETTING_TYPES = {"suite": STRING, "policy": STRING, "policy_spec": STRING, "horizon": INT, "supervisor": STRING,
                 "history": INT, "render": INT, "render_mode": STRING, "max_steps": INT, "oracle_tolerance": NUMBER,
                 "oracle_rule": STRING, "scenes": STRING, "correction_mode": STRING, "small_step": NUMBER,
                 "large_step": NUMBER, "settle_steps": INT, "correction_steps": INT, "lift": NUMBER,
                 "max_retries": INT, "triggers": STRING, "hesitation_steps": INT, "hesitation_motion": NUMBER,
                 "hesitation_cooldown": INT, "hesitation_rule": STRING, "hesitation_agreement": NUMBER,
                 "after_grasp_steps": INT, "after_grasp_closure": NUMBER, "regrasp": BOOL, "regrasp_open_steps": INT,
                 "regrasp_lift": NUMBER, "regrasp_lift_steps": INT, "max_regrasps": INT, "regrasp_close_unasked": BOOL,
                 "commit": BOOL,
                 "perturb": STRING}


def run_settings(run_file):
    """An eval folder's run.json, with the defaults of settings added since it was written."""
    return {**SETTING_DEFAULTS, **check_fields(read_json(run_file), str(run_file), {}, SETTING_TYPES)}
