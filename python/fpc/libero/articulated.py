"""The experts for articulated fixtures: a drawer (a slide joint) opened by its handle and closed by
pushing it, LIBERO's `Open` / `Close` of a fixture's region (a drawer's region names its joint), and
a door on a vertical hinge (the microwave's) closed by pushing its outer edge round the hinge
(DoorCloseExpert; a hinged door is not opened).
The joint's axis, position and range come from MuJoCo's model; which way is open from LIBERO's own
ranges for the fixture (its `default_open_ranges`, `default_close_ranges`); the handle is the
drawer's geom that stands out furthest along the opening direction. The hand's pose at the handle
is from the front (the fingers pointing into the drawer, across the handle's bar) where the hand
has room for it (reach), else from above.

Open: the hand comes to the bar (from above or from the front, the gripper part open), closes on
it, pulls it along the axis to OPEN_DEPTH into LIBERO's open range, opens, and goes back out.
Close: the closed hand comes to the bar's outer face and pushes it along the axis past LIBERO's
closed end, then goes back out.
"""
import json

import numpy as np

from .experts import WaypointExpert
from .grasps import hold_opening
from .reach import Hand, Obstacles, _subtree, colliding, geom_box, path_clearance, yaw


def region_joints(env, name):
    """The joints of a fixture's region (a drawer's region: its slide joint) or of a fixture (the
    microwave: its door's hinge), by LIBERO's own lists; [] for neither."""
    e = env.env
    site = e.object_sites_dict.get(name)
    if site is not None:
        return list(getattr(site, "joints", None) or [])
    try:
        return list(e.get_object(name).joints)
    except (KeyError, AttributeError):
        return []


def is_shut_region(env, name):
    """Whether `name` is a region of a drawer or door that is not open now (LIBERO's Open does not
    hold; its Close may not either: a wooden cabinet's drawer at rest, at 0, is neither)."""
    if not region_joints(env, name) or name not in env.env.object_states_dict:
        return False
    return not env.env._eval_predicate(["open", name])


def joint_ranges(env, name):
    """LIBERO's open and closed ranges (joint positions) of the fixture that owns `name`."""
    e = env.env
    site = e.object_sites_dict.get(name)
    owner = e.get_object(site.parent_name if site is not None else name)
    art = owner.object_properties["articulation"]
    return np.array(art["default_open_ranges"], float), np.array(art["default_close_ranges"], float)


def articulation_expert(env, predicate):
    """The expert for (Open region) or (Close region) of a drawer, or for (Close fixture) of a door on a
    vertical hinge, or (None, why not)."""
    kind = predicate[0].lower()
    if kind not in ("open", "close") or len(predicate) != 2:
        return None, "no expert for " + json.dumps(predicate)
    joints = region_joints(env, predicate[1])
    model = env.env.sim.model
    if len(joints) != 1:
        return None, f"no expert for {json.dumps(predicate)}: not one joint"
    j = model.joint_name2id(joints[0])
    if model.jnt_type[j] == 3:  # mjJNT_HINGE
        if kind == "open":
            return None, f"no expert for {json.dumps(predicate)}: a hinged door opened (only closed)"
        if abs(abs(env.env.sim.data.xaxis[j][2]) - 1.0) > 1e-3:
            return None, f"no expert for {json.dumps(predicate)}: a door on a hinge that is not vertical"
        return DoorCloseExpert(env, predicate[1], j), ""
    if model.jnt_type[j] != 2:  # mjJNT_SLIDE
        return None, f"no expert for {json.dumps(predicate)}: neither a slide nor a hinge"
    return DrawerExpert(env, predicate[1], j, kind), ""


def yaw_to(rot, direction, axis_now):
    """rot turned about the vertical so that the hand's axis `axis_now` (world, horizontal) lies along
    `direction` either way (the hand is symmetric under a half turn): the smaller turn."""
    a = np.arctan2(direction[1], direction[0]) - np.arctan2(axis_now[1], axis_now[0])
    return yaw(rot, (a + np.pi / 2) % np.pi - np.pi / 2)


def nearer(rot, reference):
    """rot, or rot turned a half turn about the hand's own axis (the hand is symmetric under it),
    whichever is the smaller turn from `reference`: a turn near a half turn makes OSC swing the
    wrist round, and straightens the arm to its elbow's limit on the way back."""
    flipped = rot @ np.diag([-1.0, -1.0, 1.0])

    def angle(r):
        return np.arccos(np.clip((np.trace(r @ reference.T) - 1.0) / 2.0, -1.0, 1.0))

    return rot if angle(rot) <= angle(flipped) else flipped


def pointing(direction, closing):
    """The hand's orientation with its fingers pointing along `direction`, closing along `closing`."""
    z = direction / np.linalg.norm(direction)
    x = closing - (closing @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class DrawerExpert(WaypointExpert):
    """(Open region) or (Close region) of a drawer on a slide joint (see the module's docstring)."""

    OPEN_DEPTH = 0.9  # of LIBERO's open range, from its far end: the pull's target (near its near end: an
    # opened drawer that overhangs less of what stands before it)
    PUSH_PAST = 0.01  # m the push goes past the closed end (the drawer stops at its joint's limit)
    MOVE_STEP = 0.02  # m: the pull's and the push's error is cut to this (a steady pull)
    CLEAR = 0.10  # m: the hand's approach and retreat, from above or from the front
    BAR_OPENING = 0.006  # m each finger beyond the bar's half thickness when the hand comes to it
    ROOM = -0.002  # m: the least clearance taken as room (grasps.ROOM)
    POSES = {"open": ("front", "above"), "close": ("tilted", "front", "above")}

    def __init__(self, env, region, joint, kind, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.region, self.joint, self.kind = region, joint, kind
        self.pose, self.room = None, None  # the pose chosen ("above" or "front"), each pose's room (m)

    def _geometry(self):
        e = self.env.env
        model, data = e.sim.model, e.sim.data
        j = self.joint
        opened, closed = joint_ranges(self.env, self.region)
        sign = 1.0 if opened.mean() > closed.mean() else -1.0
        axis = np.array(data.xaxis[j])
        u = sign * axis  # the drawer's motion as it opens
        q = float(data.qpos[model.jnt_qposadr[j]])
        far = opened.max() if sign > 0 else opened.min()
        q_open = far - sign * self.OPEN_DEPTH * (opened.max() - opened.min())
        q_shut = (closed.min() if sign > 0 else closed.max()) - sign * self.PUSH_PAST
        motion = ((q_open if self.kind == "open" else q_shut) - q) * axis  # the drawer's, and the hand's
        drawer = set(_subtree(model, model.jnt_bodyid[j]))
        boxes = [geom_box(model, data, g) for g in range(model.ngeom)
                 if model.geom_bodyid[g] in drawer and colliding(model, g)]

        def reach_along(b, s):  # a box's furthest extent along s
            c, r, h = b
            return c @ s + np.abs(r.T @ s) @ h

        bar = max(boxes, key=lambda b: reach_along(b, u))
        return u, motion, bar

    def _plan(self):
        e = self.env.env
        model, data = e.sim.model, e.sim.data
        u, shift, (c, r, h) = self._geometry()
        up = np.array([0.0, 0.0, 1.0])
        side = np.cross(up, u)  # along the bar
        thick = np.abs(r.T @ u) @ h  # the bar's half sizes along u, up
        tall = np.abs(r.T @ up) @ h
        start = np.array(data.site_xmat[e.robots[0].eef_site_id]).reshape(3, 3)
        closing_now = start[:, 0]  # the fingers' joint axis (the hand's x)
        hand, scene = Hand(self.env), Obstacles(self.env)
        moved = Obstacles(self.env, leave_bodies=[model.jnt_bodyid[self.joint]])  # at the end: the drawer went too
        if self.kind == "open":
            poses = {"above": (c, yaw_to(start, u, closing_now), up, thick + self.BAR_OPENING),
                     "front": (c + u * 0.004, nearer(pointing(-u, up), start), u,
                               tall + self.BAR_OPENING)}
        else:  # the closed fingers against the bar's outer face, across it
            face = c + u * (thick + 0.012)
            slant = (u + up) / np.sqrt(2.0)  # the fingers pointing down and in, at 45 degrees
            poses = {"tilted": (face + u * 0.004 + up * 0.004, nearer(pointing(-slant, side), start), slant, 0.0),
                     "front": (face + u * 0.002 + up * tall, nearer(pointing(-u, side), start), u, 0.0),  # the fingers at the
                     "above": (face, yaw_to(start, side, closing_now), up, 0.0)}  # bar's top edge: the palm clears the table
        room = {}
        for name, (p, rot, back, opening) in poses.items():
            path = [p + f * self.CLEAR * back for f in (0.0, 0.5, 1.0)]
            room[name] = min(path_clearance(hand, scene, path, rot, opening),
                             path_clearance(hand, moved, [p + shift], rot, 0.0))
        # the first pose the hand has room for, in POSES' order (the hand alone is modelled: from above,
        # a push into a bottom drawer brings the forearm onto the cabinet's top; level, pointing into
        # the drawer, the forearm comes low over what stands before it)
        order = self.POSES[self.kind]
        self.pose = next((n for n in order if room[n] >= self.ROOM), max(room, key=room.get))
        self.room = room
        p, rot, back, opening = poses[self.pose]
        grip = hold_opening(self.env, opening) if self.kind == "open" else 1
        out = p + self.CLEAR * back
        clear = out + (0.0 if self.pose == "above" else self.CLEAR) * up  # turn the hand up here first
        clear[2] = max(clear[2], out[2])
        end = p + shift
        move = _capped(end, self.MOVE_STEP)
        plan = [(clear, grip, 0.02, 0, 80, rot), (out, grip, 0.01, 0, None, rot), (p, grip, 0.006, 0, None, rot)]
        if self.kind == "open":
            plan += [(p, 1, 1.0, 10, None, rot), (move, 1, 0.01, 0, 120, rot), (end, -1, 1.0, 8, None, rot)]
        else:
            plan += [(move, 1, 0.01, 0, 120, rot)]
        leave = end + self.CLEAR * back
        return plan + [(leave, -1 if self.kind == "open" else 1, 0.02, 0, None, rot)]


def turn_about(axis, angle):
    """The rotation matrix of `angle` rad about the unit vector `axis` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


class DoorCloseExpert(WaypointExpert):
    """(Close fixture) of a door on a vertical hinge (libero_10's microwave): the closed hand pushes
    the door's outer edge (the colliding geom of the door's body whose middle lies farthest from the
    hinge's axis: the microwave's handle bar) round the axis, from the side that edge moves towards
    as the door closes (the door's outer face; the hand never comes between the door and what it
    closes). The axis and its anchor are MuJoCo's (xaxis, xanchor), which way is closed LIBERO's
    ranges (the microwave's Close holds above -0.005 rad, at its joint's limit of 0). The hand comes
    down APPROACH behind the edge, then follows it along the arc in ARC_STEP steps to PUSH_PAST beyond
    LIBERO's closed end, and backs off along the arc's tangent and goes up. The hand points down, its
    fingers' closing axis along the door's radius (the palm's long side along the door, its short
    side leading), turned about the axis with the door: a turn about the vertical, which the wrist's
    last joint makes alone."""

    ARC_STEP = 0.03  # m of the edge's arc between waypoints
    PUSH_PAST = 0.01  # m along the arc beyond LIBERO's closed end (the door stops at its joint's limit)
    APPROACH = 0.03  # m behind the edge where the hand comes down
    GAP = 0.005  # m between the hand and the edge as the push begins
    BACK_OFF = 0.06  # m back along the arc's tangent at the end, before the hand goes up
    CLEAR = 0.10  # m: the hand's way down to the push and up after it
    MOVE_STEP = 0.02  # m: each move's error is cut to this (a steady push)

    def __init__(self, env, fixture, joint, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.fixture, self.joint = fixture, joint
        self.reference = None  # the hand's orientation at the start (a chain's; None: as it is at the plan)

    def _edge(self):
        """The door's edge geom as an oriented box (centre, axes, half sizes)."""
        e = self.env.env
        model, data = e.sim.model, e.sim.data
        anchor, axis = np.array(data.xanchor[self.joint]), np.array(data.xaxis[self.joint])
        bodies = set(_subtree(model, model.jnt_bodyid[self.joint]))
        boxes = [geom_box(model, data, g) for g in range(model.ngeom)
                 if model.geom_bodyid[g] in bodies and model.geom_contype[g] + model.geom_conaffinity[g] > 0]

        def off_axis(b):
            d = b[0] - anchor
            return np.linalg.norm(d - (d @ axis) * axis)

        return max(boxes, key=off_axis)

    def _plan(self):
        e = self.env.env
        model, data = e.sim.model, e.sim.data
        j = self.joint
        anchor, axis = np.array(data.xanchor[j]), np.array(data.xaxis[j])
        opened, closed = joint_ranges(self.env, self.fixture)
        sign = 1.0 if closed.mean() > opened.mean() else -1.0  # the joint's way as the door closes
        q = float(data.qpos[model.jnt_qposadr[j]])
        c, r, h = self._edge()
        arm = c - anchor
        arm -= (arm @ axis) * axis  # the edge's radius, from the axis
        radius = np.linalg.norm(arm)
        out = arm / radius
        t = sign * np.cross(axis, out)  # the edge's motion as the door closes
        q_end = (closed.max() if sign > 0 else closed.min()) + sign * self.PUSH_PAST / radius
        sweep = q_end - q  # rad about the axis, signed
        half_t = np.abs(r.T @ t) @ h  # the edge's half size along its motion
        half_axis = np.abs(r.T @ axis) @ h
        base = self.reference if self.reference is not None else self.hand_rotation().copy()
        rot = yaw_to(base, out, base[:, 0])  # the fingers' closing axis along the radius
        # the hand's lead along t (its points at the edge's heights, the eef at the edge's middle)
        hand = Hand(self.env).at(np.zeros(3), rot, 0.0)
        level = np.abs(hand @ axis) <= half_axis
        lead = float(np.max((hand[level] if level.any() else hand) @ t))

        def at(angle, behind):
            """The end effector behind the edge turned by `angle` (rad, signed) from now, and its rotation."""
            turn = turn_about(axis, angle)
            return anchor + turn @ (c - anchor) - (turn @ t) * (half_t + lead + behind), turn @ rot

        up = np.array([0.0, 0.0, 1.0])
        start, rot0 = at(0.0, self.APPROACH)
        touch, _ = at(0.0, self.GAP)
        n = max(1, int(np.ceil(abs(sweep) * radius / self.ARC_STEP)))
        plan = [(start + self.CLEAR * up, 1, 0.02, 0, 80, rot0), (start, 1, 0.01, 0, None, rot0),
                (touch, 1, 0.01, 0, None, rot0)]
        for k, angle in enumerate(np.linspace(0.0, sweep, n + 1)[1:]):
            p, turned = at(angle, 0.0)
            last = k == n - 1
            plan.append((_capped(p, self.MOVE_STEP), 1, 0.012 if last else 0.01, 0, 40 if last else None, turned))
        end, rot_end = at(sweep, 0.0)
        back = end - turn_about(axis, sweep) @ t * self.BACK_OFF
        return plan + [(back, 1, 0.02, 0, None, rot_end), (back + self.CLEAR * up, 1, 0.02, 0, None, rot_end)]


def _capped(target, step):
    """A waypoint that moves to `target` at most `step` of error a step."""
    def error(obs):
        err = target - obs["robot0_eef_pos"]
        n = np.linalg.norm(err)
        return err if n <= step else err * (step / n)
    return error
