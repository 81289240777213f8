"""The failure taxonomy of an eval's episodes: why each failed episode failed, one class an episode,
read from privileged simulator state (MuJoCo's contacts between the Panda's fingers and the objects,
the objects' poses, the goal from the task's BDDL file) by an observer of every step of
run_controller_episode, and classified when the episode ends; and results.md's "What failed" table and
failures.png, which count the classes per configuration.

The classes, in their order of precedence (an episode gets the first whose rule holds; a successful
one gets none). "The task's object" is the object of the goal's first predicate that is not met at the
end, "its target" that predicate's target; a grasp task is one whose predicate is On or In and not a
push (experts.is_push). The rules read these per-episode facts (failure_facts in the record):
  never closed             a grasp task, and the gripper was never commanded closed (first_close_step
                           null): the policy never asked, so the supervisor was never asked either;
  closed on nothing        a grasp task, the gripper closed, and no object was ever held (held_steps 0,
                           held_other null): a missed grasp;
  wrong object             an object other than the goal's objects was held (held_other), and the task's
                           object never was (held_steps 0);
  dropped                  the task's object was held, then lost while the gripper was still commanded
                           closed, more than NEAR_XY from its target's middle (slip_step): a slip;
  wrong place              a grasp task, and the task's object's last hold ended with the gripper opened
                           (or with the object lost within NEAR_XY of its target) after it had been
                           carried (moved CARRIED or more while held), and it was not held at the end
                           (placed_step): carried and released where the goal is not met;
  knocked over             the task's object moved more than MOVED or tipped more than TIPPED degrees
                           while not held (from where it lay, or came to rest after a hold, to its next
                           hold or the end), or its target, when that is an object, did so between the
                           start and the end (knocked); a pushed object counts only when tipped;
  out of time, nearly met  the episode ran to its step limit (not stopped by the controller) with the
                           goal nearly met (nearly_met): the task's object's middle within NEAR_XY of its
                           target's in x and y, its bottom from 1 cm below the target's bottom to ABOVE
                           over its top (on it, in it, or held over it); for a knob (TurnOn), the joint
                           turned TURNED of the way to LIBERO's threshold;
  other                    none of these: the object held or let go where it was without being carried,
                           far from the goal, at the step limit; an episode the controller stopped; a
                           drawer (Open, Close) or TurnOff goal not met.
Held: both fingers (the Panda's left and right finger geoms, robosuite's important_geoms) touch the
object's geoms while the gripper is commanded closed, for HOLD_STEPS steps in a row; a hold ends at the
first of LOST_STEPS steps in a row without that. Objects are LIBERO's movable objects and the fixtures
with a joint (a drawer, a knob); the table is neither.
"""
import time

import numpy as np

from .checks import BOOL, COUNT, NUMBER, OBJECT, STRING
from .experts import _subtree, extent, is_push

FAILURE_CLASSES = ("never closed", "closed on nothing", "wrong object", "dropped", "wrong place", "knocked over",
                   "out of time, nearly met", "other")
NOT_CLASSIFIED = "not classified"  # an episode of a log from before the taxonomy

HOLD_STEPS = 3  # steps in a row both fingers touch an object while closed: a hold
LOST_STEPS = 3  # steps in a row without: the hold ended (at the first of them)
CARRIED = 0.03  # m the object moved while held for it to have been carried
NEAR_XY = 0.05  # m between the object's middle and its target's in x and y: near the goal
ABOVE = 0.15  # m: the object's bottom at most this over the target's top, near the goal
MOVED = 0.03  # m an object moved while not held: pushed away
TIPPED = 45.0  # degrees its up axis turned while not held: knocked over
SETTLED = 0.001  # m a step: an object let go has come to rest
TURNED = 0.5  # of the way to LIBERO's turn-on threshold: a knob nearly turned on


def _or_null(check):
    return (lambda v: v is None or check[0](v), f"{check[1]} or null")


# An episode record's taxonomy fields, as episodes.check_episode checks them.
FAILURE_CHECK = (lambda v: v is None or v in FAILURE_CLASSES, f"one of {', '.join(FAILURE_CLASSES)}, or null")
FACT_FIELDS = {"object": _or_null(STRING), "first_close_step": _or_null(COUNT), "held_steps": COUNT,
               "held_other": _or_null(STRING), "slip_step": _or_null(COUNT), "placed_step": _or_null(COUNT),
               "held_at_end": BOOL, "knocked": _or_null(STRING), "goal_gap_m": _or_null(NUMBER), "nearly_met": BOOL,
               "observe_ms": NUMBER}
EPISODE_FIELDS = {"failure": FAILURE_CHECK, "failure_facts": OBJECT}


def goal_predicates(env):
    """The goal's predicates as the taxonomy reads them: dicts of kind ("place": On or In with a grasp,
    "push", "fixture": TurnOn, TurnOff, Open or Close, "other"), object (a region named in its place,
    a drawer's "wooden_cabinet_1_middle_region", is the fixture or object it belongs to), target (None
    but for On and In; a target region "X_contain_region" is the object X) and the predicate as LIBERO
    evaluates it."""
    e, out = env.env, []
    for p in e.parsed_problem["goal_state"]:
        name = str(p[0]).lower()
        obj = p[1] if len(p) > 1 else None
        site = e.object_sites_dict.get(obj) if obj not in e.obj_body_id else None
        if getattr(site, "parent_name", None) in e.obj_body_id:
            obj = site.parent_name
        target, kind = None, "other"
        if name in ("on", "in") and len(p) == 3:
            target = p[2][: -len("_contain_region")] if p[2].endswith("_contain_region") else p[2]
            try:
                kind = "push" if is_push(env, obj, target) else "place"
            except (ValueError, KeyError):
                kind = "place"
        elif name in ("turnon", "turnoff", "open", "close") and len(p) == 2:
            kind = "fixture"
        out.append({"kind": kind, "name": name, "object": obj, "target": target, "predicate": p})
    return out


def _tilt(z0, z1):
    return float(np.degrees(np.arccos(np.clip(float(z0 @ z1), -1.0, 1.0))))


class _Track:
    """One goal object's holds over an episode, and where it was when it last came to rest."""

    def __init__(self, index, body, pos, up, pushed):
        self.index, self.body, self.pushed = index, body, pushed
        self.rest = (pos, up)  # where it lay, not held (None: let go and not yet at rest)
        self.prev = pos
        self.holding, self.hold_from, self.hold_far = False, None, 0.0
        self.held_steps, self.slip_step, self.placed_step, self.knocked = 0, None, None, False

    def moved_from_rest(self, pos, up):
        if self.rest is None:
            return False
        p0, z0 = self.rest
        return _tilt(z0, up) > TIPPED or (not self.pushed and float(np.linalg.norm(pos - p0)) > MOVED)

    def begin(self, pos, up):
        self.knocked |= self.moved_from_rest(pos, up)
        self.holding, self.hold_from, self.hold_far, self.rest = True, pos, 0.0, None

    def end(self, step, closed, away):
        self.holding = False
        if closed and away:
            self.slip_step = step if self.slip_step is None else self.slip_step
            self.placed_step = None
        else:
            self.placed_step = step if self.hold_far >= CARRIED else None


class FailureTaxonomy:
    """The observer: start(env) after the episode's warm-up, observe(action) after each env.step with
    the action taken (LIBERO's units: the gripper +1 closed), classify(...) at the end. What a step costs
    it is kept (observe_ms in the facts)."""

    def start(self, env):
        e = env.env
        self.env, model = env, e.sim.model
        self.data = e.sim.data._data
        names = list(e.objects_dict)
        for name in e.fixtures_dict:  # a fixture with a joint can be held (a drawer's handle, a knob)
            if name in e.obj_body_id and any(model.body_jntnum[b] for b in _subtree(model, e.obj_body_id[name])):
                names.append(name)
        self.names = names
        self.geom_object = np.full(model.ngeom, -1, dtype=np.int64)
        for i, name in enumerate(names):
            for b in _subtree(model, e.obj_body_id[name]):
                self.geom_object[model.body_geomadr[b]:model.body_geomadr[b] + model.body_geomnum[b]] = i
        self.finger_side = np.zeros(model.ngeom, dtype=np.int64)
        fingers = e.robots[0].gripper.important_geoms
        for bit, group in ((1, "left_finger"), (2, "right_finger")):
            for g in fingers[group]:
                self.finger_side[model.geom_name2id(g)] = bit
        self.goal = goal_predicates(env)
        goal_objects = {p["object"] for p in self.goal}
        self.others = np.array([n not in goal_objects for n in names])
        self.tracks = {}  # goal object -> _Track
        for p in self.goal:
            if p["object"] in names and p["object"] not in self.tracks:
                b = e.obj_body_id[p["object"]]
                self.tracks[p["object"]] = _Track(names.index(p["object"]), b, *self._pose(b), p["kind"] == "push")
        self.targets = {}  # a target that is an object: its body and pose at the start
        for p in self.goal:
            if p["target"] in e.objects_dict:
                b = e.obj_body_id[p["target"]]
                self.targets[p["target"]] = (b, *self._pose(b))
        n = len(names)
        self.run, self.free = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self.holding, self.none = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        self.t, self.first_close, self.held_other, self.closed, self.pending = 0, None, None, [], False
        self.cost_s = 0.0

    def _pose(self, body):
        return np.array(self.data.xpos[body]), np.array(self.data.xmat[body][2::3])

    def _target_xy(self, p):
        """The middle of a predicate's target in x and y: its body's, or its region's site."""
        e = self.env.env
        if p["target"] in e.obj_body_id:
            return np.array(self.data.xpos[e.obj_body_id[p["target"]]][:2])
        try:
            return np.array(self.data.site_xpos[e.sim.model.site_name2id(p["target"])][:2])
        except (ValueError, KeyError):
            return None

    def _held(self):
        """Which objects both fingers touch now (the gripper is closed): MuJoCo's contact list."""
        n = self.data.ncon
        if n == 0:
            return self.none
        c = self.data.contact
        g1, g2 = c.geom1[:n], c.geom2[:n]
        side = self.finger_side[g1] | self.finger_side[g2]
        obj = np.maximum(self.geom_object[g1], self.geom_object[g2])
        hit = np.flatnonzero((side > 0) & (side < 3) & (obj >= 0))
        if len(hit) == 0:
            return self.none
        touch = np.zeros(len(self.names), dtype=np.int64)
        np.bitwise_or.at(touch, obj[hit], side[hit])
        return touch == 3

    def observe(self, action):
        t0 = time.perf_counter()
        t, closed = self.t, bool(action[6] > 0)
        self.t += 1
        self.closed.append(closed)
        if closed and self.first_close is None:
            self.first_close = t
        # An open gripper holds nothing: with no hold under way either, the contacts are not read
        # (most steps of most episodes).
        started = ended = held = None
        if closed or self.pending:
            held = self._held() if closed else self.none
            self.run = np.where(held, self.run + 1, 0)
            self.free = np.where(held, 0, self.free + 1)
            started = ~self.holding & (self.run >= HOLD_STEPS)
            ended = self.holding & (self.free >= LOST_STEPS)
            self.holding = (self.holding | started) & ~ended
            self.pending = bool(self.holding.any() or self.run.any())
            if self.held_other is None and np.any(started & self.others):
                self.held_other = self.names[int(np.flatnonzero(started & self.others)[0])]
        for name, k in self.tracks.items():
            if started is not None and started[k.index]:
                k.begin(*self._pose(k.body))
                k.held_steps += HOLD_STEPS
            elif ended is not None and ended[k.index]:
                k.prev = self._pose(k.body)[0]
                self._end(name, k, t - LOST_STEPS + 1, k.prev)
            elif k.holding:
                k.held_steps += bool(held[k.index])
                pos = np.array(self.data.xpos[k.body])
                k.hold_far = max(k.hold_far, float(np.linalg.norm(pos - k.hold_from)))
            elif k.rest is None:  # let go: where it comes to rest
                pos, up = self._pose(k.body)
                if float(np.linalg.norm(pos - k.prev)) < SETTLED:
                    k.rest = (pos, up)
                k.prev = pos
        self.cost_s += time.perf_counter() - t0

    def _end(self, name, k, step, pos):
        p = next(p for p in self.goal if p["object"] == name)
        target = self._target_xy(p) if p["target"] else None
        away = target is None or float(np.linalg.norm(pos[:2] - target)) > NEAR_XY
        k.end(step, self.closed[step], away)

    def _nearly_met(self, p):
        """Whether a predicate not met is nearly met at the end, and the object's gap from its target's
        middle in x and y (m; None where it has no target)."""
        e = self.env.env
        if p["kind"] in ("place", "push"):
            target = self._target_xy(p)
            if target is None or p["object"] not in e.obj_body_id:
                return False, None
            gap = float(np.linalg.norm(self.data.xpos[e.obj_body_id[p["object"]]][:2] - target))
            try:
                lo, _ = extent(self.env, p["object"])
                tlo, thi = extent(self.env, p["target"])
            except ValueError:
                return False, gap
            return bool(gap <= NEAR_XY and tlo[2] - 0.01 <= lo[2] <= thi[2] + ABOVE), gap
        if p["name"] == "turnon":
            try:
                on = min(e.get_object(p["object"]).object_properties["articulation"]["default_turnon_ranges"])
                q = max(e.object_states_dict[p["object"]].get_joint_state())
            except (KeyError, AttributeError, ValueError, TypeError):
                return False, None
            return bool(on > 0 and q >= TURNED * on), None
        return False, None

    def classify(self, success, steps, max_steps, stopped):
        """The episode's class (one of FAILURE_CLASSES; None for a success) and the facts it rests on."""
        e = self.env.env
        for name, k in self.tracks.items():  # a hold ending in the last steps ends at its first free step
            if k.holding and self.free[k.index] > 0:
                self._end(name, k, self.t - int(self.free[k.index]), np.array(self.data.xpos[k.body]))
        unmet = []
        if not success:
            evaluate = getattr(e, "_eval_predicate", None)
            unmet = [p for p in self.goal if evaluate is None or not evaluate(p["predicate"])]
        focus = (unmet or self.goal or [None])[0]
        k = self.tracks.get(focus["object"]) if focus else None
        knocked = None
        if k is not None and not k.holding:
            k.knocked |= k.moved_from_rest(*self._pose(k.body))
        if k is not None and k.knocked:
            knocked = focus["object"]
        elif focus is not None and focus["target"] in self.targets:
            b, p0, z0 = self.targets[focus["target"]]
            pos, up = self._pose(b)
            if float(np.linalg.norm(pos - p0)) > MOVED or _tilt(z0, up) > TIPPED:
                knocked = focus["target"]
        nearly, gap = self._nearly_met(focus) if focus is not None and not success else (False, None)
        facts = {"object": focus["object"] if focus else None, "first_close_step": self.first_close,
                 "held_steps": k.held_steps if k else 0, "held_other": self.held_other,
                 "slip_step": k.slip_step if k else None, "placed_step": k.placed_step if k else None,
                 "held_at_end": bool(k and k.holding), "knocked": knocked,
                 "goal_gap_m": None if gap is None else round(gap, 4), "nearly_met": nearly,
                 "observe_ms": 1000 * self.cost_s / max(self.t, 1)}
        if success:
            return None, facts
        grasp = focus is not None and focus["kind"] == "place"
        held_any = any(t.held_steps for t in self.tracks.values()) or self.held_other is not None
        if grasp and self.first_close is None:
            return "never closed", facts
        if grasp and not held_any:
            return "closed on nothing", facts
        if self.held_other is not None and facts["held_steps"] == 0:
            return "wrong object", facts
        if facts["slip_step"] is not None:
            return "dropped", facts
        if grasp and facts["placed_step"] is not None and not facts["held_at_end"]:
            return "wrong place", facts
        if knocked is not None:
            return "knocked over", facts
        if nearly and steps >= max_steps and not stopped:
            return "out of time, nearly met", facts
        return "other", facts


def failure_counts(episodes):
    """Of an eval's episodes (one configuration's): how many failed, and how many of those fell in each
    class (FAILURE_CLASSES, then NOT_CLASSIFIED for an episode of a log from before the taxonomy)."""
    failed = [e for e in episodes if not e["success"]]
    counts = {c: 0 for c in FAILURE_CLASSES + (NOT_CLASSIFIED,)}
    for e in failed:
        counts[e.get("failure") or NOT_CLASSIFIED] += 1
    return len(failed), counts


def failure_table(result):
    """results.md's "What failed": a row per configuration, a column per class (the failures in it,
    and their % of the configuration's failures), and the taxonomy's own cost a step."""
    configs, eps = result["configs"], result["episodes"]
    rows = {c: failure_counts([e for e in eps if e["config"] == c]) for c in configs}
    classes = list(FAILURE_CLASSES) + ([NOT_CLASSIFIED] if any(r[1][NOT_CLASSIFIED] for r in rows.values()) else [])
    lines = ["", "What failed: each failed episode's class, from the sim's state (the first rule that holds, in this "
             "order: docs/manual/libero.md, the failure taxonomy), failures and % of the configuration's failures:", "",
             "| configuration | failed | " + " | ".join(classes) + " |", "| --- | ---: |" + " ---: |" * len(classes)]
    for c in configs:
        n_failed, counts = rows[c]
        n = sum(e["config"] == c for e in eps)
        cells = [f"{counts[k]} ({100 * counts[k] / n_failed:.0f}%)" if counts[k] else "0" for k in classes]
        lines.append(f"| {c} | {n_failed}/{n} | " + " | ".join(cells) + " |")
    timed = [e for e in eps if "failure_facts" in e and "timing_ms" in e]  # (not a twin's, nor a reused one)
    if timed:
        cost = [e["failure_facts"]["observe_ms"] for e in timed]
        steps = [p + r + c for e in timed for p, r, c in zip(e["timing_ms"]["physics"], e["timing_ms"]["render"],
                                                              e["timing_ms"]["controller"])]
        share = f", {100 * np.mean(cost) / np.mean(steps):.2f}% of a step" if steps and np.mean(steps) > 0 else ""
        lines += ["", f"The taxonomy's observer took {np.mean(cost):.3f} ms a step on average{share} (at most "
                  f"{max(cost):.3f} in an episode; {len(timed)} episodes timed here)."]
    return lines


def failure_picture(result, path):
    """The failures of each configuration as a stacked bar, a colour a class (failures.png)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    configs, eps = result["configs"], result["episodes"]
    rows = [failure_counts([e for e in eps if e["config"] == c])[1] for c in configs]
    classes = list(FAILURE_CLASSES) + ([NOT_CLASSIFIED] if any(r[NOT_CLASSIFIED] for r in rows) else [])
    colours = plt.get_cmap("tab10").colors
    fig, ax = plt.subplots(figsize=(1.4 * len(configs) + 4.5, 3.6))
    bottom = np.zeros(len(configs))
    for i, k in enumerate(classes):
        heights = np.array([r[k] for r in rows], dtype=float)
        unknown = k == NOT_CLASSIFIED
        ax.bar(configs, heights, bottom=bottom, label=k, color="#eeeeee" if unknown else colours[i],
               hatch="//" if unknown else None, edgecolor="#888888" if unknown else None)
        bottom += heights
    ax.set_ylabel("failed episodes")
    ax.set_ylim(0, max(1.0, float(bottom.max()) * 1.05))
    ax.set_title(f"{result['suite']}: what failed ({int(bottom.sum())} failed episodes)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
