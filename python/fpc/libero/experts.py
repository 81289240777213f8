"""The scripted experts, with privileged simulator state (object geometry from MuJoCo, the goal
from the task's BDDL file), and an expert's episode as openpi's harness runs it.

The expert: with the gripper open, above the object's grasp point (its top; for an object wider than
the open gripper, offset sideways so that one finger goes inside its rim; where the hand has no room
there, another grasp: grasps.choose_grasp, the hand turned and its fingers set before it goes
down), down, close, out from under anything that overhangs it (slide_out: an opened drawer's front),
up, above the target (the goal's second argument: a plate, a basket's contain region, a fixture's
region site; into a drawer's region, down to its floor, in the part of it the drawer above does not
cover), down, open, up; the object's body, which LIBERO's checks look at, over the target's
middle. Positions are tracked with LIBERO's OSC_POSE controller's delta
actions (0.05 m per unit), orientation held, or turned to a waypoint's orientation where it has one.
A phase that cannot reach its waypoint (an object in the way) moves on after 60 steps (or its own
limit). A knob goal (TurnOn a fixture on a vertical hinge: libero_goal's stove) is TurnOnExpert's: the
open gripper over the lever, which it sweeps round the hinge. An object wider than the open gripper
both ways going to a region of the table (libero_goal's plate) is PushExpert's: the open gripper in
the dish pushes it there. A drawer's Open or Close is articulated.DrawerExpert's, a hinged door's Close
articulated.DoorCloseExpert's; a goal of several predicates (or one that needs a drawer opened
first) is chains.ChainExpert's, one of these a predicate. Other goals (a hinged door opened) have no
expert and are named as refused.
"""
import numpy as np

from .env import DUMMY_ACTION, WAIT_STEPS, reset_scene
from .grasps import FINGER_PAD, GRIPPER_OPEN, choose_grasp, grasp_point, hold_opening  # noqa: F401
from .reach import _site_id, _subtree, extent, geom_boxes, robot_bodies, rotation_error  # noqa: F401


def pick_place_goal(env):
    """(object, target) of a one-predicate goal `(On obj target)` or `(In obj target_contain_region)`,
    or None."""
    goal = env.env.parsed_problem["goal_state"]
    return pick_place_predicate(env, goal[0]) if len(goal) == 1 else None


def pick_place_predicate(env, predicate):
    """(object, target) of a predicate `(On obj target)` or `(In obj region)`, or None. A contain
    region names its object (the basket's) where the object is one; else the region's site."""
    if predicate[0].lower() not in ("on", "in") or len(predicate) != 3:
        return None
    obj, target = predicate[1], predicate[2]
    if target.endswith("_contain_region") and target[: -len("_contain_region")] in env.env.obj_body_id:
        target = target[: -len("_contain_region")]
    if obj not in env.env.obj_body_id:
        return None
    if target not in env.env.obj_body_id and _site_id(env.env.sim.model, target) is None:
        return None
    return obj, target


class WaypointExpert:
    """Waypoints in the world frame, tracked with OSC deltas (see the module's docstring); a
    subclass plans them (_plan: a list of (position, gripper -1 open / +1 closed, tolerance m,
    minimum steps[, steps before it moves on if the waypoint is not reached: stall_steps, or None
    for the default[, the hand's orientation, a world rotation matrix, tracked too; None: held]]))
    from the scene as it is at the expert's first action. A position may be a function of the
    observation giving the error to close instead (a waypoint that moves with the scene:
    PushExpert's push)."""

    ROTATION_TOLERANCE = 0.05  # rad
    ROTATION_GAIN = 1.0  # OSC's rotation unit is 0.5 rad: at 1.0 the goal is the target (within 0.5 rad)

    def __init__(self, env, gain=1.5, stall_steps=60):
        self.env, self.gain, self.stall_steps = env, gain, stall_steps
        self.phase, self.t_phase, self.waypoints = 0, 0, None

    @property
    def done(self):
        return self.waypoints is not None and self.phase >= len(self.waypoints)

    def where(self):
        """Where the expert stopped, for a failed episode's reason."""
        if self.waypoints is None:
            return "never started"
        return "every waypoint reached" if self.done else f"stopped in phase {self.phase} of {len(self.waypoints)}"

    def hand_rotation(self):
        e = self.env.env
        return e.sim.data.site_xmat[e.robots[0].eef_site_id].reshape(3, 3)

    def act(self, obs):
        if self.waypoints is None:
            self.waypoints = self._plan()
        if self.phase >= len(self.waypoints):
            return np.array(DUMMY_ACTION)
        target, grip, tol, min_steps, *rest = self.waypoints[self.phase]
        limit = rest[0] if rest and rest[0] is not None else self.stall_steps
        rotation = rest[1] if len(rest) > 1 else None
        self.t_phase += 1
        err = target(obs) if callable(target) else target - obs["robot0_eef_pos"]
        turn = np.zeros(3) if rotation is None else rotation_error(rotation, self.hand_rotation())
        reached = np.linalg.norm(err) < tol and np.linalg.norm(turn) < self.ROTATION_TOLERANCE
        if np.linalg.norm(turn) < self.ROTATION_TOLERANCE:  # zero: OSC holds its last goal orientation
            turn = np.zeros(3)
        if (reached and self.t_phase >= min_steps) or self.t_phase > limit:
            self.phase, self.t_phase = self.phase + 1, 0
        action = np.zeros(7)
        action[:3] = np.clip(err / 0.05 * self.gain, -1.0, 1.0)
        action[3:6] = np.clip(turn / 0.5 * self.ROTATION_GAIN, -1.0, 1.0)
        action[6] = grip(obs) if callable(grip) else grip
        return action


class PickPlaceExpert(WaypointExpert):
    """A goal (On obj target) or (In obj target): above the grasp point, down, close, up, above the
    target, down, open, up; the grasp is choose_grasp's, the hand turned about the vertical and its
    fingers opened only part way where that grasp needs it."""

    def __init__(self, env, obj, target, grasp_offset=None, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.obj, self.target, self.grasp_offset = obj, target, grasp_offset
        self.reference = None  # the hand's orientation when the grasp begins (None: as it is at the plan)
        self.slot = None  # (k, n): the k-th of n objects a chain puts in the same region

    DEEP = 0.05  # m: a region whose top is this far over its floor is a container (a drawer): the object
    # goes down to its floor, not to its top
    SLOT_MARGIN = 0.01  # m
    ASIDE = 0.005  # m
    SET_STEPS = 15  # steps the hand stays where it is while it turns and its fingers close part way
    CARRY_CLEARANCE = 0.03  # m

    def _plan(self):
        lo, hi = extent(self.env, self.obj)
        tlo, thi = extent(self.env, self.target)
        tcentre = (tlo + thi) / 2 + self._slot_offset(tlo, thi, lo, hi)
        floor = region_floor(self.env, self.target)
        deep = floor is not None and thi[2] - floor > self.DEEP  # a drawer's region: down to its floor
        bottom = floor if deep else thi[2]

        # LIBERO's On and In look at the object's body position, not its box's middle (a moka pot's
        # handle draws the box's middle off its body): the body goes to the target's middle, where
        # the two are more than ASIDE apart (the bowls' and the cans' places, and so their demos, as
        # they were).
        body = self.env.env.sim.data.body_xpos[self.env.env.obj_body_id[self.obj]]
        aside = (lo + hi)[:2] / 2 - body[:2]
        if np.linalg.norm(aside) <= self.ASIDE:
            aside = np.zeros(2)
        if deep:  # into the part of a drawer that nothing overhangs (the drawer above it), its middle in the region
            size = hi - lo
            at = np.array([tcentre[0] + aside[0], tcentre[1] + aside[1], bottom + size[2] / 2])
            tcentre = tcentre + slide_out(self.env, self.obj, at - size / 2, at + size / 2, 0.15,
                                          within=(tlo[:2] + aside + 0.01, thi[:2] + aside - 0.01))

        def place_of(grasp, offset):
            return np.array([tcentre[0] + offset[0] + aside[0], tcentre[1] + offset[1] + aside[1],
                             bottom + (grasp[2] - lo[2]) + 0.01])

        grasp, offset, rotation, opening = choose_grasp(self.env, self.obj, self.grasp_offset, self.reference,
                                                        place_of if deep else None)
        place = place_of(grasp, offset)
        up = np.array([0.0, 0.0, 1.0])
        lift, over = grasp + 0.18 * up, place + 0.12 * up
        if deep:  # over a container's walls: the object's bottom CARRY_CLEARANCE over their tops
            over[2] = max(over[2], walls_top(self.env, self.target, place, hi - lo) + (grasp[2] - lo[2]) +
                          self.CARRY_CLEARANCE)
            lift[2] = max(lift[2], over[2])
        open_ = -1 if opening is None else hold_opening(self.env, opening)
        out = slide_out(self.env, self.obj, lo, hi, lift[2] - grasp[2])
        plan = [(grasp + 0.12 * up, open_, 0.01, 0), (grasp, open_, 0.006, 0), (grasp, 1, 1.0, 12)]
        if rotation is not None or opening is not None:  # turned and the fingers part way closed where
            plan.insert(0, (Stay(), open_, 1.0, self.SET_STEPS))  # the hand is, before it goes down to the grasp
        if np.any(out):  # from under what overhangs it (an opened drawer above it): out first, then up
            plan.append((grasp + out + 0.005 * up, 1, 0.01, 0))
            lift = lift + out
        plan += [(lift, 1, 0.02, 0), (over, 1, 0.02, 0), (place, 1, 0.01, 0),
                 (place, -1, 1.0, 10), (place + 0.10 * up, -1, 0.02, 0)]
        return plan if rotation is None else [w + (None, rotation) for w in plan]

    def _slot_offset(self, tlo, thi, lo, hi):
        """Where in a region several objects of a chain go (slot = (k, n)): the k-th of n spread
        along the horizontal axis the object is narrower on, SLOT_MARGIN in from the region's
        edges (LIBERO's On and In look at the object's middle in the region); else none."""
        if self.slot is None or self.slot[1] < 2 or self.target in self.env.env.obj_body_id:
            return np.zeros(3)
        k, n = self.slot
        axis = 0 if hi[0] - lo[0] <= hi[1] - lo[1] else 1
        half = (thi[axis] - tlo[axis]) / 2 - self.SLOT_MARGIN
        out = np.zeros(3)
        out[axis] = -half + 2 * half * k / (n - 1)
        return out


class Stay:
    """A waypoint's error that keeps the hand where it was when the waypoint began (OSC's zero
    delta would let a turning hand drift: its goal is reset to the hand's place at every step)."""

    def __init__(self):
        self.at = None

    def __call__(self, obs):
        if self.at is None:
            self.at = np.array(obs["robot0_eef_pos"])
        return self.at - obs["robot0_eef_pos"]


SLIDE_STEP = 0.01  # m: slide_out's distances, up to SLIDE_MAX, every 45 degrees
SLIDE_MAX = 0.12


def slide_out(env, obj, lo, hi, rise, within=None):
    """The least horizontal move (m, a world vector; zero where none is needed) that takes an
    object's bounding box (lo, hi: where it is, or where it is to go) from under every colliding
    geom (their world boxes; the robot's and the object's own aside) that overhangs it: one whose
    bottom is over the box's top (within 5 mm) and under its top raised by `rise`, and whose
    footprint overlaps the box's (a drawer's walls about an object in it are not over it). An
    object under an opened drawer's front is slid out before it is lifted, one going into a
    drawer half under the drawer above it goes into its open part; on an open table nothing moves.
    With `within` ((x, y) lo, hi), only moves that keep the box's middle in it are taken."""
    e = env.env
    model, data = e.sim.model, e.sim.data
    skip = set(_subtree(model, e.obj_body_id[obj])) | robot_bodies(model)
    above = [(glo, ghi) for glo, ghi in geom_boxes(model, data, set(range(model.nbody)) - skip)
             if hi[2] - 0.005 < glo[2] < hi[2] + rise]
    shrink = 0.002
    middle = (lo[:2] + hi[:2]) / 2

    def clear(d):
        a, b = lo[:2] + d + shrink, hi[:2] + d - shrink
        if within is not None and not (np.all(middle + d >= within[0]) and np.all(middle + d <= within[1])):
            return False
        return not any(np.all(glo[:2] < b) and np.all(ghi[:2] > a) for glo, ghi in above)

    if clear(np.zeros(2)):
        return np.zeros(3)
    for dist in np.arange(SLIDE_STEP, SLIDE_MAX + 1e-9, SLIDE_STEP):
        for deg in range(0, 360, 45):
            d = dist * np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])
            if clear(d):
                return np.array([d[0], d[1], 0.0])
    return np.zeros(3)


def walls_top(env, name, place, size):
    """The highest top of the colliding geoms of a region's fixture within an object's footprint
    (`size`) about `place` (the walls the object must clear on its way in)."""
    e = env.env
    model, data = e.sim.model, e.sim.data
    site = _site_id(model, name)
    top = place[2]
    for glo, ghi in geom_boxes(model, data, set(_subtree(model, model.body_rootid[model.site_bodyid[site]]))):
        if np.all(glo[:2] <= place[:2] + size[:2] / 2) and np.all(ghi[:2] >= place[:2] - size[:2] / 2):
            top = max(top, ghi[2])
    return top


def region_floor(env, name):
    """The floor of a region that lies in a fixture (a drawer's region): the top of the highest
    colliding geom of the site's body under the site's middle and below it, or None (an object,
    or nothing under it)."""
    e = env.env
    if name in e.obj_body_id or name not in e.object_sites_dict:
        return None
    model, data = e.sim.model, e.sim.data
    site = _site_id(model, name)
    centre = data.site_xpos[site]
    floor = None
    for glo, ghi in geom_boxes(model, data, set(_subtree(model, model.site_bodyid[site]))):
        if glo[0] <= centre[0] <= ghi[0] and glo[1] <= centre[1] <= ghi[1] and ghi[2] < centre[2]:
            floor = ghi[2] if floor is None else max(floor, ghi[2])
    return floor


def turn_on_goal(env):
    """The fixture of a one-predicate goal (TurnOn fixture) whose joint is one hinge about the
    world's vertical (a knob turned in the table's plane: libero_goal's stove), or None."""
    goal = env.env.parsed_problem["goal_state"]
    return turn_on_predicate(env, goal[0]) if len(goal) == 1 else None


def turn_on_predicate(env, predicate):
    """The fixture of a predicate (TurnOn fixture), its joint one hinge about the vertical, or None."""
    if predicate[0].lower() != "turnon" or len(predicate) != 2:
        return None
    fixture = predicate[1]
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
    """The scripted expert for the task's goal, or (None, why not): one predicate's expert
    (chains.predicate_expert: pick-and-place, push, knob, drawer or door), or a chain of them
    (chains.ChainExpert) for a goal of several, or of one that needs a drawer opened first."""
    from .chains import ChainExpert, chain_order, predicate_expert
    steps = chain_order(env, env.env.parsed_problem["goal_state"])
    if len(steps) == 1:
        return predicate_expert(env, steps[0], grasp_offset)
    missing = [why for why in (predicate_expert(env, p, grasp_offset)[1] for p in steps) if why]
    if missing:
        return None, "; ".join(missing)
    return ChainExpert(env, env.env.parsed_problem["goal_state"], grasp_offset), ""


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
    why = expert.where()
    if expert.done:
        why += ", LIBERO's goal not met"
    return {"success": False, "steps": max_steps, "actions": actions, "reason": f"not done in {max_steps} steps ({why})"}
