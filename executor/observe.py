"""What the robot sees of the workcell between plan steps, as facts of the assembly domain.

An observation looks at every object the task expects through the AR-marker tracker (a long
look: the observations the postcondition check averages) and derives:

- **where things are**: the observed pose of each object in the camera's view; an object seen
  outside the workcell (``VIEW``), or whose markers were never seen, is *unseen* (missing);
- **what each gripper holds**: a tool whose observed pose is within ``MOUNT_DISTANCE`` of a
  gripper's grasp centre (known from the arm's joint sensors) is mounted on it; a tool believed
  mounted whose markers all face away from the camera (a hammer held on its side) stays mounted
  and is not missing: the robot holds it and has not let go, and a tool that falls lies on the
  table, markers up, where it is seen;
- **objects out of sight**: an object whose markers all face away from the camera (a tool
  knocked onto its side) is believed where it was last seen: a hidden marker is no evidence
  that the object left. An object never seen, or seen outside the workcell, is *unseen*;
- **assembly states reached**: per part, the script's steps on it in order. Step j's state is
  reached when the part, in its reference's frame, is within tolerance of S'j (modulo the
  part's symmetry), or on the way from S'j to the next step's S'j+1 (a bolt part-way down under
  the hammer is inserted, not yet hammered in: its position within tolerance of the segment,
  its axis upright within tolerance). States accumulate (domains/assembly/domain.pddl), so the
  states reached are those of the steps up to the last one reached.

The robot's belief keeps a hysteresis: a state is believed reached when observed within the
robot's own check tolerance (``Tolerances.observed_*``), and a state believed reached stays so
until observed beyond the success tolerance (``Tolerances.true_*``): marker noise alone does not
flip it. The same classification on the simulator's true poses, at the success tolerance, is the
*truth* the faults table compares the belief with (``truth``); the robot never reads it.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from domains.catalogue import Catalogue
from domains.se3 import FloatArray, inv_T
from domains.skills import SkillScript
from domains.state import AssemblyState
from domains.vocabulary import STATE_FOR_ACTION
from executor.sim.markers import PerceptionLost
from executor.skills.cell import Cell, upright
from executor.tolerances import TOLERANCES, Tolerances

#: The camera's view of the workcell (base frame, m): x, y and z ranges. A marker seen outside it
#: belongs to something that left the cell.
VIEW = ((0.2, 1.2), (-0.7, 0.7), (-0.35, 0.6))
#: A tool observed this close (m) to a gripper's grasp centre is mounted on that gripper.
MOUNT_DISTANCE = 0.08


@dataclass(frozen=True)
class Observation:
    """One look at the cell: object poses (base frame), unseen objects, mounted tools (arm ->
    tool), states reached per part (PDDL state names, in the script's order), and its cost (s)."""

    poses: Mapping[str, FloatArray]
    unseen: tuple[str, ...]
    mounted: Mapping[str, str]
    states: Mapping[str, tuple[str, ...]]
    time_s: float = 0.0
    truth: bool = False  # made from the simulator's true poses (the faults table's referee)
    errors: Mapping[str, tuple[float, float]] = field(default_factory=dict)  # per part: to its last state

    def to_json(self) -> dict[str, object]:
        """What was seen, for the execution report (poses as positions in mm)."""
        return {
            "seen": {k: [round(float(v) * 1e3, 1) for v in T[:3, 3]] for k, T in self.poses.items()},
            "unseen": list(self.unseen),
            "mounted": dict(self.mounted),
            "states": {k: list(v) for k, v in self.states.items() if v},
            "time_s": round(self.time_s, 4),
        }


def in_view(T: FloatArray) -> bool:
    """Whether a pose's origin is inside the camera's view of the workcell."""
    return all(lo <= float(T[i, 3]) <= hi for i, (lo, hi) in enumerate(VIEW))


@dataclass(frozen=True)
class _Step:
    """One script step as the classifier uses it: part, frame object, goal S' and state name."""

    part: str
    frame: str
    goal: FloatArray
    state: str


class Observer:
    """Observes a cell for one task: the expected objects, the script's states, the tolerances."""

    def __init__(
        self,
        catalogue: Catalogue,
        script: SkillScript,
        objects: Iterable[str],
        *,
        tolerances: Tolerances | None = None,
    ) -> None:
        self.catalogue = catalogue
        self.objects = tuple(dict.fromkeys(objects))
        self.tol = tolerances or TOLERANCES
        self.steps: dict[str, list[_Step]] = {}
        for st in script.steps:
            self.steps.setdefault(st.part, []).append(
                _Step(st.part, script.base_of(st.reference), np.asarray(st.state.matrix, dtype=float),
                      STATE_FOR_ACTION[st.action])
            )

    # ---- looking --------------------------------------------------------------------------
    def observe(
        self, cell: Cell, believed: Mapping[str, tuple[str, ...]] | None = None,
        held: Mapping[str, str] | None = None, last: Mapping[str, FloatArray] | None = None,
    ) -> Observation:
        """A long look through the markers; ``believed``: the states the robot believed so far,
        ``held``: the tools it believed mounted (arm -> tool), ``last``: the poses it saw last.
        The look draws its marker noise from ``cell.look`` when the cell has that stream (looking
        between steps leaves the skills' own noise as it is without looking), else ``cell.tracker``."""
        t0 = time.perf_counter()
        tracker = getattr(cell, "look", None) or cell.tracker
        looks = tracker.noise.looks * self.tol.check_observations
        poses: dict[str, FloatArray] = {}
        unseen: list[str] = []
        hidden: set[str] = set()  # no marker faces the camera (not: seen elsewhere)
        outside: dict[str, FloatArray] = {}  # seen outside the workcell's view
        for oid in self.objects:
            if oid not in cell.world.objects:
                unseen.append(oid)
                continue
            try:
                T = tracker.observe(oid, looks=looks)
            except PerceptionLost:
                unseen.append(oid)
                hidden.add(oid)
                continue
            if not in_view(T):
                unseen.append(oid)
                outside[oid] = T
                continue
            # the fixed board lies flat on the table the robot knows (as the skills take it)
            poses[oid] = upright(T, np.eye(4)) if oid in cell.world.fixed else T
        # a tool at a gripper is in the hand even where the arm parks it outside the workcell
        mounted = self._mounted(cell, {**poses, **outside})
        unseen = [o for o in unseen if o not in mounted.values()]
        for arm, tool in (held or {}).items():  # held on its side, markers away: still in the hand
            if tool in hidden and arm not in mounted:
                mounted[arm] = tool
                unseen.remove(tool)
        for oid in sorted(hidden & set(last or {})):  # markers turned away: where it was last seen
            if oid in unseen and oid not in mounted.values():
                poses[oid] = np.asarray((last or {})[oid], dtype=float)
                unseen.remove(oid)
        states, errors = self.states(poses, believed or {}, truth=False)
        return Observation(poses, tuple(unseen), mounted, states, time.perf_counter() - t0, False, errors)

    def truth(self, cell: Cell) -> Observation:
        """The same facts from the simulator's true poses at the success tolerance (never a decision's input)."""
        t0 = time.perf_counter()
        poses: dict[str, FloatArray] = {}
        unseen: list[str] = []
        for oid in self.objects:
            if oid not in cell.world.objects or not in_view(cell.world.pose(oid)):
                unseen.append(oid)
            else:
                poses[oid] = cell.world.pose(oid)
        mounted = {arm: tool for arm, tool in cell.world.mounted.items() if tool in poses}
        states, errors = self.states(poses, {}, truth=True)
        return Observation(poses, tuple(unseen), mounted, states, time.perf_counter() - t0, True, errors)

    def _mounted(self, cell: Cell, poses: Mapping[str, FloatArray]) -> dict[str, str]:
        """arm -> the tool seen at its grasp centre (the grasp centre from the arm's joint sensors)."""
        out: dict[str, str] = {}
        for arm, drv in cell.drivers.items():
            here = drv.gripper_pose()[:3, 3]
            near = [
                (float(np.linalg.norm(T[:3, 3] - here)), oid)
                for oid, T in poses.items()
                if self.catalogue.get(oid).kind == "tool"
            ]
            near = [n for n in near if n[0] <= MOUNT_DISTANCE]
            if near:
                out[arm] = min(near)[1]
        return out

    # ---- states ---------------------------------------------------------------------------
    def states(
        self, poses: Mapping[str, FloatArray], believed: Mapping[str, tuple[str, ...]], *, truth: bool
    ) -> tuple[dict[str, tuple[str, ...]], dict[str, tuple[float, float]]]:
        """Per part the states reached at ``poses`` (base frame), and the error (mm, deg) to the
        last one; ``believed``: the states believed so far (hysteresis), ``truth``: judged at the
        success tolerance (see the module doc)."""
        states: dict[str, tuple[str, ...]] = {}
        errors: dict[str, tuple[float, float]] = {}
        for part, steps in self.steps.items():
            if part not in poses:
                states[part] = ()
                continue
            held = set(believed.get(part, ()))
            reached = -1
            for j, st in enumerate(steps):
                if st.frame not in poses:
                    break
                S = inv_T(poses[st.frame]) @ poses[part]
                err = AssemblyState.from_matrix(S).error_to(
                    AssemblyState.from_matrix(st.goal), self.catalogue.get(part).symmetry
                )
                mm, deg = self._limits(truth or st.state in held)
                if (err[0] <= mm and err[1] <= deg) or self._on_the_way(S, steps, j, truth):
                    reached = j
                    errors[part] = err
            states[part] = tuple(s.state for s in steps[: reached + 1])
        return states, errors

    def _limits(self, loose: bool) -> tuple[float, float]:
        """The tolerances a state is judged at: the success one for the truth and for a state
        believed already (hysteresis), the robot's check otherwise."""
        if loose:
            return self.tol.true_mm, self.tol.true_deg
        return self.tol.observed_mm, self.tol.observed_deg

    def _on_the_way(self, S: FloatArray, steps: list[_Step], j: int, truth: bool) -> bool:
        """Whether the part (pose S in step j's frame) lies between S'j and S'j+1: past step j.
        When step j+1 only turns the part where it is (a bolt wrenched where the hammer left it),
        the part at S'j's position with its axis upright is past step j whatever its angle: the
        angle is step j+1's business, and a turn that ends a few degrees short leaves step j done."""
        if j + 1 >= len(steps) or steps[j + 1].frame != steps[j].frame:
            return False
        a, b = steps[j].goal[:3, 3], steps[j + 1].goal[:3, 3]
        p = S[:3, 3]
        ab = b - a
        mm, deg = self._limits(truth)
        axis = steps[j].goal[:3, :3].T @ S[:3, :3] @ np.array([0.0, 0.0, 1.0])
        tilt = float(np.degrees(np.arccos(np.clip(axis[2], -1.0, 1.0))))
        if float(ab @ ab) * 1e6 <= mm**2:  # the same position within tolerance: a turn
            return float(np.linalg.norm(p - a)) * 1e3 <= mm and tilt <= deg
        u = float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
        off = float(np.linalg.norm(p - (a + u * ab))) * 1e3
        return 0.0 < u < 1.0 and off <= mm and tilt <= deg
