"""The scripted expert's demos on SIMPLER's WidowX tasks, written as an RLDS dataset in the Bridge
shard's layout (fpc.RldsWriter: `fpc gen-data --spec bridge` and `fpc train policy --data` read it
as they read the shard). The demos' object placements are drawn, seeded, from the tasks' workspace
square, not SimplerEnv's 24 episodes, which stay the test: the env's own reset places the objects,
from a placement list of one entry fpc sets on it for that episode.
"""
import json
import os
import pathlib
import shutil

import numpy as np

from .env import ON_TABLE, TASKS, env_action, fpc_observation, to_simpler_action
from .expert import Expert

# SimplerEnv's put-on tasks place the two objects on a 2 x 2 grid around (-0.16, 0.00) m, 0.15 m
# apart (put_on_in_scene.py); demos draw them anywhere in that square and a little beyond.
CENTRE, HALF, MIN_APART = np.array([-0.16, 0.0]), 0.09, 0.10
# The eggplant task's eggplant lies in the sink, on a 2 x 4 grid around (-0.105, 0.206) 0.02 by
# 0.03 m wide, and its target (the basket, which is in the real overlay image, not in the sim) is
# fixed at (-0.125, 0.025): demos draw the eggplant from a wider box in the sink, the target stays.
SINK_CENTRE, SINK_HALF, BASKET = np.array([-0.105, 0.206]), np.array([0.03, 0.04]), np.array([-0.125, 0.025])


def placement(rng, task):
    """Source and target xy (m, world), and the source's yaw (rad), for a demo of `task`."""
    if task == "widowx_put_eggplant_in_basket":
        return np.stack([SINK_CENTRE + rng.uniform(-SINK_HALF, SINK_HALF), BASKET]), float(rng.uniform(-np.pi, np.pi))
    while True:
        xy = CENTRE + rng.uniform(-HALF, HALF, size=(2, 2))
        if np.linalg.norm(xy[0] - xy[1]) >= MIN_APART:
            return xy, float(rng.uniform(-np.pi, np.pi))


def reset_at(env, xy, yaw):
    """env.reset with the objects at `xy` (source, target) and the source turned by `yaw` about the
    vertical from the task's first orientation: SimplerEnv's reset draws the placement from the
    env's _xy_configs and _quat_configs, here lists of that one placement for this reset only."""
    u = env.unwrapped
    saved = u._xy_configs, u._quat_configs
    q0 = np.asarray(saved[1][0], dtype=np.float64)
    turn = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    source_q = _quat_mul(turn, q0[0])
    u._xy_configs, u._quat_configs = [np.asarray(xy)], [np.stack([source_q, q0[1]])]
    try:
        return env.reset(options={"obj_init_options": {"episode_id": 0}})
    finally:
        u._xy_configs, u._quat_configs = saved


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def bridge_action(a):
    """fpc's action in Bridge's convention: the same deltas, gripper 1 open (the spec's open_is_one)."""
    a = np.asarray(a, dtype=np.float64)
    return np.concatenate([a[:6], [1.0 - a[6]]])


def record_episode(env, task, index, seed, size):
    """One demo: the expert alone in SimplerEnv's loop from a drawn placement. Returns its record and
    the arrays (images resized to size x size, state, Bridge action) or None when it failed."""
    import cv2
    rng = np.random.default_rng([seed, index, TASKS.index(task)])
    xy, yaw = placement(rng, task)
    obs, _ = reset_at(env, xy, yaw)
    expert = Expert()
    expert.start(env)
    images, states, actions = [], [], []
    truncated, done = False, False
    instruction = env.unwrapped.get_language_instruction()
    while not truncated:
        o = fpc_observation(env, obs)
        a = expert.act()
        images.append(cv2.resize(o["image_0"], (size, size), interpolation=cv2.INTER_AREA))
        states.append(o["state"])
        actions.append(bridge_action(a))
        obs, _, done, truncated, _ = env.step(env_action(to_simpler_action(a)))
    record = {"task": task, "index": index, "seed": seed, "success": bool(done), "steps": len(actions),
              "placement": np.asarray(xy).tolist(), "yaw": yaw, "instruction": instruction,
              "stand_in": task in ON_TABLE}
    arrays = (np.stack(images), np.asarray(states, np.float32), np.asarray(actions, np.float32))
    return record, arrays if done else None


def stage_path(staging, task, index):
    return staging / f"{task}_{index:04d}.npz"


def record_job(job):
    """One demo of python -m fpc.simpler record: (task, index, seed, size, staging) -> its record; a
    success's arrays are staged (written, then renamed) as TASK_INDEX.npz."""
    from .loop import _task_env
    task, index, seed, size, staging = job
    record, arrays = record_episode(_task_env(task), task, index, seed, size)
    if arrays is not None:
        path = stage_path(pathlib.Path(staging), task, index)
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez_compressed(tmp, images=arrays[0], state=arrays[1], action=arrays[2])
        os.replace(tmp, path)
    return record


def write_dataset(out, staging, records, name="bridge_simpler"):
    """The staged successful demos as one RLDS dataset at `out` (made beside it, then moved in)."""
    import fpc
    good = [r for r in records if r["success"]]
    if not good:
        raise RuntimeError("no demo succeeded: nothing to write")
    tmp = out.with_name(out.name + ".writing")
    shutil.rmtree(tmp, ignore_errors=True)
    writer = fpc.RldsWriter(str(tmp), name, len(good))
    for i, r in enumerate(good):
        z = np.load(stage_path(staging, r["task"], r["index"]))
        writer.write(z["images"], z["state"], z["action"], r["instruction"], True, i,
                     f"fpc.simpler expert {r['task']} demo {r['index']} seed {r['seed']}")
    writer.finish("fpc.simpler: the scripted expert's successful demos on SIMPLER's WidowX tasks"
                  " (tasks on bridge_table_1_v1 on fpc's stand-in table)")
    (tmp / "demos.json").write_text(json.dumps(records, indent=1) + "\n")
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    return len(good)


def staging_dir(out):
    return pathlib.Path(str(out) + ".partial")
