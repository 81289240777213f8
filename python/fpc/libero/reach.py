"""The scene's geometry as the experts read it from MuJoCo (objects' and regions' bounding boxes,
geoms as oriented boxes), and how much room the Panda hand has at a pose: the vertices of the
hand's colliding meshes (the corners of its boxes), read from the model in the end effector's
frame, placed at a candidate pose (the fingers moved to an opening), against the scene's colliding
geoms as oriented boxes (their signed distance). The experts choose their grasps with it, so that
a hand going into a drawer does not strike its walls.
"""
import numpy as np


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
        half = np.abs(data.site_xmat[site].reshape(3, 3)) @ model.site_size[site]  # the site turned with its body
        return data.site_xpos[site] - half, data.site_xpos[site] + half
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for glo, ghi in geom_boxes(model, data, set(_subtree(model, e.obj_body_id[name]))):
        lo, hi = np.minimum(lo, glo), np.maximum(hi, ghi)
    if not np.all(np.isfinite(lo)):
        raise ValueError(f"LIBERO object {name!r} has no colliding geoms")
    return lo, hi


def rotation_error(target, current):
    """The rotation vector (world frame, rad) that turns `current` into `target` (OSC's delta)."""
    r = target @ current.T
    angle = np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))
    if angle < 1e-6:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return axis / max(np.linalg.norm(axis), 1e-9) * angle



def geom_box(model, data, g):
    """A geom's oriented bounding box in the world: centre, axes (columns), half sizes."""
    rot = data.geom_xmat[g].reshape(3, 3)
    box = model.geom_aabb[g]
    return data.geom_xpos[g] + rot @ box[:3], rot, np.array(box[3:])


def _triangles(points, faces, spacing):
    """Points over the triangles' surfaces, about `spacing` apart (one a cell of that size)."""
    out = [points]
    for a, b, c in points[faces]:
        n = int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b)) / spacing))
        if n > 1:
            i, j = np.array([(i, j) for i in range(n + 1) for j in range(n + 1 - i)]).T / n
            out.append(a + np.outer(i, b - a) + np.outer(j, c - a))
    out = np.concatenate(out)
    _, keep = np.unique(np.floor(out / spacing).astype(np.int64), axis=0, return_index=True)
    return out[np.sort(keep)]


BOX_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4], [2, 3, 7], [2, 7, 6],
                      [0, 2, 6], [0, 6, 4], [1, 3, 7], [1, 7, 5]])


def geom_points(model, g, spacing=0.003):
    """Points over a geom's surface in its own frame, `spacing` apart: a mesh's faces (MuJoCo
    collides with its convex hull, whose faces these are for the hand's convex meshes), else its
    bounding box's. Dense enough that a thin plate (a drawer's front, a cabinet's top) in the
    hand's way holds some of them."""
    if model.geom_type[g] == 7:  # mjGEOM_MESH
        m = model.geom_dataid[g]
        verts = np.array(model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]])
        faces = np.array(model.mesh_face[model.mesh_faceadr[m]:model.mesh_faceadr[m] + model.mesh_facenum[m]])
        return _triangles(verts, faces, spacing)
    box = model.geom_aabb[g]
    corners = box[:3] + box[3:] * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    return _triangles(corners, BOX_FACES, spacing)


def robot_bodies(model):
    return {b for b in range(model.nbody) if model.body_id2name(b).startswith(("robot0", "gripper0", "mount0"))}


def colliding(model, g):
    return model.geom_contype[g] + model.geom_conaffinity[g] > 0


class Hand:
    """The hand's colliding geoms (the gripper's bodies: palm and fingers) as points in the end
    effector's frame (geom_points), read once, with each finger's slide joint (its axis in that
    frame, its position then); at(pos, rot, opening) places them at an end effector pose, the
    fingers moved to `opening` (each finger's joint position, m from closed; None: as read)."""

    FINGER_SPACING = 0.003  # m: the fingers go between thin plates (a drawer's handle and front)
    PALM_SPACING = 0.006

    def __init__(self, env):
        e = env.env
        model, data = e.sim.model, e.sim.data
        site = e.robots[0].eef_site_id
        pos, rot = np.array(data.site_xpos[site]), data.site_xmat[site].reshape(3, 3)
        fingers = {}  # body -> (axis in the eef frame, qpos now, the open end's sign)
        for j in range(model.njnt):
            b = model.jnt_bodyid[j]
            if model.body_id2name(b).startswith("gripper0") and model.jnt_type[j] == 2:  # 2: slide
                lo, hi = model.jnt_range[j]
                fingers[b] = (rot.T @ data.xaxis[j], float(data.qpos[model.jnt_qposadr[j]]),
                              1.0 if abs(hi) >= abs(lo) else -1.0)
        self.parts = []  # (points in the eef frame, finger or None)
        for g in range(model.ngeom):
            b = model.geom_bodyid[g]
            if model.body_id2name(b).startswith("gripper0") and colliding(model, g):
                finger = next((fingers[f] for f in fingers if b in _subtree(model, f)), None)
                spacing = self.FINGER_SPACING if finger is not None else self.PALM_SPACING
                world = data.geom_xpos[g] + geom_points(model, g, spacing) @ data.geom_xmat[g].reshape(3, 3).T
                self.parts.append(((world - pos) @ rot, finger))

    def at(self, pos, rot, opening=None, palm_only=False):
        """The hand's points in the world, the end effector at pos, rot."""
        out = []
        for points, finger in self.parts:
            if palm_only and finger is not None:
                continue
            if finger is not None and opening is not None:
                axis, q, side = finger
                points = points + (side * opening - q) * axis
            out.append(pos + points @ rot.T)
        return np.concatenate(out)


class Obstacles:
    """The scene's colliding geoms as world boxes, less the robot and the bodies left out (the
    object the hand is to take, with the bodies under it; `leave_bodies`: body ids, with theirs), or
    only those of one object (`only`)."""

    def __init__(self, env, leave_out=(), only=None, leave_bodies=()):
        e = env.env
        model, data = e.sim.model, e.sim.data
        skip = robot_bodies(model)
        for name in leave_out:
            skip |= set(_subtree(model, e.obj_body_id[name]))
        for body in leave_bodies:
            skip |= set(_subtree(model, body))
        keep = None if only is None else set(_subtree(model, e.obj_body_id[only]))
        boxes = [geom_box(model, data, g) for g in range(model.ngeom)
                 if colliding(model, g) and model.geom_bodyid[g] not in skip and model.geom_type[g] != 0  # 0: plane
                 and (keep is None or model.geom_bodyid[g] in keep)]
        self.centres = np.array([b[0] for b in boxes]).reshape(-1, 3)
        self.axes = np.array([b[1] for b in boxes]).reshape(-1, 3, 3)
        self.halves = np.array([b[2] for b in boxes]).reshape(-1, 3)

    def clearance(self, points, reach=0.05):
        """The least signed distance from the points to the boxes (m; negative: a point inside a
        box, by its depth), `reach` at most; only the boxes within reach of the points' bounds."""
        lo, hi = points.min(axis=0) - reach, points.max(axis=0) + reach
        radius = np.linalg.norm(self.halves, axis=1)
        near = np.all((self.centres + radius[:, None] >= lo) & (self.centres - radius[:, None] <= hi), axis=1)
        if not near.any():
            return reach
        centres, axes, halves = self.centres[near], self.axes[near], self.halves[near]
        local = np.einsum("bij,pbi->pbj", axes, points[:, None, :] - centres[None])  # in each box's frame
        q = np.abs(local) - halves[None]
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=2)
        inside = np.minimum(q.max(axis=2), 0.0)
        return float(min(reach, (outside + inside).min()))


def yaw(rot, angle):
    """rot turned by `angle` about the world's vertical."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot


def path_clearance(hand, obstacles, points, rot, opening=None, held=None):
    """The hand's least clearance from the obstacles along a path (end effector positions), its
    fingers at `opening`; with `held` (the Obstacles of the object to be taken), also its palm's
    from that object (only the fingers may reach into the object's box)."""
    c = min(obstacles.clearance(hand.at(p, rot, opening)) for p in points)
    if held is not None:
        c = min(c, min(held.clearance(hand.at(p, rot, palm_only=True)) for p in points))
    return c
