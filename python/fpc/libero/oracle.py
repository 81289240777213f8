"""The oracle: the privileged supervisor on LIBERO, which answers from the sim's state by the expert's
own targets (the pose rule) or by the gripper change tried ahead in the physics and undone (the
outcome rule), in the supervisor's seat (fpc-oracle, failures) or judging another supervisor's answers.
"""
import time

import numpy as np

from .experts import PickPlaceExpert, extent, grasp_point, pick_place_goal


def eef_position(env):
    """The end effector's position (robot0_eef_pos: the gripper's grip site) read from the sim."""
    e = env.env
    return np.array(e.sim.data.site_xpos[e.robots[0].eef_site_id], dtype=np.float64)


def oracle_delta(env, goal, event, grasp_offset=None, place_height=None):
    """The privileged correction at a keyframe, in metres in the robot's (world-aligned) frame, by
    the expert's own targets (PickPlaceExpert._plan): at a close, the grasp point of the goal's
    object as it lies now minus the hand; at an open, the held object's middle over the target's
    middle in x and y, and the hand at the expert's release height `place_height` in z (its place
    waypoint, planned when the episode starts; None: z not judged)."""
    obj, target = goal
    lo, hi = extent(env, obj)
    centre = (lo + hi) / 2
    if event == "close":
        return grasp_point(lo, hi, grasp_offset)[0] - eef_position(env)
    tlo, thi = extent(env, target)
    tcentre = (tlo + thi) / 2
    dz = 0.0 if place_height is None else place_height - eef_position(env)[2]
    return np.array([tcentre[0] - centre[0], tcentre[1] - centre[1], dz])


class SimSnapshot:
    """Everything a LIBERO step changes, kept so that a branch (steps tried ahead) leaves the episode
    as it was: MuJoCo's integration state (qpos, qvel, act, ctrl, the solver's warm start), the
    env's step count and clock, the grippers' accumulated commands and the observables' sampling
    clocks. The object-state trackers of fixtures (lights, faucets) are not kept: pick and place
    only."""

    def __init__(self, env):
        import mujoco
        e = env.env
        self.e, self.mujoco = e, mujoco
        self.model, self.data = e.sim.model._model, e.sim.data._data
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.state = np.empty(mujoco.mj_stateSize(self.model, self.spec))
        mujoco.mj_getState(self.model, self.data, self.state, self.spec)
        self.counters = (e.timestep, e.cur_time, e.done, e.ignore_done)
        self.grippers = [np.copy(r.gripper.current_action) for r in e.robots]
        self.observables = {k: (o._time_since_last_sample, o._current_delay, np.copy(o._current_observed_value),
                                o._sampled) for k, o in e._observables.items()}

    def restore(self):
        e = self.e
        self.mujoco.mj_setState(self.model, self.data, self.state, self.spec)
        e.sim.forward()
        e.timestep, e.cur_time, e.done, e.ignore_done = self.counters
        for r, g in zip(e.robots, self.grippers):
            r.gripper.current_action = np.copy(g)
        for k, (t, delay, value, sampled) in self.observables.items():
            o = e._observables[k]
            o._time_since_last_sample, o._current_delay, o._current_observed_value, o._sampled = (
                t, delay, np.copy(value), sampled)


# The outcome rule's branches (LIBERO steps at 20 Hz): a close held, then a lift; an open held.
OUTCOME_CLOSE_STEPS, OUTCOME_LIFT_STEPS, OUTCOME_OPEN_STEPS = 12, 15, 20
OUTCOME_LIFTED = 0.03  # m the object's bottom must rise in the lift for a grasp


def branch_outcome(env, goal, event):
    """Tries the gripper change ahead in LIBERO's physics and undoes it (SimSnapshot): at a close,
    the fingers closed where the hand is (OUTCOME_CLOSE_STEPS, no motion) and lifted
    (OUTCOME_LIFT_STEPS at half an OSC unit up); the grasp holds when the goal's object rose
    OUTCOME_LIFTED with it. At an open, the fingers opened (OUTCOME_OPEN_STEPS, no motion); the
    release holds when LIBERO's own goal predicates are met. Returns whether it held."""
    e = env.env
    obj = goal[0]
    snap = SimSnapshot(env)
    e.ignore_done = True  # a branch near the step limit must not end the episode
    try:
        if event == "close":
            bottom = extent(env, obj)[0][2]
            for _ in range(OUTCOME_CLOSE_STEPS):
                e.step([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
            for _ in range(OUTCOME_LIFT_STEPS):
                e.step([0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0])
            return bool(extent(env, obj)[0][2] - bottom >= OUTCOME_LIFTED)
        for _ in range(OUTCOME_OPEN_STEPS):
            e.step([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
        return bool(e._check_success())
    finally:
        snap.restore()


ORACLE_RULES = ("pose", "outcome")


class LiberoOracle:
    """The oracle supervisor on LIBERO (privileged state, as the sim's). Its correction is
    oracle_delta in x, y and z, a clause per axis off by more than `tolerance` (Small up to 10 cm,
    Large beyond); the rotation is not judged. Whether it says No is the rule's:
      pose     the paper generator's pose rule (docs/paper-notes.md): No when an axis is off by
               more than `tolerance` (1 cm, the rule's own, by default) from the expert's target;
      outcome  the gripper change tried ahead in the physics (branch_outcome): Yes when the grasp
               or the release holds, whatever the pose; else No with the correction (the largest
               axis when none is off by more than `tolerance`).
    As a callable for fpc.Supervisor.callable; `record` (a list) gets each keyframe's image, event,
    delta and answer text."""

    def __init__(self, grasp_offset=None, record=None, tolerance=0.01, rule="pose"):
        import fpc
        if rule not in ORACLE_RULES:
            raise ValueError(f"LiberoOracle: rule {rule!r}: expected one of {', '.join(ORACLE_RULES)}")
        self.fpc, self.grasp_offset, self.record, self.tolerance, self.rule = fpc, grasp_offset, record, tolerance, rule
        self.env, self.goal, self.place_height = None, None, None
        self.branches = 0  # the outcome rule's branches

    def start(self, env):
        self.env, self.goal = env, pick_place_goal(env)
        if self.goal is not None:  # the expert's place waypoint, planned as the expert plans it
            self.place_height = float(PickPlaceExpert(env, *self.goal, grasp_offset=self.grasp_offset)._plan()[5][0][2])

    def __call__(self, image, instruction, event):
        if self.goal is None:
            return "Yes."
        d = oracle_delta(self.env, self.goal, event, self.grasp_offset, self.place_height)
        named = np.where(np.abs(d) > self.tolerance, d, 0.0)  # within 1 cm the rule says Yes anyway
        if self.rule == "outcome":
            held = branch_outcome(self.env, self.goal, event)
            self.branches += 1
            if held:
                named = np.zeros(3)
            elif not np.any(named):  # a failure within the tolerance: the axis furthest off, Small
                k = int(np.argmax(np.abs(d)))
                named[k] = (1.0 if d[k] >= 0 else -1.0) * max(abs(float(d[k])), 0.0101)
        text = self.fpc.render_delta(float(named[0]), float(named[1]), float(named[2]), 0.0)
        if self.record is not None:
            self.record.append({"image": image, "event": event, "delta": [float(v) for v in d] + [0.0],
                                "answer": text})
        return text


class JudgedSupervisor:
    """A supervisor backend with the oracle judging each of its answers: in the supervisor's seat
    (fpc.Supervisor.callable) it answers what `backend` answers, and keeps the oracle's answer to
    the same keyframe beside it (`judged`, in call order), so an eval measures the supervisor's
    accuracy on the keyframes the policy reaches in closed loop. The oracle's own time is kept
    apart (each call's in `oracle_call_s`) and left out of the supervisor's in the step costs."""

    def __init__(self, backend, grasp_offset=None, tolerance=0.01, rule="pose"):
        self.backend, self.oracle = backend, LiberoOracle(grasp_offset, tolerance=tolerance, rule=rule)
        self.judged, self.oracle_call_s = [], []

    def start(self, env):
        self.oracle.start(env)
        self.judged, self.oracle_call_s = [], []

    def __call__(self, image, instruction, event):
        t0 = time.perf_counter()
        self.judged.append(self.oracle(image, instruction, event))
        self.oracle_call_s.append(time.perf_counter() - t0)
        return self.backend.ask_text(image, instruction, event)
