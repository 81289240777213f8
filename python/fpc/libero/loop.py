"""fpc.Controller in a LIBERO episode: LIBERO's actions and observations in fpc's units and cameras,
the scripted expert as a chunk policy, one episode of openpi's harness with the controller choosing
every action, and what the loop needs checked before a command writes anything (its settings, a
local policy, the supervisor).
"""
import json
import os
import pathlib
import sys
import time

import numpy as np

from .checks import (BOOL, BOOLS, INT, NUMBER, NUMBERS, OBJECT, STRING, STRINGS, LiberoError, _is_number,
                     check_fields, first_line, read_json)
from .env import DUMMY_ACTION, WAIT_STEPS, reset_scene
from .experts import make_expert
from .render import FastRenderEnv
from .settings import loop_settings


# LIBERO's actions are robosuite OSC_POSE deltas in [-1, 1] (0.05 m and 0.5 rad a unit), gripper -1
# open / +1 closed; fpc's are metres and radians with g = 1 closed (docs/design.md).
OSC_TRANSLATION, OSC_ROTATION = 0.05, 0.5
FINGER_OPEN = 0.04  # each Panda finger's joint when open (m)


def to_fpc_action(a):
    a = np.asarray(a, dtype=np.float64)
    return np.concatenate([a[:3] * OSC_TRANSLATION, a[3:6] * OSC_ROTATION, [(a[6] + 1.0) / 2.0]])


def to_libero_action(a):
    a = np.asarray(a, dtype=np.float64)
    return np.concatenate([a[:3] / OSC_TRANSLATION, a[3:6] / OSC_ROTATION, [2.0 * a[6] - 1.0]])


def fpc_observation(obs, cameras):
    """The observation fpc.Controller takes from a LIBERO observation: image_0 (agentview) and
    image_1 (eye in hand) upright (turned 180 degrees, as openpi's harness and the libero spec
    do), state [x, y, z, roll, pitch, yaw, gripper closure]."""
    x, y, z, w = (float(v) for v in obs["robot0_eef_quat"])
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    q = obs["robot0_gripper_qpos"]
    closure = float(np.clip(1.0 - (q[0] - q[1]) / (2 * FINGER_OPEN), 0.0, 1.0))
    out = {"state": np.array([*obs["robot0_eef_pos"], roll, pitch, yaw, closure]), "libero": obs}
    views = {"image_0": "agentview_image", "image_1": "robot0_eye_in_hand_image"}
    for cam in cameras:
        for part in cam.split("+"):
            if part in views and part not in out:
                out[part] = np.ascontiguousarray(obs[views[part]][::-1, ::-1])
    return out


class ExpertPolicy:
    """The scripted expert as a chunk policy for fpc.Controller: each call answers the expert's
    action for the current observation, repeated `horizon` times, in fpc's units. A policy the
    tests can trust; what fusion and the supervisor do to it is measured, not assumed."""

    def __init__(self, horizon=8):
        self.horizon, self.expert = horizon, None

    def start(self, env):
        self.expert = make_expert(env)[0]

    def __call__(self, observation):
        a = self.expert.act(observation["libero"]) if self.expert else np.array(DUMMY_ACTION)
        return np.tile(to_fpc_action(a), (self.horizon, 1))


def draw_only_what_it_reads(env, controller):
    """A fast-drawn env draws only the cameras the controller reads (its policy's and supervisor's)."""
    if isinstance(env, FastRenderEnv):
        need = {p for cam in controller.cameras for p in cam.split("+")}
        env.cameras = [k for k, v in (("agentview_image", "image_0"), ("robot0_eye_in_hand_image", "image_1"))
                       if v in need]


def run_controller_episode(env, init_state, max_steps, controller, instruction, seed, expert=None, scene=None,
                           taxonomy=None, disturbance=None):
    """One episode of openpi's harness (reset, init state, 10 warm-up steps, at most max_steps,
    done at LIBERO's success) with fpc.Controller choosing every action, the scene seeded with
    `scene` (scene_seed). Returns the episode's record: success, steps, keyframes, corrections,
    regrasps, commits, supervisor calls and per-step timings (ms); with a `taxonomy`
    (taxonomy.FailureTaxonomy), which sees every step, also why it failed (failure, None for a
    success) and the facts the class rests on; with a `disturbance` (disturb.Disturbance), the
    paper's motion disturbance at each gripper change, its offsets in the record, its steps' time
    under physics."""
    reset_scene(env, scene)
    obs = env.set_init_state(init_state)
    for _ in range(WAIT_STEPS):
        obs, _, _, _ = env.step(DUMMY_ACTION)
    readers = list(expert) if isinstance(expert, (list, tuple)) else [expert]
    for part in readers + [taxonomy]:  # those that read the sim
        if part is not None:
            part.start(env)
    controller.reset(instruction, seed=seed)
    cameras = controller.cameras
    if disturbance is not None:
        # its steps come out of what robosuite's horizon leaves over the warm-up and the step limit
        slack = getattr(env.env, "horizon", 1000) - WAIT_STEPS - max_steps - 1
        disturbance.start(env, seed if scene is None else scene, cameras, obs, slack)
    render0 = getattr(env, "render_s", 0.0)
    timing = {"physics": [], "render": [], "controller": [], "policy": [], "supervisor": [], "keyframe": []}
    success, t = False, 0
    for t in range(max_steps):
        o = fpc_observation(obs, cameras)
        d0 = disturbance.seconds if disturbance is not None else 0.0
        c0 = time.perf_counter()
        action = controller.step(o, disturbance) if disturbance is not None else controller.step(o)
        c1 = time.perf_counter()
        disturbed_s = disturbance.seconds - d0 if disturbance is not None else 0.0
        info = controller.info
        r0 = getattr(env, "render_s", 0.0)
        sent = to_libero_action(action).tolist()
        obs, _, done, _ = env.step(sent)
        p1 = time.perf_counter()
        if disturbance is not None:
            disturbance.sent(sent, obs)
        if taxonomy is not None:  # after the step's timings: its own cost is kept apart (observe_ms)
            taxonomy.observe(sent)
        render = getattr(env, "render_s", 0.0) - r0
        timing["controller"].append(1000 * (c1 - c0 - disturbed_s))
        timing["policy"].append(info["policy_ms"])
        timing["supervisor"].append(info["supervisor_ms"])
        timing["keyframe"].append(bool(info["keyframe"]))
        timing["render"].append(1000 * render)
        timing["physics"].append(1000 * (p1 - c1 - render + disturbed_s))
        if done:
            success = True
            break
        if info["stop"]:
            break
    log = controller.log()
    record = {"success": success, "steps": t + 1, "keyframes": log["keyframes"], "corrections": log["corrections"],
              "regrasps": log["regrasps"], "unasked_closes": log["unasked_closes"], "commits": log["commits"],
              "supervisor_failures": log["supervisor_failures"], "policy_failures": log["policy_failures"],
              "stopped": log["stopped"], "calls": log["calls"], "timing_ms": timing,
              "render_ms_reset": 1000 * (getattr(env, "render_s", 0.0) - render0)}
    if disturbance is not None:
        record.update(disturbance.record())
    if taxonomy is not None:
        record["failure"], record["failure_facts"] = taxonomy.classify(success, t + 1, max_steps, log["stopped"])
    return record


def is_remote(policy):
    return policy.startswith(("ws://", "wss://", "http://", "https://"))


# config.json's model settings an embedded policy reads (PolicyConfig::from_json): required, and
# those it reads when present.
POLICY_MODEL_FIELDS = {k: (lambda v: _is_number(v) and float(v).is_integer() and v >= 1, "an integer >= 1")
                       for k in ("image_size", "patch", "width", "heads", "vlm_layers", "dit_layers", "max_words",
                                 "vocab", "horizon", "train_timesteps", "sample_steps")}
POLICY_MODEL_OPTIONAL = {"aux_weight": NUMBER, "target_weight": NUMBER, "prediction": STRING, "cameras": STRINGS,
                         "state": BOOL, "keypoints": BOOL, "film": BOOL, "film_input": STRING, "repeats": INT,
                         "state_mean": NUMBERS, "state_std": NUMBERS}


def check_model_dir(d):
    """A model directory behind --policy, before the C++ module loads it: model.pt a PyTorch archive,
    config.json, tokenizer.json and dataset_statistics.json JSON of the shape the loader reads."""
    import zipfile
    d = pathlib.Path(d)
    for name in ("config.json", "tokenizer.json", "dataset_statistics.json", "model.pt"):
        if not (d / name).is_file():
            raise LiberoError(f"--policy {d}: no {name} (a model directory of `fpc train policy` holds config.json, "
                              "tokenizer.json, dataset_statistics.json and model.pt)")
    config = check_fields(read_json(d / "config.json"), str(d / "config.json"), {"model": OBJECT})
    check_fields(config["model"], f"{d / 'config.json'}: model", POLICY_MODEL_FIELDS, POLICY_MODEL_OPTIONAL)
    check_fields(read_json(d / "tokenizer.json"), str(d / "tokenizer.json"), {"vocab": STRINGS})
    stats = check_fields(read_json(d / "dataset_statistics.json"), str(d / "dataset_statistics.json"), {})
    if not stats:
        raise LiberoError(f"{d / 'dataset_statistics.json'}: no dataset entry (expected {{NAME: {{\"action\": ...}}}})")
    name, entry = next(iter(stats.items()))
    where = f"{d / 'dataset_statistics.json'}: {name}"
    action = check_fields(entry, where, {"action": OBJECT})["action"]
    check_fields(action, f"{where}.action", {**{k: NUMBERS for k in ("mean", "std", "min", "max", "q01", "q99")},
                                             "mask": BOOLS})
    if not zipfile.is_zipfile(d / "model.pt"):
        raise LiberoError(f"{d / 'model.pt'}: not a PyTorch archive (a zip file): damaged, cut short or not a model")


def check_loop(args, fusions, policy=None):
    """The loop's settings as fpc.Controller checks them (a stand-in policy, one controller a fusion),
    and a local --policy (a model directory, checked by check_model_dir, or a TorchScript file) loaded
    once, all before anything is written; LiberoError naming what is wrong."""
    import fpc
    stand_in = lambda observation: np.zeros((1, 7))  # noqa: E731
    for fusion in fusions:
        try:
            fpc.Controller(stand_in, None, fusion=fusion, history=args.history, policy_cameras=[],
                           **loop_settings(args))
        except (ValueError, RuntimeError, TypeError) as e:
            raise LiberoError(f"the loop's settings: {first_line(e)}") from None
    if policy is None or policy == "expert" or is_remote(policy):
        return
    if os.path.isdir(policy):
        check_model_dir(policy)
    elif os.path.isfile(policy):
        import zipfile
        if not zipfile.is_zipfile(policy):
            raise LiberoError(f"--policy {policy}: not a TorchScript file (a zip archive): damaged or not a model")
    elif policy != "models/policy":  # (fpc.Controller finds the shipped model under that name)
        raise LiberoError(f"--policy {policy}: no such file or folder (expected a model directory, a TorchScript "
                          "file, a server URL ws:// or http://, or 'expert')")
    try:
        fpc.Controller(policy, None, fusion=fusions[0] if fusions else "dual-stream", history=args.history,
                       policy_cameras=["image_1"], threads=args.threads, policy_spec=args.policy_spec,
                       **loop_settings(args))
    except (ValueError, RuntimeError, TypeError) as e:
        if "Exception raised from" in str(e):  # libtorch's (torch::load): the weights
            weights = pathlib.Path(policy) / "model.pt" if os.path.isdir(policy) else policy
            raise LiberoError(f"{weights}: the model's weights do not load ({first_line(e)})") from None
        raise LiberoError(f"--policy {policy}: the model does not load ({first_line(e)})") from None


def load_supervisor(name):
    """fpc.Supervisor.embedded(name), its error one line naming the directory."""
    import fpc
    try:
        return fpc.Supervisor.embedded(name)
    except (ValueError, RuntimeError, TypeError) as e:
        raise LiberoError(f"--supervisor {name}: the model does not load ({first_line(e)})") from None


def warn_unlearned(model_dir):
    """A warning on stderr when `fpc train supervisor` found that the model has not learned
    (train_result.json: learned false): it answers no better than the answers' frequencies."""
    try:
        r = json.loads((pathlib.Path(model_dir) / "train_result.json").read_text())
    except (OSError, ValueError):
        return
    if r.get("learned") is False:
        print(f"fpc.libero eval: warning: the supervisor {model_dir} has not learned (train_result.json: the mean "
              f"loss of its last {r.get('recent_steps')} steps {r.get('recent_loss', 0):.3f}, the answers' "
              f"frequencies alone {r.get('frequency_loss', 0):.3f}); it may answer Yes at every keyframe",
              file=sys.stderr)
