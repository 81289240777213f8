"""The expert's grasps: the usual one (an object's top, or the rim of one wider than the open
gripper), and where the hand does not fit there (an object in a drawer, against its walls) the
first of other rims, the hand turned about the vertical and its fingers opened part way, that it
fits at (reach); and the gripper command that holds the fingers part way.
"""
import numpy as np

from .reach import Hand, Obstacles, extent, path_clearance, yaw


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


def hold_opening(env, opening):
    """A gripper command, a function of the observation, that closes the open fingers to `opening`
    (each finger's joint, m from closed; the nearest setting at or above it) and holds them there.
    robosuite's Panda gripper moves its fingers' position targets a step per command (+1 closer,
    -1 wider, 0 held); the target's scale is the first finger's actuator's control range."""
    e = env.env
    model, gripper = e.sim.model, e.robots[0].gripper
    lo, hi = next(model.actuator_ctrlrange[a] for a in range(model.nu)
                  if model.actuator_id2name(a).startswith("gripper0"))
    level = (opening - (lo + hi) / 2) / ((hi - lo) / 2)  # the command level that sets that target
    step = gripper.speed * round(e.control_timestep / e.model_timestep)  # the level's change a command

    def command(obs):  # closer while a step closer stays at or above `opening`, then held
        return 1 if float(gripper.current_action[0]) - step >= level - 1e-6 else 0

    return command


# The grasps choose_grasp tries when the usual one has no room: for an object wider than the open
# gripper, its rim every 30 degrees round (the hand turned so that its fingers close across the
# rim), RIM_DEPTH under the top, the fingers opened only to RIM_OPENING (each finger 2 cm from
# closed, the pads 4 cm apart) so that the outer finger stays near the rim, the hand's middle
# RIM_INSET in from the rim's edge (near the wall's middle, so that neither finger pushes the
# object far before the other meets it; the usual grasp: 1.5 cm). The one nearest the robot's base
# among those the hand has room for is taken (far out, OSC lets the hand drift). Else one of the
# object's parts (its collision boxes), PART_DEPTH down from the part's top.
RIM_DIRECTIONS = tuple(range(0, 360, 30))  # deg
RIM_DEPTH = 0.02  # m
RIM_OPENING = 0.02  # m
RIM_INSET = 0.008  # m
PART_DEPTH = 0.035  # m: a part is held this far down from its top (most of the fingers' pads on it)
APPROACH = 0.12  # m: the grasp's approach from above, as PickPlaceExpert's first waypoint
ROOM = -0.002  # m: the least clearance from the scene a grasp is taken to have room with (a graze of
# the walls' boxes by the hand's surface, 2 mm deep at most, does not stop it); from the object itself, 0


def hollow(parts, lo, hi):
    """Whether an object (its collision boxes, `parts`: Obstacles(only=...)) is hollow like a bowl:
    none of its parts holds the middle of its bounding box (a moka pot's body does; a bowl's
    walls and its thin bottom do not)."""
    middle = (lo + hi) / 2
    for c, r, h in zip(parts.centres, parts.axes, parts.halves):
        if np.all(np.abs(r.T @ (middle - c)) <= h):
            return False
    return True


def choose_grasp(env, obj, grasp_offset=None, reference=None, place_of=None):
    """(grasp point, its offset from the object's middle (a world vector), the hand's orientation or
    None to hold it, the fingers' opening or None for wide open). The usual grasp (grasp_point)
    where the hand, open, has room there and on the way down to it from APPROACH above (reach:
    the hand's points against the scene's boxes, the object left out, and against the object's
    own, which the fingers must straddle, not strike); else, of the others with room, the rim
    nearest the robot's base (RIM_DIRECTIONS, for an object wider than the open gripper both ways),
    or for another, the tallest of its parts narrow enough to close across (a moka pot's handle: one
    of its collision boxes, the fingers across its narrower side), or failing any, the one with the
    most room. The hand's orientation is `reference` as it comes (None: as it is now; a chain's next
    sub-expert: the episode's start, which Transit turns it back to). With `place_of` (a function of
    the grasp point and offset giving the hand's place: into a drawer), the hand must have room on
    its way down to the place too. An explicit grasp_offset is the usual grasp's."""
    lo, hi = extent(env, obj)
    point, offset = grasp_point(lo, hi, grasp_offset)
    usual = (point, np.array([0.0, offset, 0.0]), None, None)
    if grasp_offset is not None:
        return usual
    e = env.env
    hand, obstacles, itself = Hand(env), Obstacles(env, [obj]), Obstacles(env, only=obj)
    start = np.array(e.sim.data.site_xmat[e.robots[0].eef_site_id]).reshape(3, 3) if reference is None else reference
    closing = start[:, 0]  # the fingers' axis (the world's y at LIBERO's start)

    def down(p):
        return [p + np.array([0.0, 0.0, f * APPROACH]) for f in (0.0, 1 / 3, 2 / 3, 1.0)]

    def room(p, rotation, opening, off):  # against ROOM: the scene may be grazed, the object not touched
        c = min(path_clearance(hand, obstacles, down(p), rotation, opening),
                path_clearance(hand, itself, down(p), rotation, opening) + ROOM)
        if place_of is not None:  # the fingers closed on the object there: at most as open as now
            c = min(c, path_clearance(hand, obstacles, down(place_of(p, off)), rotation, opening))
        return c

    if room(point, start, None, usual[1]) >= ROOM:
        return usual
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    base = e.sim.data.body_xpos[e.sim.model.body_name2id(e.robots[0].robot_model.root_body)]
    tries = []  # (rank: smaller first, grasp point, turn, opening)
    if min(hi[:2] - lo[:2]) > GRIPPER_OPEN - 0.01 and hollow(itself, lo, hi):  # a rim all round (a bowl)
        for deg in RIM_DIRECTIONS:
            th = np.radians(deg)
            u = np.array([np.cos(th), np.sin(th), 0.0])
            r = 1.0 / np.hypot(u[0] / half[0], u[1] / half[1]) - RIM_INSET  # an ellipse through the box's sides
            p = np.array([centre[0] + r * u[0], centre[1] + r * u[1], max(hi[2] - RIM_DEPTH, lo[2] + 0.02)])
            tries.append(((0, np.linalg.norm(p[:2] - base[:2])), p, th % np.pi - np.pi / 2, RIM_OPENING))
    for c, r, h in zip(itself.centres, itself.axes, itself.halves) if not tries else ():  # a rimless one's parts
        across = min(range(3), key=lambda i: h[i] if abs(r[2, i]) < 0.5 else np.inf)  # narrower horizontal axis
        width, tall = h[across], np.abs(r[2]) @ h
        if 2 * width > GRIPPER_OPEN - 0.02 or abs(r[2, across]) >= 0.5:
            continue
        p = np.array([c[0], c[1], max(c[2] + tall - min(PART_DEPTH, tall), lo[2] + 0.02)])
        a = r[:, across]
        turn = (np.arctan2(a[1], a[0]) - np.arctan2(closing[1], closing[0]) + np.pi / 2) % np.pi - np.pi / 2
        tries.append(((1, -tall, np.linalg.norm(p[:2] - base[:2])), p, turn, min(width + 0.01, GRIPPER_OPEN / 2)))
    if not tries:
        return usual
    scored = []
    for rank, p, turn, opening in tries:
        rotation = yaw(start, turn)
        off = np.array([p[0] - centre[0], p[1] - centre[1], 0.0])
        scored.append((room(p, rotation, opening, off), rank, p, rotation, opening))
    fits = [t for t in scored if t[0] >= ROOM]
    _, _, p, rotation, opening = min(fits, key=lambda t: t[1]) if fits else max(scored, key=lambda t: t[0])
    return p, np.array([p[0] - centre[0], p[1] - centre[1], 0.0]), rotation, opening
