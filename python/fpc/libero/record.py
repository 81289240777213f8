"""`record`: the scripted expert's successful episodes as demos in LIBERO's own HDF5 layout (as
released, or with OpenVLA's preprocessing), and as a LeRobot dataset in openpi's LIBERO layout,
written by the lerobot library itself.
"""
import json
import os
import pathlib
import sys

import numpy as np

from .checks import LiberoError, check_numbers, make_out_dir, parse_range
from .env import MAX_STEPS, load_suite, make_env, scene_seed
from .experts import run_episode
from .report import Progress


def quat2axisangle(q):
    """robosuite's (x, y, z, w) quaternion as a rotation vector (LIBERO's ee_states, openpi's state)."""
    q = np.asarray(q, dtype=np.float64)
    w = min(max(q[3], -1.0), 1.0)
    den = np.sqrt(1.0 - w * w)
    return np.zeros(3) if den < 1e-12 else q[:3] * 2.0 * np.arccos(w) / den


def is_noop(action, previous):
    """OpenVLA's no-op test (experiments/robot/libero/regenerate_libero_dataset.py): no motion and
    the gripper command unchanged."""
    return np.linalg.norm(action[:6]) < 1e-4 and previous is not None and action[6] == previous[6]


def record_command(args):
    """Demos of the scripted expert in LIBERO's HDF5 layout, one file per task, successes only."""
    import h5py
    from libero.libero import get_libero_path
    suite = load_suite(args.suite)
    tasks = parse_range(args.tasks, suite.n_tasks, "tasks")
    check_numbers(args)
    if args.render < 1:
        raise LiberoError(f"--render {args.render}: expected a camera size of at least 1 (the demos hold images)")
    inits_of = {t: parse_range(args.inits, len(suite.get_task_init_states(t)), "inits") for t in tasks}
    if args.lerobot:  # before anything is recorded: a dataset is written into a new directory only
        check_lerobot_target(args.lerobot)
    max_steps = args.max_steps or MAX_STEPS.get(args.suite, 300)
    out = make_out_dir(args.out)
    summary = []
    openpi_episodes = []  # (instruction, frames) for --lerobot
    progress = Progress("record", sum(len(v) for v in inits_of.values()))
    for task_id in tasks:
        task = suite.get_task(task_id)
        bddl = pathlib.Path(get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file
        env, language = make_env(suite, task_id, args.render, args.render_mode)
        states = suite.get_task_init_states(task_id)
        path = out / f"{task.name}_demo.hdf5"
        tmp = path.with_name(path.name + ".tmp")
        kept = failed = 0
        with h5py.File(tmp, "w") as f:
            data = f.create_group("data")
            for init in inits_of[task_id]:
                steps = []

                def observe(obs, action):
                    steps.append({"agentview_rgb": obs["agentview_image"], "eye_in_hand_rgb": obs["robot0_eye_in_hand_image"],
                                  "ee_pos": obs["robot0_eef_pos"], "ee_ori": quat2axisangle(obs["robot0_eef_quat"]),
                                  "ee_quat": obs["robot0_eef_quat"],
                                  "gripper_states": obs["robot0_gripper_qpos"], "joint_states": obs["robot0_joint_pos"],
                                  "state": env.get_sim_state(), "action": np.array(action, dtype=np.float64)})

                ep = run_episode(env, states[init], max_steps, args.grasp_offset, observe, scene_seed(task_id, init))
                progress.step()
                if not ep["success"]:
                    failed += 1
                    continue
                if args.lerobot:
                    openpi_episodes.append((language, openpi_frames(steps)))
                if args.preprocess == "openvla":  # no-ops dropped, images turned 180 degrees (upright)
                    kept_steps, previous = [], None
                    for st in steps:
                        if not is_noop(st["action"], previous):
                            kept_steps.append(st)
                        previous = st["action"]
                    steps = kept_steps
                    for st in steps:
                        st["agentview_rgb"] = st["agentview_rgb"][::-1, ::-1]
                        st["eye_in_hand_rgb"] = st["eye_in_hand_rgb"][::-1, ::-1]
                demo = data.create_group(f"demo_{kept}")
                kept += 1
                n = len(steps)
                demo.attrs["num_samples"] = n
                demo.attrs["init_state"] = np.asarray(states[init])
                demo.attrs["init_state_index"] = init
                demo.create_dataset("actions", data=np.stack([st["action"] for st in steps]))
                demo.create_dataset("states", data=np.stack([st["state"] for st in steps]))
                rewards = np.zeros(n)
                rewards[-1] = 1.0
                demo.create_dataset("rewards", data=rewards)
                demo.create_dataset("dones", data=rewards.astype(np.uint8))
                obs = demo.create_group("obs")
                for key in ("agentview_rgb", "eye_in_hand_rgb"):
                    obs.create_dataset(key, data=np.stack([st[key] for st in steps]).astype(np.uint8),
                                       compression="gzip", compression_opts=4)
                for key in ("ee_pos", "ee_ori", "gripper_states", "joint_states"):
                    obs.create_dataset(key, data=np.stack([st[key] for st in steps]))
                obs.create_dataset("ee_states", data=np.concatenate([obs["ee_pos"][()], obs["ee_ori"][()]], axis=1))
                # LIBERO's env.get_robot_state_vector: gripper qpos, eef position, eef quaternion
                demo.create_dataset("robot_states", data=np.concatenate(
                    [obs["gripper_states"][()], obs["ee_pos"][()], np.stack([st["ee_quat"] for st in steps])], axis=1))
            data.attrs["problem_info"] = json.dumps({"problem_name": task.problem, "domain_name": "robosuite",
                                                     "language_instruction": language})
            data.attrs["env_args"] = json.dumps({"type": 1, "env_name": task.problem, "problem_name": task.problem,
                                                 "bddl_file": str(bddl), "env_kwargs": {
                                                     "bddl_file_name": str(bddl), "camera_heights": args.render,
                                                     "camera_widths": args.render, "control_freq": 20,
                                                     "camera_names": ["agentview", "robot0_eye_in_hand"]}})
            data.attrs["bddl_file_name"] = str(bddl)
            data.attrs["bddl_file_content"] = bddl.read_text()
            data.attrs["macros_image_convention"] = "opencv" if args.preprocess == "openvla" else "opengl"
            data.attrs["fpc_preprocess"] = args.preprocess
            data.attrs["fpc_render_mode"] = args.render_mode
            data.attrs["num_demos"] = kept
            data.attrs["total"] = int(sum(data[k].attrs["num_samples"] for k in data if k.startswith("demo_")))
        env.close()
        os.replace(tmp, path)
        summary.append({"task": task_id, "file": str(path), "demos": kept, "expert_failures": failed})
        print(f"{path}: {kept} demos ({failed} expert failures)", flush=True)
    if args.lerobot and not openpi_episodes:  # (record.json not written: the command did not do what it was asked)
        remove_lerobot_leftover(args.lerobot)
        raise LiberoError(f"--lerobot {args.lerobot}: no demo succeeded (the expert failed in all {progress.done} "
                          "episodes), so there is nothing to write; no dataset written")
    (out / "record.json").write_text(json.dumps(summary, indent=1))
    if args.lerobot:
        write_openpi_lerobot(args.lerobot, openpi_episodes, args.render)
        print(f"{args.lerobot}: {len(openpi_episodes)} episodes in openpi's LeRobot layout", flush=True)
    return 0


def openpi_frames(steps):
    """A demo's steps as openpi's LIBERO training data has them (examples/libero's conversion of
    OpenVLA's regenerated LIBERO): no-op actions dropped, both images turned upright (180 degrees),
    state = eef position, eef axis-angle, gripper qpos (8 values, as its harness sends)."""
    frames, previous = [], None
    for st in steps:
        if not is_noop(st["action"], previous):
            frames.append({"image": np.ascontiguousarray(st["agentview_rgb"][::-1, ::-1]),
                           "wrist_image": np.ascontiguousarray(st["eye_in_hand_rgb"][::-1, ::-1]),
                           "state": np.concatenate([st["ee_pos"], st["ee_ori"], st["gripper_states"]]).astype(np.float32),
                           "actions": np.asarray(st["action"], dtype=np.float32)})
        previous = st["action"]
    return frames


# fpc's own unfinished LeRobot dataset: ROOT.partial holding this file, written as soon as lerobot has
# made the folder (LeRobotDataset.create makes it, and refuses one that exists) and removed just
# before the folder is renamed ROOT. Any other ROOT.partial is the user's, never removed.
LEROBOT_MARKER = ".fpc-partial"


def check_lerobot_target(root):
    """record --lerobot ROOT, before anything is recorded: ROOT must not exist (a file, a folder, a
    link, even a dangling one), and ROOT.partial only as an interrupted fpc run's (LEROBOT_MARKER in
    it). Returns ROOT.partial."""
    root = pathlib.Path(root)
    if os.path.lexists(root):
        what = ("a dangling link" if not os.path.exists(root) else "a link" if os.path.islink(root) else
                "a folder" if root.is_dir() else "a file")
        raise LiberoError(f"--lerobot {root}: exists ({what}); a LeRobot dataset is written into a new directory: "
                          "move it away or name another")
    partial = root.with_name(root.name + ".partial")
    if os.path.lexists(partial) and not (partial.is_dir() and not partial.is_symlink() and
                                         (partial / LEROBOT_MARKER).is_file()):
        raise LiberoError(f"--lerobot {root}: {partial} exists and is not an unfinished fpc dataset (no "
                          f"{LEROBOT_MARKER} in it); move it away or name another --lerobot")
    return partial


def remove_lerobot_leftover(root):
    """Removes ROOT.partial when it is an interrupted fpc run's (check_lerobot_target), saying so."""
    import shutil
    partial = check_lerobot_target(root)
    if os.path.lexists(partial):
        print(f"fpc.libero record: removing {partial}, an interrupted run's unfinished dataset", file=sys.stderr)
        shutil.rmtree(partial)
    return partial


def write_openpi_lerobot(root, episodes, size):
    """The demos as a LeRobot dataset in openpi's LIBERO layout (the features its
    convert_libero_data_to_lerobot.py creates: image, wrist_image, state, actions; 10 fps), written
    by the lerobot library itself, into ROOT.partial (marked as fpc's: LEROBOT_MARKER) and renamed
    at the end. The codebase version is the one the lerobot that runs this writes: v3.0 from
    .venv's 0.4.2, v2.1 from 0.3.3, and inside openpi's own environment the version its pinned
    lerobot reads. No episodes: an error, nothing written."""
    import inspect
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError:  # lerobot before 0.2 (openpi pins one of early 2025)
        from lerobot.common.datasets.lerobot_dataset import LeRobotDataset
    root = pathlib.Path(root)
    if not episodes:
        raise LiberoError(f"--lerobot {root}: no demo succeeded, so there is nothing to write; no dataset written")
    partial = remove_lerobot_leftover(root)
    features = {"image": {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channel"]},
                "wrist_image": {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channel"]},
                "state": {"dtype": "float32", "shape": (8,), "names": ["state"]},
                "actions": {"dtype": "float32", "shape": (7,), "names": ["actions"]}}
    ds = LeRobotDataset.create(repo_id="fpc/libero_expert", root=partial, robot_type="panda", fps=10,
                               features=features, use_videos=False, image_writer_threads=0)
    (partial / LEROBOT_MARKER).write_text(f"An unfinished LeRobot dataset of fpc.libero record --lerobot {root}: "
                                          "the next such run removes it.\n")
    task_argument = "task" in inspect.signature(ds.add_frame).parameters  # lerobot 0.3: add_frame(frame, task)
    for language, frames in episodes:
        for fr in frames:
            if task_argument:
                ds.add_frame(fr, language)
            else:
                ds.add_frame({**fr, "task": language})
        ds.save_episode()
    if hasattr(ds, "finalize"):  # v3.0 (lerobot 0.4); v2.x has nothing to finalize
        ds.finalize()
    (partial / LEROBOT_MARKER).unlink()
    if os.path.lexists(root):  # made while this ran: left as it is, the finished dataset kept in ROOT.partial
        raise LiberoError(f"--lerobot {root}: appeared while the dataset was written; the dataset is in {partial}")
    os.replace(partial, root)
