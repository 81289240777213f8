"""The scripted experts, with privileged simulator state (object geometry from MuJoCo, the goal
from the task's BDDL file), and an expert's episode as openpi's harness runs it.

The expert: with the gripper open, above the object's grasp point (its top; for an object wider than
the open gripper, offset sideways so that one finger goes inside its rim), down, close, up, above the target
(the goal's second argument: a plate, a basket's contain region, a fixture's region site), down, open, up. Positions are
tracked with LIBERO's OSC_POSE controller's delta actions (0.05 m per unit), orientation held.
A phase that cannot reach its waypoint (an object in the way) moves on after 60 steps (or its own limit).
A knob goal (TurnOn a fixture on a vertical hinge: libero_goal's stove) is TurnOnExpert's: the open
gripper over the lever, which it sweeps round the hinge. An object wider than the open gripper both
ways going to a region of the table (libero_goal's plate) is PushExpert's: the open gripper in the
dish pushes it there. Other goals (open a drawer, two goals at once) have no expert and are named
as refused.
"""
import json

import numpy as np

from .env import DUMMY_ACTION, WAIT_STEPS, reset_scene


def _subtree(model, body):
    out = [body]
    for child in range(model.nbody):
        if child != body and model.body_parentid[child] == body:
            out += _subtree(model, child)
    return out


def _site_id(model, name):
    for i in range(model.nsite):
        if model.site_id2name(i) == name:
            return i
    return None


def geom_boxes(model, data, bodies):
    """The world-frame bounding boxes (lo, hi) of the colliding geoms of `bodies`."""
    for g in range(model.ngeom):
        if model.geom_bodyid[g] in bodies and model.geom_contype[g] + model.geom_conaffinity[g] > 0:
            rot = data.geom_xmat[g].reshape(3, 3)
            box = model.geom_aabb[g]
            centre, half = data.geom_xpos[g] + rot @ box[:3], np.abs(rot) @ box[3:]
            yield centre - half, centre + half


def extent(env, name):
    """The world-frame bounding box (lo, hi) of an object's colliding geoms, or of a region's site
    (a fixture's region in a goal: the stove's cook region, the cabinet's top side)."""
    e = env.env
    model, data = e.sim.model, e.sim.data
    if name not in e.obj_body_id:
        site = _site_id(model, name)
        if site is None:
            raise ValueError(f"LIBERO has no object or region {name!r}")
        return data.site_xpos[site] - model.site_size[site], data.site_xpos[site] + model.site_size[site]
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for glo, ghi in geom_boxes(model, data, set(_subtree(model, e.obj_body_id[name]))):
        lo, hi = np.minimum(lo, glo), np.maximum(hi, ghi)
    if not np.all(np.isfinite(lo)):
        raise ValueError(f"LIBERO object {name!r} has no colliding geoms")
    return lo, hi


def pick_place_goal(env):
    """(object, target) of a goal `(On obj target)` or `(In obj target_contain_region)`, or None."""
    goal = env.env.parsed_problem["goal_state"]
    if len(goal) != 1 or goal[0][0].lower() not in ("on", "in") or len(goal[0]) != 3:
        return None
    obj, target = goal[0][1], goal[0][2]
    for suffix in ("_contain_region",):
        if target.endswith(suffix):
            target = target[: -len(suffix)]
    if obj not in env.env.obj_body_id:
        return None
    if target not in env.env.obj_body_id and _site_id(env.env.sim.model, target) is None:
        return None
    return obj, target


def grasp_point(lo, hi, grasp_offset=None):
    """The expert's grasp point of an object's bounding box, and its sideways offset: wider than the
    open gripper (8 cm, fingers closing along y), the rim, 1.5 cm in from the object's edge; else
    its middle. 2.5 cm below the top, but the fingertips (1.1 cm below the end effector) clear of
    the table."""
    centre = (lo + hi) / 2
    offset = grasp_offset
    if offset is None:
        offset = (hi[1] - lo[1]) / 2 - 0.015 if hi[1] - lo[1] > 0.07 else 0.0
    return np.array([centre[0], centre[1] + offset, max(hi[2] - 0.025, lo[2] + 0.02)]), offset


# The Panda's open hand: the fingers 8 cm apart, each finger's pad FINGER_PAD from the end effector.
GRIPPER_OPEN = 0.08  # m
FINGER_PAD = 0.038  # m


class WaypointExpert:
    """Waypoints in the world frame, tracked with OSC deltas (see the module's docstring); a
    subclass plans them (_plan: a list of (position, gripper -1 open / +1 closed, tolerance m,
    minimum steps[, steps before it moves on if the waypoint is not reached: stall_steps])) from
    the scene as it is at the episode's first action. A position may be a
    function of the observation giving the error to close instead (a waypoint that moves with the
    scene: PushExpert's push)."""

    def __init__(self, env, gain=1.5, stall_steps=60):
        self.env, self.gain, self.stall_steps = env, gain, stall_steps
        self.phase, self.t_phase, self.waypoints = 0, 0, None

    def act(self, obs):
        if self.waypoints is None:
            self.waypoints = self._plan()
        if self.phase >= len(self.waypoints):
            return np.array(DUMMY_ACTION)
        target, grip, tol, min_steps, *stall = self.waypoints[self.phase]
        self.t_phase += 1
        err = target(obs) if callable(target) else target - obs["robot0_eef_pos"]
        limit = stall[0] if stall else self.stall_steps
        if (np.linalg.norm(err) < tol and self.t_phase >= min_steps) or self.t_phase > limit:
            self.phase, self.t_phase = self.phase + 1, 0
        action = np.zeros(7)
        action[:3] = np.clip(err / 0.05 * self.gain, -1.0, 1.0)
        action[6] = grip
        return action


class PickPlaceExpert(WaypointExpert):
    """A goal (On obj target) or (In obj target): above the grasp point, down, close, up, above the
    target, down, open, up."""

    def __init__(self, env, obj, target, grasp_offset=None, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.obj, self.target, self.grasp_offset = obj, target, grasp_offset

    def _plan(self):
        lo, hi = extent(self.env, self.obj)
        tlo, thi = extent(self.env, self.target)
        tcentre = (tlo + thi) / 2
        grasp, offset = grasp_point(lo, hi, self.grasp_offset)
        place = np.array([tcentre[0], tcentre[1] + offset, thi[2] + (grasp[2] - lo[2]) + 0.01])
        up = np.array([0.0, 0.0, 1.0])
        return [(grasp + 0.12 * up, -1, 0.01, 0), (grasp, -1, 0.006, 0), (grasp, 1, 1.0, 12),
                (grasp + 0.18 * up, 1, 0.02, 0), (place + 0.12 * up, 1, 0.02, 0), (place, 1, 0.01, 0),
                (place, -1, 1.0, 10), (place + 0.10 * up, -1, 0.02, 0)]


def turn_on_goal(env):
    """The fixture of a goal (TurnOn fixture) whose joint is one hinge about the world's vertical
    (a knob turned in the table's plane: libero_goal's stove), or None."""
    goal = env.env.parsed_problem["goal_state"]
    if len(goal) != 1 or goal[0][0].lower() != "turnon" or len(goal[0]) != 2:
        return None
    fixture = goal[0][1]
    try:
        joints = env.env.get_object(fixture).joints
    except (KeyError, AttributeError):
        return None
    model = env.env.sim.model
    if len(joints) != 1:
        return None
    j = model.joint_name2id(joints[0])
    if model.jnt_type[j] != 3 or abs(abs(env.env.sim.data.xaxis[j][2]) - 1.0) > 1e-6:  # 3: mjJNT_HINGE
        return None
    return fixture


class TurnOnExpert(WaypointExpert):
    """A goal (TurnOn fixture), the fixture a lever knob on a vertical hinge: the open gripper comes
    down over the lever's longer arm, 3/4 of the way out, the lever between its fingers, then
    sweeps an arc of TURN_SWEEP rad about the hinge in the direction that turns it on (LIBERO's
    turn-on range is the joint's positive side), the finger behind the lever pushing it round, and
    goes up. The lever lies along the world's x at the start (libero_goal's flat stove: arms of
    5.2 cm and 4.0 cm from the hinge). The gaps and the sweep were chosen on init states 0-9 of
    libero_goal's task 7 (docs/libero-notes.md)."""

    TURN_SWEEP = 1.4  # rad: past LIBERO's 0.5, the lever lagging the hand by about 0.5
    HEIGHT = 0.035  # m, the end effector over the hinge's anchor (the fingertips 1.3 cm lower)
    START_GAP = 0.012  # m from the pushing finger's pad to the lever's face as the hand comes down
    SWEEP_GAP = 0.022  # the same, in the lever's frame, as the hand sweeps

    def __init__(self, env, fixture, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.fixture = fixture

    def _plan(self):
        e = self.env.env
        model, data = e.sim.model, e.sim.data
        j = model.joint_name2id(e.get_object(self.fixture).joints[0])
        anchor, sign = np.array(data.xanchor[j]), float(np.sign(data.xaxis[j][2]))
        body = model.jnt_bodyid[j]
        boxes = [(glo - anchor, ghi - anchor) for glo, ghi in geom_boxes(model, data, {body})]
        # The lever: the knob's geoms that stand above halfway between its lowest and highest tops
        # (the stove's knob body also holds the flat ring it turns in).
        tops = [b[1][2] for b in boxes]
        lever = [b for b in boxes if b[1][2] > (min(tops) + max(tops)) / 2]
        lo, hi = np.min([b[0] for b in lever], axis=0), np.max([b[1] for b in lever], axis=0)
        arm = lo[0] if -lo[0] >= hi[0] else hi[0]  # the longer arm along x, signed
        # The arm's end moves towards y's side `d` as the knob turns on; the finger on the other
        # side pushes the lever's face there (open, its pad FINGER_PAD from the hand's middle).
        d = sign * np.sign(arm)
        face = hi[1] if d < 0 else lo[1]
        start = np.array([0.75 * arm, face + d * (FINGER_PAD - self.START_GAP), self.HEIGHT])
        sweep = np.array([0.75 * arm, face + d * (FINGER_PAD - self.SWEEP_GAP), self.HEIGHT])
        up = np.array([0.0, 0.0, 0.10])

        def turned(p, th):
            c, s_ = np.cos(sign * th), np.sin(sign * th)
            return anchor + np.array([c * p[0] - s_ * p[1], s_ * p[0] + c * p[1], p[2]])

        arc = [turned(sweep, th) for th in np.linspace(0.0, self.TURN_SWEEP, 7)]
        return ([(anchor + start + up, -1, 0.01, 0), (anchor + start, -1, 0.006, 0)] +
                [(p, -1, 0.008, 0) for p in arc] + [(arc[-1] + up, -1, 0.02, 0)])


def is_push(env, obj, target):
    """Whether a pick-and-place goal (On obj target) is a push: the target one of the table's own
    regions (a site with no parent fixture) and the object wider than the open gripper both ways
    (libero_goal's plate). An object a hand cannot close across, going somewhere on the table, is
    pushed there."""
    site = env.env.object_sites_dict.get(target)
    if site is None or getattr(site, "parent_name", "") is not None:
        return False
    lo, hi = extent(env, obj)
    return min(hi[:2] - lo[:2]) > GRIPPER_OPEN


class PushExpert(WaypointExpert):
    """A goal (On obj region) that is_push takes for a push (libero_goal's "push the plate to the front of
    the stove"): the open gripper comes down into the dish at its middle, the fingertips under its
    rim, and pushes it from inside towards the region's middle, the leading finger against the rim
    ahead; the push follows the object, the hand moving by what is left between the object's body
    (where LIBERO's On looks) and the region's middle, until that is within PUSH_TOLERANCE; then
    up. The finger ahead (the fingers lie along the world's y) is held on the line from the body
    along the push, so that the push goes through the object's middle; without that the plate
    turned off its line. (From behind, the far side of a plate is out of the arm's reach with the
    hand held upright.) The gripper never closes: these episodes have no keyframe. HEIGHT and
    LATERAL were chosen on init states 0-9 of libero_goal's task 5 (docs/libero-notes.md)."""

    HEIGHT = 0.017  # m, the end effector over the object's bottom (the fingertips 0.6 cm over it)
    PUSH_TOLERANCE = 0.01  # m
    LATERAL = 1.0  # the gain that keeps the finger ahead on the push's line
    PUSH_STEP = 0.015  # m: the push's error is cut to this (a slow push: 0.45 of OSC's full step)

    def __init__(self, env, obj, region, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.obj, self.region = obj, region

    def _body(self):
        e = self.env.env
        return np.array(e.sim.data.body_xpos[e.obj_body_id[self.obj]])

    def _plan(self):
        lo, _ = extent(self.env, self.obj)
        rlo, rhi = extent(self.env, self.region)
        goal = (rlo + rhi) / 2
        start = self._body()
        start[2] = lo[2] + self.HEIGHT
        up = np.array([0.0, 0.0, 0.10])

        def push(obs):
            body = self._body()
            err = goal - body
            err[2] = 0.0
            n = np.linalg.norm(err)
            u = err / max(n, 1e-6)
            if n > self.PUSH_STEP:
                err *= self.PUSH_STEP / n
            lead = obs["robot0_eef_pos"] + np.array([0.0, FINGER_PAD * np.sign(u[1]), 0.0]) - body
            lead[2] = 0.0
            err -= self.LATERAL * (lead - u * (lead @ u))
            err[2] = start[2] - obs["robot0_eef_pos"][2]
            return err

        lifted = None

        def lift(obs):  # straight up from where the push ended
            nonlocal lifted
            if lifted is None:
                lifted = obs["robot0_eef_pos"] + up
            return lifted - obs["robot0_eef_pos"]

        return [(start + up, -1, 0.01, 0), (start, -1, 0.006, 0), (push, -1, self.PUSH_TOLERANCE, 0, 220),
                (lift, -1, 0.02, 0)]


def make_expert(env, grasp_offset=None):
    """The scripted expert for the task's goal, or (None, why not)."""
    goal = pick_place_goal(env)
    if goal is not None:
        if is_push(env, *goal):
            return PushExpert(env, *goal), ""
        return PickPlaceExpert(env, *goal, grasp_offset=grasp_offset), ""
    fixture = turn_on_goal(env)
    if fixture is not None:
        return TurnOnExpert(env, fixture), ""
    return None, "not a pick-and-place, knob or push goal: " + json.dumps(env.env.parsed_problem["goal_state"])


def run_episode(env, init_state, max_steps, grasp_offset=None, observe=None, scene=None):
    """One episode as openpi's harness runs it (reset, init state, 10 warm-up steps, then at most
    max_steps actions, ending at success), the scene seeded with `scene` (scene_seed).
    observe(obs, action) sees each observation with the action taken from it. Returns
    dict(success, steps, actions, reason)."""
    reset_scene(env, scene)
    obs = env.set_init_state(init_state)
    for _ in range(WAIT_STEPS):
        obs, _, _, _ = env.step(DUMMY_ACTION)
    expert, why = make_expert(env, grasp_offset)
    if expert is None:
        return {"success": False, "steps": 0, "actions": [], "reason": why}
    actions = []
    for t in range(max_steps):
        a = expert.act(obs)
        actions.append([float(x) for x in a])
        if observe:
            observe(obs, a)
        obs, _, done, _ = env.step(a.tolist())
        if done:
            return {"success": True, "steps": t + 1, "actions": actions, "reason": ""}
    why = ("every waypoint reached, LIBERO's goal not met" if expert.phase >= len(expert.waypoints)
           else f"stopped in phase {expert.phase} of {len(expert.waypoints)}")
    return {"success": False, "steps": max_steps, "actions": actions, "reason": f"not done in {max_steps} steps ({why})"}
