"""SIMPLER's WidowX tasks as fpc runs them: SimplerEnv made with the Vulkan set-up that renders on a
CPU (SwiftShader through fpc's layer, src/simpler/features_layer.cc), the stand-in for the Bridge
table SIMPLER's data lacks here, and the WidowX's actions and observations in fpc's units.
"""
import hashlib
import os
import pathlib

import numpy as np

# SimplerEnv's four WidowX (Bridge) tasks, 24 episodes each (SimplerEnv's scripts/octo_bridge.sh:
# --obj-episode-range 0 24; episode_id picks one of 12 object placements x 2 orientations).
TASKS = ("widowx_spoon_on_towel", "widowx_carrot_on_plate", "widowx_stack_cube", "widowx_put_eggplant_in_basket")
EPISODES = 24
# The tasks that stand on bridge_table_1_v1 (missing here; the eggplant's sink scene is an object).
ON_TABLE = TASKS[:3]

# The stand-in table: a box whose top is the tasks' scene_table_height (0.87 m: where they drop
# the objects onto, and the WidowX's base height), under the workspace and the robot, in the
# coordinates SIMPLER loads a Habitat stage in (y up, offset by bridge_table_1_v1's default
# scene_offset). The real overlay (real_inpainting/bridge_real_eval_1.png) still replaces what the
# third-view camera sees of it; what it changes is physics: the objects rest on it.
STAND_IN_TOP = 0.87
STAND_IN_BOUNDS = ((-0.75, -0.45, 0.0), (0.30, 0.45, STAND_IN_TOP))  # world x, y, z (m)
SCENE_OFFSET = (-2.0634, -2.8313, 0.0)  # base_env.py's default for bridge_table_1_v1
SWIFTSHADER_ICD = "/usr/lib/chromium/vk_swiftshader_icd.json"
LAYER = "VK_LAYER_FPC_simpler_features"
LAYER_MANIFEST = "VkLayer_fpc_simpler_features.json"  # built into BUILD/vulkan/ beside the layer

# The WidowX's gripper in SIMPLER: action +1 open, -1 closed (gripper_pd_joint_pos, normalized to
# the fingers' joint range, 0.014 to 0.038 m); fpc's g is 1 closed, 0 open (docs/design.md).
FINGER_OPEN, FINGER_CLOSED = 0.037, 0.015


class SimplerError(RuntimeError):
    """SIMPLER cannot run here (a missing peer, driver or layer): the message says what to do."""


def _layer_dir():
    d = os.environ.get("FPC_VULKAN_LAYER_PATH")
    if d:
        return pathlib.Path(d)
    import fpc  # the build's module: BUILD/python/fpc/__init__.py; the layer is in BUILD/vulkan/
    return pathlib.Path(fpc.__file__).resolve().parents[2] / "vulkan"


def vulkan_environment():
    """The environment variables SAPIEN 2.2 needs to render on this machine's CPU: SwiftShader as the
    driver and fpc's layer enabled. FPC_SIMPLER_DRIVER=system leaves Vulkan as the machine has it
    (a GPU's own driver needs no layer)."""
    if os.environ.get("FPC_SIMPLER_DRIVER", "swiftshader") == "system":
        return {}
    layer_dir = _layer_dir()
    manifest = layer_dir / LAYER_MANIFEST
    if not manifest.is_file():
        raise SimplerError(f"{manifest}: no such file: fpc's Vulkan layer is built where Vulkan's headers are "
                           "(scripts/setup.sh --simpler installs them, then builds); or set FPC_SIMPLER_DRIVER=system "
                           "on a machine whose own Vulkan driver SAPIEN 2.2 accepts")
    if not os.path.isfile(SWIFTSHADER_ICD):
        raise SimplerError(f"{SWIFTSHADER_ICD}: no such file: SwiftShader comes with Debian's chromium package "
                           "(scripts/setup.sh --simpler installs it)")
    layers = [p for p in os.environ.get("VK_INSTANCE_LAYERS", "").split(":") if p and p != LAYER]
    paths = [p for p in os.environ.get("VK_LAYER_PATH", "").split(":") if p and p != str(layer_dir)]
    return {"VK_ICD_FILENAMES": SWIFTSHADER_ICD, "VK_LAYER_PATH": ":".join([str(layer_dir)] + paths),
            "VK_INSTANCE_LAYERS": ":".join([LAYER] + layers)}


def _rx90_inverse(world):
    """A Habitat stage's local coordinates of world points: SIMPLER poses the stage with a quarter
    turn about x (q = [0.707, 0.707, 0, 0]: y up) and moves it by -scene_offset."""
    w = np.asarray(world, dtype=np.float64) + np.asarray(SCENE_OFFSET)
    return np.stack([w[:, 0], w[:, 2], -w[:, 1]], axis=1)


def stand_in_scene_root(root=None):
    """A scene root holding the stand-in as stages/bridge_table_1_v1.glb, made once (atomically)
    under FPC_SIMPLER_SCENES or ~/.cache/fpc/simpler_scenes, in a folder named by its geometry."""
    import trimesh
    key = hashlib.sha256(repr((STAND_IN_BOUNDS, SCENE_OFFSET)).encode()).hexdigest()[:12]
    base = root or os.environ.get("FPC_SIMPLER_SCENES") or os.path.join(os.path.expanduser("~"), ".cache", "fpc",
                                                                           "simpler_scenes")
    scene_root = pathlib.Path(base) / f"stand_in_{key}"
    glb = scene_root / "stages" / "bridge_table_1_v1.glb"
    if not glb.is_file():
        box = trimesh.creation.box(bounds=np.array(STAND_IN_BOUNDS))
        mesh = trimesh.Trimesh(_rx90_inverse(box.vertices), box.faces, process=False)
        mesh.visual.face_colors = [168, 120, 79, 255]  # SIMPLER's dummy_tabletop's wood
        glb.parent.mkdir(parents=True, exist_ok=True)
        tmp = glb.with_suffix(f".glb.{os.getpid()}.tmp")
        tmp.write_bytes(mesh.export(file_type="glb"))
        os.replace(tmp, glb)
    return scene_root


def make(task, stand_in=True, **kwargs):
    """SimplerEnv's own simpler_env.make(task, **kwargs), rendering on this machine's CPU; a task on
    bridge_table_1_v1 stands on the stand-in (stand_in=False: as SIMPLER has it, the table missing)."""
    if task not in TASKS:
        raise SimplerError(f"unknown SIMPLER task '{task}' (fpc runs the WidowX tasks: {', '.join(TASKS)})")
    os.environ.update(vulkan_environment())  # before SAPIEN makes its renderer
    try:
        import simpler_env
    except ImportError as e:
        raise SimplerError(f"SimplerEnv is not importable here ({e}): run python -m fpc.simpler on .venv-simpler's "
                           "python (scripts/setup.sh --simpler makes it; SimplerEnv is on no registry: set FPC_PEERS "
                           "to a folder holding simpler/SimplerEnv and simpler/ManiSkill2_real2sim)") from None
    # scene_root always named: simpler_env.make writes its kwargs into its module's ENVIRONMENT_MAP
    # entry, so a later make of the task in the same process would inherit an earlier one's.
    if "scene_root" not in kwargs:
        kwargs["scene_root"] = str(stand_in_scene_root()) if stand_in and task in ON_TABLE else None
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's about ManiSkill2's own env checker
        return simpler_env.make(task, **kwargs)


def quat_to_rpy(q):
    """Roll, pitch, yaw (rad, fpc's x-y-z convention) of a w, x, y, z quaternion."""
    w, x, y, z = (float(v) for v in q)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def tcp_at_base(env):
    """The WidowX's tool point in its base frame (a sapien Pose), where its actions are expressed."""
    u = env.unwrapped
    return u.agent.robot.pose.inv() * u.tcp.pose


def closure(env):
    """How shut the fingers are: 0 open, 1 closed (the mean of the two finger joints)."""
    u = env.unwrapped
    names = [j.name for j in u.agent.robot.get_active_joints()]
    q = u.agent.robot.get_qpos()
    fingers = [q[names.index(n)] for n in ("left_finger", "right_finger")]
    return float(np.clip((FINGER_OPEN - np.mean(fingers)) / (FINGER_OPEN - FINGER_CLOSED), 0.0, 1.0))


def fpc_observation(env, obs):
    """What fpc.Controller takes from a SIMPLER observation: image_0, the third-view camera as
    SIMPLER shows a policy (the real Bridge overlay behind the objects; 640 x 480), and state
    [x, y, z, roll, pitch, yaw, closure] of the tool point in the robot's base frame."""
    from simpler_env.utils.env.observation_utils import get_image_from_maniskill2_obs_dict
    pose = tcp_at_base(env)
    image = np.ascontiguousarray(get_image_from_maniskill2_obs_dict(env, obs))
    return {"image_0": image, "state": np.array([*pose.p, *quat_to_rpy(pose.q), closure(env)])}


def to_simpler_action(a):
    """fpc's action [dx, dy, dz (m), droll, dpitch, dyaw (rad), g] as SimplerEnv's policies hand it
    to the env (their `action` dict): world_vector, rot_axangle (the rotation as axis times angle,
    as SimplerEnv's Octo wrapper converts Bridge's Euler deltas), gripper +1 open / -1 closed."""
    from transforms3d.euler import euler2axangle
    a = np.asarray(a, dtype=np.float64)
    axis, angle = euler2axangle(*a[3:6])
    return {"world_vector": a[:3].copy(), "rot_axangle": np.asarray(axis) * angle,
            "gripper": np.array([1.0 - 2.0 * float(np.clip(a[6], 0.0, 1.0))]), "terminate_episode": np.array([0.0])}


def env_action(action):
    """The 7 numbers env.step takes from such a dict (SimplerEnv's evaluation loop concatenates them)."""
    return np.concatenate([action["world_vector"], action["rot_axangle"], action["gripper"]])
