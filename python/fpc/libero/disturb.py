"""The paper's motion disturbance on LIBERO (Table 7's last rows; fpc eval's +perturb on fpc's own
suite): at a keyframe, once per gripper change and before the supervisor looks, the end effector
is carried away by a random offset and the episode goes on from there.

As fpc's suite does it (src/sim/perturbation.cc): the offset's length is uniform in [low, high]
metres (the paper's [0.01, 0.1]), its direction uniform in the table's plane, drawn from the
episode's own generator (its task and init state), so every configuration of an episode meets the
same offsets in the same order. LIBERO has no target to move as fpc's gantry has: its own
controller (OSC) carries the hand there, the gripper held as last commanded and the orientation
kept, at most MAX_STEPS control steps until it is within TOLERANCE, then SETTLE_STEPS still. Those
steps are the disturbance's, not the policy's: they are not counted against the episode's step
limit, and the image the supervisor is shown is the one after them.
"""
import time

import numpy as np

from .checks import LiberoError
from .loop import OSC_TRANSLATION, fpc_observation


def parse_perturb(text):
    """--perturb MIN:MAX (metres; one number for both) -> (MIN, MAX); 0, none or "" -> (0, 0): no
    disturbance at all, as `fpc eval --perturb` reads them."""
    if str(text) in ("0", "none", ""):
        return 0.0, 0.0
    try:
        parts = [float(v) for v in str(text).split(":")]
    except ValueError:
        parts = []
    if len(parts) == 1:
        parts *= 2
    if len(parts) != 2 or not (0 <= parts[0] <= parts[1] <= 0.5):
        raise LiberoError(f"--perturb {text!r}: expected MIN:MAX metres with 0 <= MIN <= MAX <= 0.5 (the paper's "
                          "0.01:0.1)")
    return parts[0], parts[1]


class Disturbance:
    MAX_STEPS = 30  # control steps to carry the hand (LIBERO's OSC reaches a 0.05 m step's delta over several)
    TOLERANCE = 0.005  # m from the displaced point
    SETTLE_STEPS = 3  # still, once there

    def __init__(self, low=0.01, high=0.1):
        self.low, self.high = low, high
        self.env = self.rng = self.obs = None
        self.gripper = -1.0  # LIBERO's command, -1 open / +1 closed: the last action sent
        self.count, self.offsets, self.steps = 0, [], 0
        self.seconds = 0.0  # spent displacing the hand (physics and drawing): the loop's, not fpc's

    def start(self, env, seed, cameras, obs, slack=10 ** 9):
        """A new episode, at LIBERO's observation `obs`: its generator from `seed` (the episode's
        scene seed); at most `slack` control steps of disturbance in all (robosuite ends an episode
        at its horizon, which the warm-up and the step limit already use part of)."""
        self.env, self.cameras, self.obs, self.slack = env, cameras, obs, slack
        self.rng = np.random.default_rng([int(seed), 31])
        self.gripper, self.count, self.offsets, self.steps = -1.0, 0, [], 0

    def sent(self, action, obs):
        """The loop's action of this step and LIBERO's observation after it."""
        self.gripper, self.obs = float(action[6]), obs

    def __call__(self):
        """fpc.Controller's disturb(): displaces the hand, returns the observation then (None, no
        disturbance, once the episode's slack is spent)."""
        if self.slack - self.steps < self.MAX_STEPS + self.SETTLE_STEPS:
            return None
        t0 = time.perf_counter()
        u = self.rng.uniform(size=2)
        magnitude, phi = self.low + (self.high - self.low) * u[0], 2 * np.pi * u[1]
        offset = magnitude * np.array([np.cos(phi), np.sin(phi), 0.0])
        target = np.asarray(self.obs["robot0_eef_pos"], dtype=np.float64) + offset
        obs, steps = self.obs, 0
        for _ in range(self.MAX_STEPS):
            error = target - np.asarray(obs["robot0_eef_pos"])
            if np.linalg.norm(error) < self.TOLERANCE:
                break
            obs, _, _, _ = self.env.step([*np.clip(error / OSC_TRANSLATION, -1.0, 1.0), 0.0, 0.0, 0.0, self.gripper])
            steps += 1
        for _ in range(self.SETTLE_STEPS):
            obs, _, _, _ = self.env.step([0.0] * 6 + [self.gripper])
            steps += 1
        self.obs = obs
        self.count += 1
        self.steps += steps
        self.offsets.append([round(float(v), 4) for v in offset[:2]])
        out = fpc_observation(obs, self.cameras)
        self.seconds += time.perf_counter() - t0
        return out

    def record(self):
        """The episode record's fields: how many, the offsets drawn (x, y in m), the steps they took."""
        return {"disturbances": self.count, "disturbance_offsets": self.offsets, "disturbance_steps": self.steps}
