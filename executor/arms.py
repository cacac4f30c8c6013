"""Two arms in one plan: one arm moves at a time, the idle one parks clear of the working one.

Plan steps run one after another, so one arm works while the other waits. Before a step the
waiting arm goes to a *parking*: its home joints with the shoulder swung outward (and, where
that is not enough, raised), chosen among a fixed list of candidates as the first one that
1. keeps ``PARK_CLEARANCE`` between the two arms' bodies (links, hand, and what each holds: a
   mounted tool, a grasped part) at every configuration the working arm is predicted to take
   for the step (IK of the step's poses, executor.reach), and
2. can be reached: the joint-space move there stays ``MOTION_CLEARANCE`` away from the working
   arm where it stands and from the table, the turntable and the loose objects.
Then every motion of an arm is checked before it runs (``check_motion``): along its joint
waypoints its body must stay ``MOTION_CLEARANCE`` away from the other arm's. A motion that
would come closer is re-planned by parking the other arm elsewhere (a candidate that clears
this motion and the prediction); when none does, it is not run and the step fails with cause
``collision`` and the closest approach as its detail. While anything moves, an arm-arm contact
in the simulation stops the motion (``monitor``) and is counted.

Both arms never move at once: a concurrent motion would have to be proved collision-free over
both swept volumes at once, which buys time the paper's plans do not need (their steps are
sequential by construction).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from executor.clearance import BODY_CLEARANCE, ArmClearance, Closest, arm_contacts
from executor.motion import Driver, Outcome
from executor.report import Cause
from executor.sim.world import World

FloatArray = np.ndarray

#: Shoulder swing outward (rad, s0) and lift (rad added to s1: negative raises) of the parkings
#: tried, in order (the first is the executor's default parking).
PARK_SWINGS = ((0.9, 0.0), (1.2, 0.0), (0.9, -0.4), (1.5, -0.4), (0.6, 0.0), (0.6, -0.4))
#: Clearance (m) between the parked arm's body and the working arm's predicted configurations.
PARK_CLEARANCE = 0.04
#: Clearance (m) kept along every motion, to the other arm and (parking moves) to the workcell.
MOTION_CLEARANCE = 0.01
#: Joint-space samples checked along a move between two configurations, and the largest joint
#: step (rad) left unchecked between waypoints.
JOINT_SAMPLES = 12
JOINT_STEP = 0.1
#: Seconds given to a parking move (slower if the joint speed limits need it).
PARK_SECONDS = 1.2


def joint_path(q0: FloatArray, q1: FloatArray, n: int = JOINT_SAMPLES) -> FloatArray:
    """(n, 7) configurations along the straight joint-space move from q0 to q1 (q1 included)."""
    s = np.linspace(0.0, 1.0, n + 1)[1:, None]
    return np.asarray(q0, dtype=float) + s * (np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))


def densify(qs: FloatArray, step: float = JOINT_STEP) -> FloatArray:
    """Joint waypoints with samples added where neighbours are more than ``step`` rad apart."""
    out = [qs[0]]
    for a, b in zip(qs[:-1], qs[1:], strict=True):
        n = int(np.ceil(float(np.abs(b - a).max()) / step))
        out += list(joint_path(a, b, n)) if n > 1 else [b]
    return np.asarray(out)


class Coordinator:
    """Parks the idle arms of a World and checks each motion against them first."""

    def __init__(self, world: World, drivers: Mapping[str, Driver]) -> None:
        if world.robot is None:
            raise ValueError("coordinating arms needs a world with a robot")
        self.world = world
        self.drivers = drivers
        self.clearance = ArmClearance(world)
        self.contacts = 0  # control ticks on which the two arms touched
        self.replanned = 0  # motions that needed another parking of the other arm
        self.refused = 0  # motions not run because no parking cleared them
        self._predicted: dict[str, FloatArray] = {}  # working arm -> its predicted configurations
        self._busy = False  # a parking move is under way (its own motion is checked here)

    def others(self, arm: str) -> list[str]:
        """The arms other than ``arm``."""
        return [a for a in self.world.arms if a != arm]

    def parkings(self, arm: str) -> list[FloatArray]:
        """The candidate parked configurations of ``arm``, in the order they are tried."""
        assert self.world.robot is not None
        home = np.asarray(self.world.robot.arms[arm].home, dtype=float)
        drv = self.drivers[arm]
        sign = -1.0 if arm == "right" else 1.0
        out = []
        for swing, lift in PARK_SWINGS:
            q = home.copy()
            q[0] += sign * swing
            q[1] += lift
            out.append(np.clip(q, drv.q_lo, drv.q_hi))
        return out

    # ---- parking ------------------------------------------------------------------------------
    def _clears(self, other: str, q_other: FloatArray, arm: str, qs: FloatArray, margin: float) -> Closest:
        return self.clearance.along(arm, qs, other, other_q=q_other, distmax=max(2 * margin, 0.05))

    def _reachable(self, other: str, q_park: FloatArray, working: str) -> str:
        """'' when ``other`` can move to ``q_park`` clear of the working arm and the workcell; else why not."""
        path = joint_path(self.drivers[other].q(), q_park)
        c = self.clearance.along(other, path, working, distmax=0.05)
        if c.distance < MOTION_CLEARANCE:
            return f"its way there passes {c.describe()}"
        s = self.clearance.to_scene(other, path, distmax=0.05)
        if s.distance < MOTION_CLEARANCE:
            return f"its way there passes {s.describe()}"
        return ""

    def _park_one(self, other: str, working: str, qs: FloatArray, margin: float) -> Outcome:
        """Move ``other`` to the first parking that clears ``qs`` of ``working`` by ``margin``."""
        here = self.drivers[other].q()
        closest: Closest | None = None
        why = ""
        for q_park in [here, *self.parkings(other)]:
            c = self._clears(other, q_park, working, np.asarray(qs), margin)
            if c.distance < margin:
                if closest is None or c.distance > closest.distance:
                    closest = c
                continue
            if q_park is here:
                return Outcome(True)
            why = self._reachable(other, q_park, working)
            if why:
                continue
            self._busy = True
            try:
                out = self.drivers[other].move_joints(q_park, PARK_SECONDS)
            finally:
                self._busy = False
            if not out.ok:
                return Outcome(False, out.cause or Cause.COLLISION, f"parking the {other} arm failed: {out.detail}")
            return Outcome(True)
        near = closest.describe() if closest is not None else why
        return Outcome(False, Cause.COLLISION, f"no parking of the {other} arm clears the {working} arm's motion ({near})")

    def prepare(self, working: str, predicted: Sequence[FloatArray]) -> Outcome:
        """Before a step of ``working``: park every other arm clear of its predicted configurations."""
        qs = np.vstack([self.drivers[working].q(), *[np.asarray(q, dtype=float) for q in predicted]])
        self._predicted[working] = qs
        for other in self.others(working):
            v = self._park_one(other, working, qs, PARK_CLEARANCE)
            if not v.ok:
                return v
        return Outcome(True)

    # ---- every motion ---------------------------------------------------------------------------
    def clear(self, arm: str, qs: FloatArray) -> bool:
        """Whether ``arm`` can move through ``qs`` with the other arms where they stand (nothing moves)."""
        qs = densify(np.atleast_2d(np.asarray(qs, dtype=float)))
        if self.clearance.to_body(arm, qs).distance < BODY_CLEARANCE:
            return False
        return all(self.clearance.along(arm, qs, o, distmax=0.05).distance >= MOTION_CLEARANCE
                   for o in self.others(arm))

    def check_motion(self, arm: str, qs: FloatArray) -> Outcome:
        """Before ``arm`` moves through joint waypoints ``qs`` (n, 7): clear of the others, or re-parked."""
        if self._busy:
            return Outcome(True)  # a parking move, checked when it was chosen
        qs = densify(np.atleast_2d(np.asarray(qs, dtype=float)))
        body = self.clearance.to_body(arm, qs)
        if body.distance < BODY_CLEARANCE:
            self.refused += 1
            return Outcome(False, Cause.COLLISION, f"the {arm} arm's motion would come within {BODY_CLEARANCE * 1e3:.0f} mm of the robot's body: {body.describe()}")
        for other in self.others(arm):
            c = self.clearance.along(arm, qs, other, distmax=0.05)
            if c.distance >= MOTION_CLEARANCE:
                continue
            predicted = self._predicted.get(arm)
            need = qs if predicted is None else np.vstack([qs, predicted])
            v = self._park_one(other, arm, need, MOTION_CLEARANCE)
            if not v.ok:
                self.refused += 1
                return Outcome(False, Cause.COLLISION, f"the {arm} arm's motion would pass {c.describe()}; {v.detail}")
            self.replanned += 1
        return Outcome(True)

    def counts(self) -> dict[str, int]:
        """What the coordination did, for the execution report."""
        return {"arm_contacts": self.contacts, "replanned": self.replanned, "refused": self.refused}

    def monitor(self) -> Outcome:
        """During motion, every control tick: an arm-arm contact is a collision (and is counted)."""
        touching = arm_contacts(self.world)
        if not touching:
            return Outcome(True)
        self.contacts += 1
        a, b = touching[0]
        return Outcome(False, Cause.COLLISION, f"arm-arm contact between {a} and {b}")
