"""A SIMPLER episode with fpc in it: SimplerEnv's policy interface around fpc.Controller, the scripted
expert as a chunk policy, and SimplerEnv's evaluation loop (simpler_env/evaluation/
maniskill2_evaluator.py: reset with the episode's object placement, the instruction, then step the
model on the third-view image until the episode's step limit, success as the env reports it at
the last step).
"""
import time

import numpy as np

from .env import ON_TABLE, env_action, fpc_observation, make, to_simpler_action
from .expert import Expert


class ExpertPolicy:
    """The scripted expert as a chunk policy for fpc.Controller: each call answers the expert's plan
    of the next `horizon` actions from the sim's state (Expert.plan), in fpc's units."""

    def __init__(self, horizon=4):
        self.horizon, self.expert = horizon, None

    def start(self, env):
        self.expert = Expert()
        self.expert.start(env)

    def __call__(self, observation):
        return self.expert.plan(self.horizon)


class BareExpert:
    """The expert alone, in SimplerEnv's policy interface: the baseline without fpc."""

    def __init__(self):
        self.expert, self.env = Expert(), None

    def start(self, env):
        self.env = env
        self.expert.start(env)

    def reset(self, task_description):
        pass

    def step(self, image, task_description=None):
        a = self.expert.act()
        return {"action": a}, to_simpler_action(a)


class FpcInference:
    """SimplerEnv's policy interface (its policies' reset(task_description), step(image,
    task_description) -> (raw_action, action), visualize_epoch) with fpc.Controller choosing each
    action: policy -> fusion -> trigger -> supervisor -> correction -> safety. SimplerEnv hands a
    policy the image only; fpc's state (the tool point in the base frame, the fingers' closure) is
    read from the env this model is started on (start(env)), as the triggers and the corrections
    need it. `expert`: a chunk policy that reads the sim (ExpertPolicy), started with it."""

    def __init__(self, controller, seed=0, expert=None):
        self.controller, self.seed, self.expert, self.env, self.obs = controller, seed, expert, None, None

    def start(self, env):
        self.env = env
        if self.expert is not None:
            self.expert.start(env)

    def observe(self, obs):
        self.obs = obs

    def reset(self, task_description):
        self.controller.reset(task_description, seed=self.seed)

    def step(self, image, task_description=None):
        o = fpc_observation(self.env, self.obs)
        o["image_0"] = np.ascontiguousarray(image)
        t0 = time.perf_counter()
        a = self.controller.step(o)
        info = dict(self.controller.info, controller_ms=1000 * (time.perf_counter() - t0))
        return {"action": a, "info": info}, to_simpler_action(a)

    def visualize_epoch(self, predicted_raw_actions, images, save_path):
        plot_actions([r["action"] for r in predicted_raw_actions], save_path)


def plot_actions(actions, save_path):
    """The episode's actions, a line a dimension (fpc's units), as SimplerEnv's policies draw theirs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    a = np.asarray(actions)
    fig, axes = plt.subplots(1, 7, figsize=(21, 2.6))
    for i, (ax, name) in enumerate(zip(axes, ("dx (m)", "dy (m)", "dz (m)", "droll", "dpitch", "dyaw", "g closed"))):
        ax.plot(a[:, i])
        ax.set_title(name)
    fig.tight_layout()
    fig.savefig(save_path)
    plt.close(fig)


def run_episode(env, model, episode_id):
    """One episode of SimplerEnv's evaluation loop with `model` (FpcInference or BareExpert): the
    env reset to `episode_id` (one of the task's 24 object placements and orientations), the model
    reset with the task's instruction, then a step per model action until the env's step limit
    (or the model's terminate_episode), success as the env reports it at the last step. Returns
    the record: success, grasp, steps, seconds, step_ms (what a step costs, by part), the final info
    and the controller's log where there is one."""
    from simpler_env.utils.env.observation_utils import get_image_from_maniskill2_obs_dict
    obs, _ = env.reset(options={"obj_init_options": {"episode_id": episode_id}})
    instruction = env.unwrapped.get_language_instruction()
    model.start(env)
    if hasattr(model, "observe"):
        model.observe(obs)
    model.reset(instruction)
    image = get_image_from_maniskill2_obs_dict(env.unwrapped, obs)
    terminated = truncated = done = False
    steps, t0, info, actions, grasped = 0, time.perf_counter(), {}, [], False
    ms = {"model": 0.0, "env": 0.0, "controller": 0.0, "policy": 0.0, "supervisor": 0.0}
    while not (terminated or truncated):
        c0 = time.perf_counter()
        raw, action = model.step(image, instruction)
        c1 = time.perf_counter()
        actions.append(raw["action"])
        terminated = bool(action["terminate_episode"][0] > 0)
        obs, _, done, truncated, info = env.step(env_action(action))
        ms["env"] += 1000 * (time.perf_counter() - c1)
        ms["model"] += 1000 * (c1 - c0)
        for part in ("controller", "policy", "supervisor"):
            ms[part] += float(raw.get("info", {}).get(f"{part}_ms", 0.0))
        grasped = grasped or bool(info.get("consecutive_grasp"))
        if hasattr(model, "observe"):
            model.observe(obs)
        image = get_image_from_maniskill2_obs_dict(env.unwrapped, obs)
        steps += 1
    # grasp: SimplerEnv's grasp success (the source held 5 steps running at some step), as the
    # WidowX tables report it beside task success
    record = {"episode_id": episode_id, "instruction": instruction, "success": bool(done), "grasp": grasped,
              "steps": steps,
              "seconds": time.perf_counter() - t0,
              # mean ms a step: SIMPLER's env.step (physics and drawing), the model's step, the
              # controller's within it, and of the controller's, the policy's and the supervisor's
              # (fpc's own: fusion, trigger, correction, safety, the rest)
              "step_ms": {k: v / max(1, steps) for k, v in ms.items()},
              "info": {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in info.items()
                       if isinstance(v, (bool, np.bool_, int, float))}}
    expert = getattr(model, "expert", None)
    expert = getattr(expert, "expert", expert)
    if expert is not None and hasattr(expert, "phases"):
        record["phase"] = expert.phase
    if isinstance(model, FpcInference):
        log = model.controller.log()
        record.update({k: log[k] for k in ("keyframes", "corrections", "calls") if k in log})
    return record, np.asarray(actions), image


_ENV = {}  # a process's env, one task at a time (python -m fpc.simpler expert --jobs N: a worker's)


def _task_env(task):
    if task not in _ENV:
        for old in list(_ENV):
            _ENV.pop(old).close()
        _ENV[task] = make(task)
    return _ENV[task]


def run_job(job):
    """One episode of python -m fpc.simpler expert: (task, episode_id, through) -> its record, the
    expert alone (through "bare") or as fpc.Controller's chunk policy ("fpc", no supervisor)."""
    task, episode_id, through = job
    env = _task_env(task)
    if through == "bare":
        model = BareExpert()
    else:
        import fpc
        policy = ExpertPolicy()
        model = FpcInference(fpc.Controller(policy, supervisor=None, policy_cameras=("image_0",)), seed=episode_id,
                             expert=policy)
    record, _, _ = run_episode(env, model, episode_id)
    record.update({"task": task, "through": through, "stand_in": task in ON_TABLE})
    return record
