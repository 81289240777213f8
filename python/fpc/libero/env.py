"""LIBERO's suites and envs as openpi's harness runs them (its step limits and warm-up steps),
each episode's scene seeded from its task and init state, so that an episode is the same whatever ran
before it in the process.
"""
import pathlib

import numpy as np

from .render import RENDER_MODES, FastRenderEnv


# The harness's step limits per suite (openpi's examples/libero/main.py), and its 10 warm-up steps.
MAX_STEPS = {"libero_spatial": 220, "libero_object": 280, "libero_goal": 300, "libero_10": 520, "libero_90": 400}
WAIT_STEPS = 10
DUMMY_ACTION = [0.0] * 6 + [-1.0]


def load_suite(name):
    """LIBERO's benchmark suite by name; an unknown name ends the command, listing LIBERO's."""
    from libero.libero import benchmark
    suites = benchmark.get_benchmark_dict()
    if name not in suites:
        raise SystemExit(f"fpc.libero: unknown suite {name!r} (LIBERO has {', '.join(sorted(suites))})")
    return suites[name]()


def make_env(suite, task_id, render=0, mode="libero", cameras=None):
    """LIBERO's env for a task: physics only (render=0), OffScreenRenderEnv at render x render
    (mode "libero"), or physics with fpc's faster drawing of the cameras (mode "fast")."""
    from libero.libero import get_libero_path
    from libero.libero.envs import OffScreenRenderEnv
    from libero.libero.envs.env_wrapper import ControlEnv
    if mode not in RENDER_MODES:
        raise SystemExit(f"fpc.libero: render mode {mode!r}: expected one of {', '.join(RENDER_MODES)}")
    task = suite.get_task(task_id)
    bddl = str(pathlib.Path(get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file)
    if render and mode == "libero":
        env = OffScreenRenderEnv(bddl_file_name=bddl, camera_heights=render, camera_widths=render)
    else:
        env = ControlEnv(bddl_file_name=bddl, has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False)
    env.seed(SCENE_SEED)  # openpi's harness seeds 7; each episode here seeds its own scene (scene_seed)
    if render and mode == "fast":
        env = FastRenderEnv(env, render, cameras)
    return env, task.language


# LIBERO's env.seed(s) is np.random.seed(s), the process's global RNG, and every env.reset()
# rebuilds the scene drawing the fixtures' places (the cabinet, the stove, the rack: body
# positions, not in the init state's qpos) from it. A fixed init state alone therefore leaves the
# scene to whatever drew from the RNG before: the episodes run earlier in the process. Each
# episode here seeds the RNG from its task and init state just before its reset (scene_seed), so
# an episode is the same whatever ran before it and every configuration of a pair meets the same
# scene. openpi's harness seeds once per task (7) and so gives init state k the k-th draw.
SCENE_SEED = 7


def scene_seed(task_id, init):
    return SCENE_SEED + 1000 * task_id + init


def reset_scene(env, seed):
    if seed is not None:
        np.random.seed(seed)
    env.reset()
