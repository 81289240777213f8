"""Chains: a goal of several predicates (a BDDL `(And ...)`: two objects in the basket, the knob and
then the moka pot, the bowl in the drawer and then the drawer closed) run as one sub-expert a
predicate, in an order the goal allows: a drawer opened before an object goes into it (also where
the goal does not say so: libero_goal's "open the top drawer and put the bowl inside" is `(In bowl
top_region)` alone), knobs turned before pots go on the stove, then the objects in the goal's
order, then drawers and doors closed. A predicate that already holds when its turn comes is passed
over; between two sub-experts the hand goes up over what lies on its way, turned back to the
orientation it started the episode with, to above where the next one starts (Transit).
"""
import numpy as np

from . import articulated
from .experts import (PickPlaceExpert, PushExpert, TurnOnExpert, WaypointExpert, is_push, pick_place_predicate,
                      turn_on_predicate)
from .reach import colliding, geom_box, robot_bodies


def predicate_expert(env, predicate, grasp_offset=None):
    """The sub-expert for one goal predicate, or (None, why not)."""
    goal = pick_place_predicate(env, predicate)
    if goal is not None:
        if is_push(env, *goal):
            return PushExpert(env, *goal), ""
        return PickPlaceExpert(env, *goal, grasp_offset=grasp_offset), ""
    fixture = turn_on_predicate(env, predicate)
    if fixture is not None:
        return TurnOnExpert(env, fixture), ""
    return articulated.articulation_expert(env, predicate)


def holds(env, predicate):
    """Whether LIBERO's own check of one goal predicate holds now."""
    return bool(env.env._eval_predicate(predicate))


def chain_order(env, goal):
    """The goal's predicates in the order a chain runs them (see the module's docstring), with an
    (Open region) put first for each object that goes into a region of a drawer or door that is
    shut now and that the goal does not open itself."""
    kinds = {"open": 0, "turnon": 1, "on": 2, "in": 2, "close": 3}
    steps = sorted(goal, key=lambda p: kinds.get(p[0].lower(), 2))  # stable: the goal's order within a kind
    named = {p[1] for p in goal if p[0].lower() == "open"}
    for p in [p for p in goal if p[0].lower() == "in" and len(p) == 3]:
        region = p[2]
        if region not in named and articulated.is_shut_region(env, region):
            steps.insert(0, ["open", region])
            named.add(region)
    return steps


class Transit(WaypointExpert):
    """Between two sub-experts: the hand up, turned back to `rotation` (the orientation the episode
    started with), over to above the next sub-expert's first waypoint `to`, at a height that clears
    by CLEARANCE every colliding geom (the robot's aside) near the straight way there (within
    CORRIDOR of it), so that the hand does not sweep a drawer it has just opened."""

    CLEARANCE = 0.05  # m over the tops, for the end effector (the fingertips 1.3 cm under it)
    CORRIDOR = 0.12  # m: the half width of the way looked at (the palm is 21 cm long)

    def __init__(self, env, rotation, to, gain=1.5, stall_steps=60):
        super().__init__(env, gain, stall_steps)
        self.rotation, self.to = rotation, np.asarray(to, float)

    def _plan(self):
        e = self.env.env
        model, data = e.sim.model, e.sim.data
        here = np.array(data.site_xpos[e.robots[0].eef_site_id])
        a, b = here[:2], self.to[:2]
        top = max(here[2], self.to[2])
        robot = robot_bodies(model)
        for g in range(model.ngeom):
            if model.geom_bodyid[g] in robot or not colliding(model, g) or model.geom_type[g] == 0:
                continue
            c, r, h = geom_box(model, data, g)
            half = np.abs(r) @ h
            # the box's footprint against the way: the distance from its middle to the segment, less its size
            t = np.clip((c[:2] - a) @ (b - a) / max((b - a) @ (b - a), 1e-9), 0.0, 1.0)
            if np.linalg.norm(c[:2] - (a + t * (b - a))) - np.linalg.norm(half[:2]) < self.CORRIDOR:
                top = max(top, c[2] + half[2] + self.CLEARANCE)
        up = np.array([here[0], here[1], top])
        over = np.array([self.to[0], self.to[1], top])
        # The hand turns back once it is over, not on the way: a hand that worked far out (a
        # drawer's handle, from the front) turned to point down there straightens the arm to its
        # elbow's limit, where OSC can no longer bring it back.
        return [(up, -1, 0.02, 0, None, None), (over, -1, 0.02, 0, None, None),
                (over, -1, 0.02, 0, None, self.rotation)]


class ChainExpert:
    """The sub-experts of a goal's predicates, one after the other (chain_order), each planned from
    the scene as it is when its turn comes."""

    def __init__(self, env, goal, grasp_offset=None):
        self.env, self.grasp_offset = env, grasp_offset
        self.steps = chain_order(env, goal)
        targets = [p[2] if len(p) == 3 else None for p in self.steps]  # several objects to one region: slots
        self.slots = [(targets[:k].count(t), targets.count(t)) if t is not None else None
                      for k, t in enumerate(targets)]
        self.k, self.current, self.pending, self.start_rotation, self.skipped = -1, None, None, None, []
        self.ran = False  # whether a sub-expert has run (the first needs no Transit)

    @property
    def done(self):
        return self.k >= len(self.steps)

    def where(self):
        if self.done:
            unmet = [p for p in self.steps if not holds(self.env, p)]  # as the scene is now
            return ("every sub-goal run" + (f", not met: {'; '.join(map(str, unmet))}" if unmet else "") +
                    (f" ({'; '.join(self.skipped)})" if self.skipped else ""))
        sub = self.current.where() if self.current is not None else "not started"
        return f"sub-goal {self.k + 1} of {len(self.steps)} {self.steps[self.k]}: {sub}"

    def _next(self):
        """The next sub-expert (a Transit first where the hand is turned), or None at the end."""
        while True:
            self.k += 1
            if self.k >= len(self.steps):
                return None
            predicate = self.steps[self.k]
            if holds(self.env, predicate):
                continue
            expert, why = predicate_expert(self.env, predicate, self.grasp_offset)
            if expert is None:
                self.skipped.append(why)
                continue
            if isinstance(expert, PickPlaceExpert):
                expert.slot = self.slots[self.k]
            return expert

    def act(self, obs):
        e = self.env.env
        if self.start_rotation is None:
            self.start_rotation = np.array(e.sim.data.site_xmat[e.robots[0].eef_site_id]).reshape(3, 3)
        while self.current is None or self.current.done:
            if isinstance(self.current, Transit):
                self.current = self.pending
            else:
                nxt = self._next() if not self.done else None
                if nxt is None:
                    self.current = None
                    return np.array([0.0] * 6 + [-1.0])
                if self.ran:
                    nxt.reference = self.start_rotation  # the orientation Transit turns the hand back to
                    nxt.waypoints = nxt._plan()  # the scene now: the Transit moves nothing
                    first = next((w[0] for w in nxt.waypoints if not callable(w[0])), None)  # its first place
                    first = first if first is not None else self._hand_position()
                    self.current, self.pending = Transit(self.env, self.start_rotation, first), nxt
                else:
                    self.current = nxt
                self.ran = True
        return self.current.act(obs)

    def _hand_position(self):
        e = self.env.env
        return np.array(e.sim.data.site_xpos[e.robots[0].eef_site_id])
