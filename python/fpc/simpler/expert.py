"""A scripted expert with privileged state for SIMPLER's WidowX put-on tasks (the spoon on the towel,
the carrot on the plate, the green block on the yellow one, the eggplant in the basket): it reads
the objects' and the tool point's poses from the sim and answers fpc's action (metres and radians
in the robot's base frame, g = 1 closed), one phase after another: above the source with the
fingers turned across its long side, down, close, up, over the target, down, open, up, still.
"""
import numpy as np


STEP = 0.025  # at most this far a step (m): Bridge's teleoperated motions are about 1-2 cm a step at 5 Hz
TURN = 0.25  # at most this much yaw a step (rad)
ABOVE = 0.07  # the approach height over the source's centre (m)
CARRY = 0.10  # the tool point's height over the table while carrying (m)
TABLE = 0.87  # the tasks' table height (scene_table_height)
REACHED = 0.015  # a phase's target counts as reached when the hand is this near it (m) and the
# controller's target is on it (the hand settles up to about 1 cm from its target under load)
ON_GOAL = 0.005  # and the controller's target this near it (m; fusion smooths the deltas that bring it there)
ALIGNED = 0.06  # and its yaw within this (rad)
RIM_CLEARANCE = 0.05  # over a container's rim while carrying (m)
CLOSE_STEPS, OPEN_STEPS = 3, 3  # the fingers take about 2 steps to shut
PHASES = ("above", "down", "close", "up", "over", "lower", "open", "retreat", "still")


def _wrap_half_turn(a):
    """An angle modulo a half turn, in [-pi/2, pi/2): the fingers are symmetric."""
    return (a + np.pi / 2) % np.pi - np.pi / 2


class Expert:
    """One episode's expert; start(env) after env.reset, then act(env) each step."""

    def start(self, env):
        u = env.unwrapped
        self.env, self.phase, self.count = env, "above", 0
        self.on_table = getattr(u, "sink", None) is None  # the eggplant lies in a sink, lower than the table
        self.source, self.target = u.episode_source_obj, u.episode_target_obj
        self.source_half = np.asarray(u.episode_source_obj_bbox_world) / 2
        self.target_half = np.asarray(u.episode_target_obj_bbox_world) / 2
        self.fingers = u.agent.finger_left_link
        # The carrying height: over the table, and over the rim of the eggplant task's sink (an
        # object of that scene, its top from its model's bounding box) with room for what hangs
        # from the fingers.
        self.carry_z = TABLE + CARRY
        sink = getattr(u, "sink", None)
        if sink is not None:
            rim = sink.pose.p[2] + u.model_db[u.sink_id]["bbox"]["max"][2]
            self.carry_z = max(self.carry_z, rim + RIM_CLEARANCE + self.source_half[2])
        self.phases = []  # the phase of each step, for the record

    def _yaw_error(self):
        """How far to turn about the vertical so that the fingers close across the source's long side
        (its model's x axis; the cubes are square, so any turn of a quarter is as good)."""
        opening = self.fingers.pose.to_transformation_matrix()[:3, 1]
        across = self.source.pose.to_transformation_matrix()[:3, 1]
        return _wrap_half_turn(np.arctan2(across[1], across[0]) - np.arctan2(opening[1], opening[0]))

    def _goal(self):
        """The phase's target point of the tool point (world, m), whether to turn, and g."""
        s, t = self.source.pose.p, self.target.pose.p
        grasp_z = max(s[2], TABLE + 0.012) if self.on_table else s[2]
        if self.phase == "above":
            return np.array([s[0], s[1], grasp_z + ABOVE]), True, 0.0
        if self.phase == "down":
            return np.array([s[0], s[1], grasp_z]), True, 0.0
        if self.phase in ("close", "up"):
            here = self.tcp_world()
            z = here[2] if self.phase == "close" else self.carry_z
            return np.array([here[0], here[1], z]), False, 1.0
        if self.phase == "over":
            return np.array([t[0], t[1], self.carry_z]), False, 1.0
        if self.phase == "lower":
            z = t[2] + self.target_half[2] + self.source_half[2] + 0.02
            return np.array([t[0], t[1], z]), False, 1.0
        here = self.tcp_world()
        if self.phase == "open":
            return here, False, 0.0
        if self.phase == "retreat":
            return np.array([here[0], here[1], self.carry_z]), False, 0.0
        return here, False, 0.0

    def tcp_world(self):
        return np.asarray(self.env.unwrapped.tcp.pose.p, dtype=np.float64)

    def act(self):
        """fpc's action for this step: [dx, dy, dz, droll, dpitch, dyaw, g], base frame."""
        return self.plan(1)[0]

    def plan(self, horizon):
        """This step's action and the `horizon` - 1 after it, as far as this phase goes."""
        goal, turn, g = self._goal()
        error = goal - self.tcp_world()
        yaw = self._yaw_error() if turn else 0.0
        on_goal = np.linalg.norm(self._to_target(goal)) < ON_GOAL
        reached = on_goal and np.linalg.norm(error) < REACHED and abs(yaw) < ALIGNED
        self.count += 1
        advance = {"above": reached, "down": reached, "close": self.count > CLOSE_STEPS,
                   "up": reached, "over": reached, "lower": reached, "open": self.count > OPEN_STEPS,
                   "retreat": reached, "still": False}[self.phase]
        self.phases.append(self.phase)
        if advance:
            self.phase, self.count = PHASES[PHASES.index(self.phase) + 1], 0
            goal, turn, g = self._goal()
            error = goal - self.tcp_world()
            yaw = self._yaw_error() if turn else 0.0
        # The WidowX's controller moves a target pose by each action's delta (use_target): the delta
        # is taken from that target, not from where the hand lags behind it, so it does not overshoot.
        # The chunk is the plan: the way to the phase's goal cut into steps of at most STEP (and TURN),
        # so that what an earlier call planned for a step is what a later one asks for it.
        move, chunk = self._to_target(goal), []
        for _ in range(horizon):
            norm = np.linalg.norm(move)
            step = move if norm <= STEP else move * (STEP / norm)
            turn_step = float(np.clip(yaw, -TURN, TURN))
            chunk.append([*step, 0.0, 0.0, turn_step, g])
            move, yaw = move - step, yaw - turn_step
        return np.array(chunk)

    def _to_target(self, goal):
        """From the arm controller's target to a world point, in the base frame."""
        u = self.env.unwrapped
        target = u.agent.controller.controllers["arm"]._target_pose.p
        return u.agent.robot.pose.inv().transform(sapien_pose(goal)).p - target


def sapien_pose(p):
    import sapien.core as sapien
    return sapien.Pose(np.asarray(p, dtype=np.float64))

