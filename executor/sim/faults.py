"""Faults injected in the simulated workcell (never in the robot's decisions), deterministic per seed.

``NAME@STEP`` names a fault and the step of the given plan it concerns (1-based):

| fault | what happens in the simulator |
|---|---|
| ``slip`` | the part of STEP (inserting, aligning) slips out of the gripper as it is lifted, 2-8 cm up |
| ``push`` | after STEP, a loose part a later step carries is pushed 4-12 cm across the table |
| ``tool-drop`` | the tool of STEP (a mount-tool or a tool step) falls off the gripper onto the table just after it is mounted, 3-10 cm along its rest |
| ``out-of-reach`` | the part of STEP starts where the arm of STEP cannot reach it and the other arm can |
| ``missing`` | the part of STEP is taken out of the cell after step STEP-1 (STEP 1: before anything moves) |
| ``undone`` | after STEP, its effect is undone: its part is pulled out (with the parts assembled onto it) and laid on the table |

A fault fires once, at the first executed step doing what plan step STEP does (action, part,
reference, tool; the arm may differ after a replan). The injector reads and moves the
simulator's true state: it is the world's side, as executor.sim is.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from domains.errors import InputError
from domains.se3 import FloatArray, rot_z_T, trans
from domains.skills import SkillScript
from executor.grounding import GroundedStep
from executor.sim.scene import Setup
from executor.sim.world import World

#: Actions that carry a part (a part can slip out of the gripper only then).
CARRYING = ("inserting", "aligning")
#: How high (m) above where it was picked a slipping part leaves the fingers.
SLIP_HEIGHT = (0.02, 0.08)
#: How far (m) a pushed part slides.
PUSH_DISTANCE = (0.04, 0.12)
#: Where a part out of one arm's reach stands: x about the board, |y| on the other arm's side (m).
SIDE_X = (-0.06, 0.08)
SIDE_Y = (0.20, 0.28)
#: How far (m) a dropped tool lands from its rest, along its length.
DROP_SHIFT = (0.03, 0.10)
#: Clearance (m) a moved part or tool keeps from every other object.
SPACING = 0.05
#: The table the parts stand on (base frame, m): x and y ranges (inside the camera's view).
TABLE = ((0.40, 0.95), (-0.45, 0.45))
#: Where a part taken out of the cell is kept (base frame, m): outside the camera's view.
AWAY = (3.0, 3.0, 0.0)


class Workcell(Protocol):
    """What the injector needs of a cell: its world, its arms' drivers, a way to run a motion."""

    @property
    def world(self) -> World: ...

    @property
    def drivers(self) -> Mapping[str, Any]: ...

    def do(self, outcome: Any) -> None: ...


#: placements, arm -> whether the arm reaches the fault's part there (executor.reach's answer).
Reaches = Callable[[Mapping[str, FloatArray], str], bool]


class Fault(StrEnum):
    """The fault classes of ``pad execute --fault`` and ``pad reproduce faults``."""

    SLIP = "slip"
    PUSH = "push"
    TOOL_DROP = "tool-drop"
    OUT_OF_REACH = "out-of-reach"
    MISSING = "missing"
    UNDONE = "undone"


#: The faults a replanning robot can recover from (with ``missing`` no plan remains).
RECOVERABLE = (Fault.SLIP, Fault.PUSH, Fault.TOOL_DROP, Fault.OUT_OF_REACH, Fault.UNDONE)


@dataclass(frozen=True)
class FaultSpec:
    """One fault: its class, the plan step it concerns (1-based) and what it acts on."""

    fault: Fault
    step: int
    subject: str  # the part or tool it acts on ('' for push: drawn when it fires)

    def __str__(self) -> str:
        return f"{self.fault.value}@{self.step}"


def parse_fault(text: str, steps: Sequence[GroundedStep]) -> FaultSpec:
    """``NAME@STEP`` checked against the grounded plan; InputError (one line) when it does not fit."""
    name, at, num = text.partition("@")
    where = f"--fault {text}"
    try:
        fault = Fault(name.strip().lower())
    except ValueError:
        raise InputError(f"{where}: unknown fault '{name}'; known: {', '.join(f.value for f in Fault)}") from None
    if not at or not num.strip().isdigit():
        raise InputError(f"{where}: expected NAME@STEP with STEP a plan step number (1-{len(steps)})")
    k = int(num)
    if not 1 <= k <= len(steps):
        raise InputError(f"{where}: step {k} is out of range: the plan has {len(steps)} steps")
    st = steps[k - 1]
    need = {
        Fault.SLIP: ("an inserting or aligning step", st.action in CARRYING),
        Fault.TOOL_DROP: ("a mount-tool step or a step with a tool", st.tool is not None),
        Fault.PUSH: ("a step with a part still to carry after it", _to_push(steps, k) != []),
    }.get(fault, ("a step acting on a part", st.part is not None))
    if not need[1]:
        raise InputError(f"{where}: step {k} {st.text} does not fit: {fault.value} needs {need[0]}")
    subject = st.tool if fault == Fault.TOOL_DROP else (st.part if fault != Fault.PUSH else "")
    return FaultSpec(fault, k, subject or "")


def _to_push(steps: Sequence[GroundedStep], k: int) -> list[str]:
    """Parts that steps after step k carry and that no step up to k has moved."""
    moved = {s.part for s in steps[:k] if s.part is not None and s.action in CARRYING}
    later = [s.part for s in steps[k:] if s.part is not None and s.action in CARRYING]
    return [p for p in dict.fromkeys(later) if p not in moved]


@dataclass
class Event:
    """What a fault did, for the report."""

    fault: str
    step: int  # the executed step it came with (0: before anything moved)
    detail: str

    def to_json(self) -> dict[str, object]:
        """JSON-able dict."""
        return {"fault": self.fault, "executed_step": self.step, "detail": self.detail}


@dataclass
class Injector:
    """Fires one fault in a cell, seeded; see the module doc for when and what."""

    spec: FaultSpec
    steps: Sequence[GroundedStep]  # the plan the fault's STEP refers to
    script: SkillScript
    seed: int = 0
    reaches: Reaches | None = None  # for out-of-reach: executor.reach's answer in a scene
    setup: Setup | None = None  # the initial scene: where tools rest and parts stood
    events: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng([self.seed, 22])
        self.target = self.steps[self.spec.step - 1]
        self.fired = False

    # ---- hooks the closed loop calls -------------------------------------------------------
    def start(self, cell: Workcell) -> None:
        """Before the first observation: a part missing from the start, a part out of one arm's reach."""
        if self.spec.fault == Fault.MISSING and self.spec.step == 1:
            self._take_away(cell, 0)
        elif self.spec.fault == Fault.OUT_OF_REACH:
            self._out_of_reach(cell)

    @contextlib.contextmanager
    def during(self, cell: Workcell, st: GroundedStep, k: int) -> Iterator[None]:
        """While executed step k runs: a slipping part."""
        if self.fired or self.spec.fault != Fault.SLIP or not self._same(st, self.target):
            yield
            return
        drv = cell.drivers[st.arm]
        world = cell.world
        part = st.part or ""
        height = float(self.rng.uniform(*SLIP_HEIGHT))
        picked: list[float] = []
        before = drv.on_tick

        def tick() -> None:
            if before is not None:
                before()
            if self.fired or world.grasped.get(st.arm) != part:
                return
            z = float(world.pose(part)[2, 3])
            if not picked:
                picked.append(z)
            elif z - picked[0] >= height:
                world.release(st.arm)
                self.fired = True
                self.events.append(Event(self.spec.fault.value, k, f"{part} slipped out of the {st.arm} gripper "
                                                                 f"{height * 1e2:.1f} cm above where it was picked"))

        drv.on_tick = tick
        try:
            yield
        finally:
            drv.on_tick = before

    @contextlib.contextmanager
    def step(self, cell: Workcell, st: GroundedStep, k: int) -> Iterator[None]:
        """Executed step k with the fault's share: ``during`` while it runs, ``after`` once it ends."""
        with self.during(cell, st, k):
            yield
        self.after(cell, st, k)

    def around(self, cell: Workcell) -> Callable[[GroundedStep], contextlib.AbstractContextManager[None]]:
        """``step`` for Executor.execute (the step's plan index is its executed index)."""
        return lambda st: self.step(cell, st, st.index)

    def after(self, cell: Workcell, st: GroundedStep, k: int) -> None:
        """After executed step k, before the robot looks: push, tool-drop, undone, missing."""
        if self.fired:
            return
        f, K = self.spec.fault, self.spec.step
        if f == Fault.PUSH and self._same(st, self.target):
            self._push(cell, k)
        elif f == Fault.TOOL_DROP and st.action == "mount-tool" and st.tool == self.spec.subject:
            self._drop_tool(cell, st.arm, k)
        elif f == Fault.UNDONE and self._same(st, self.target):
            self._undo(cell, st, k)
        elif f == Fault.MISSING and K > 1 and self._same(st, self.steps[K - 2]):
            self._take_away(cell, k)

    # ---- the faults ------------------------------------------------------------------------
    @staticmethod
    def _same(a: GroundedStep, b: GroundedStep) -> bool:
        return (a.action, a.part, a.reference, a.tool) == (b.action, b.part, b.reference, b.tool)

    def _settle(self, cell: Workcell, seconds: float = 0.4) -> None:
        world = cell.world
        cell.do(cell.drivers[world.arms[0]].hold(seconds))

    def _free_spot(self, cell: Workcell, centre: FloatArray, radius: tuple[float, float], avoid: str) -> FloatArray:
        """A table position ``radius`` from ``centre`` (x, y), SPACING clear of every other object."""
        world = cell.world
        others = [world.pose(o)[:2, 3] for o in world.objects if o != avoid and o not in world.mounted.values()]
        xy = np.asarray(centre[:2], dtype=float)
        for _ in range(200):
            a = self.rng.uniform(-np.pi, np.pi)
            r = self.rng.uniform(*radius)
            xy = np.asarray(centre[:2], dtype=float) + r * np.array([np.cos(a), np.sin(a)])
            inside = all(lo <= xy[i] <= hi for i, (lo, hi) in enumerate(TABLE))
            if inside and all(np.linalg.norm(xy - o) >= SPACING for o in others if np.linalg.norm(o - centre[:2]) > 1e-6):
                return xy
        return xy

    def _stand(self, cell: Workcell, part: str, xy: FloatArray, z: float) -> None:
        """Stand ``part`` upright at (xy, z) with a random yaw and let it settle."""
        world = cell.world
        T = trans(float(xy[0]), float(xy[1]), z) @ rot_z_T(float(self.rng.uniform(-np.pi, np.pi)))
        world.set_object_pose(part, T)

    def _push(self, cell: Workcell, k: int) -> None:
        world = cell.world
        candidates = [p for p in _to_push(self.steps, self.spec.step) if p in world.objects]
        if not candidates:
            return
        part = candidates[int(self.rng.integers(len(candidates)))]
        T0 = world.pose(part)
        xy = self._free_spot(cell, T0[:3, 3], PUSH_DISTANCE, part)
        self._stand(cell, part, xy, float(T0[2, 3]))
        self._settle(cell)
        self.fired = True
        moved = np.linalg.norm(world.pose(part)[:2, 3] - T0[:2, 3])
        self.events.append(Event(self.spec.fault.value, k, f"{part} pushed {moved * 1e2:.1f} cm across the table"))

    def _drop_tool(self, cell: Workcell, arm: str, k: int) -> None:
        world = cell.world
        tool = self.spec.subject
        if world.mounted.get(arm) != tool:
            return
        # it lands along its own place on the table (tools rest side by side, each along its
        # length: executor.sim.scene), not across another tool
        rest = self._rest(tool, world)
        T = rest.copy()
        T[:3, 3] += rest[:3, 0] * float(self.rng.choice([-1.0, 1.0]) * self.rng.uniform(*DROP_SHIFT))
        world.unmount(arm, T)
        self._settle(cell)
        self.fired = True
        self.events.append(Event(self.spec.fault.value, k, f"{tool} fell off the {arm} gripper onto the table"))

    def _rest(self, tool: str, world: World) -> FloatArray:
        setup = self.setup
        if setup is not None and tool in setup.rests:
            return np.array(setup.rests[tool], dtype=float)
        return np.array(world.pose(tool), dtype=float)

    def _dependents(self, part: str) -> list[str]:
        """Parts the script assembles onto ``part`` (through the composites its steps create)."""
        made = {s.result for s in self.script.steps if s.part == part}
        out: list[str] = []
        for s in self.script.steps:
            if s.reference in made and s.part != part:
                out.append(s.part)
                made |= {t.result for t in self.script.steps if t.part == s.part}
        return list(dict.fromkeys(out))

    def _undo(self, cell: Workcell, st: GroundedStep, k: int) -> None:
        world = cell.world
        part = st.part or ""
        taken = [part] + [p for p in self._dependents(part) if p in world.seated]
        for p in taken:
            world.unseat(p)
            home = self._home(p, world)
            xy = self._free_spot(cell, home[:3, 3], (0.0, 0.04), p)
            self._stand(cell, p, xy, float(home[2, 3]))
        self._settle(cell)
        self.fired = True
        what = " and ".join(taken)
        self.events.append(Event(self.spec.fault.value, k, f"{what} pulled out and laid on the table"))

    def _home(self, part: str, world: World) -> FloatArray:
        setup = self.setup
        if setup is not None and part in setup.placements:
            return np.array(setup.placements[part], dtype=float)
        return np.array(world.pose(part), dtype=float)

    def _out_of_reach(self, cell: Workcell) -> None:
        world = cell.world
        arm, part = self.target.arm, self.spec.subject
        others = [a for a in world.arms if a != arm]
        if not others or self.reaches is None or part not in world.objects:
            return
        placements = {o: world.pose(o) for o in world.objects}
        T, found = out_of_reach_pose(placements, part, arm, others[0], self.reaches, self.rng)
        world.set_object_pose(part, T)
        self._settle(cell)
        self.fired = True
        where = "" if found else " (no spot found where only that arm reaches it)"
        self.events.append(Event(self.spec.fault.value, 0, f"{part} starts on the {others[0]} arm's side, "
                                                           f"out of the {arm} arm's reach{where}"))

    def _take_away(self, cell: Workcell, k: int) -> None:
        world = cell.world
        part = self.spec.subject
        if part not in world.objects:
            return
        world.unseat(part)
        world.model.body_gravcomp[world.model.body(part).id] = 1.0  # it waits outside, still
        world.set_object_pose(part, trans(*AWAY))
        self.fired = True
        self.events.append(Event(self.spec.fault.value, k, f"{part} taken out of the cell"))


def out_of_reach_pose(
    placements: Mapping[str, FloatArray], part: str, arm: str, other: str, reaches: Reaches,
    rng: np.random.Generator, tries: int = 24,
) -> tuple[FloatArray, bool]:
    """A pose for ``part`` on the ``other`` arm's side where ``reaches`` says ``arm`` cannot reach
    it and ``other`` can; (pose, found). Upright as it stands, a random yaw, SPACING clear."""
    x0 = float(placements["baseboard"][0, 3]) if "baseboard" in placements else 0.65
    side = 1.0 if other == "left" else -1.0
    start = np.array(placements[part], dtype=float)
    T = start
    for _ in range(tries):
        T = start.copy()
        T[:2, 3] = [x0 + rng.uniform(*SIDE_X), side * rng.uniform(*SIDE_Y)]
        T = T @ rot_z_T(float(rng.uniform(-np.pi, np.pi)))
        if any(np.linalg.norm(T[:2, 3] - np.asarray(v)[:2, 3]) < SPACING for k, v in placements.items() if k != part):
            continue
        trial = {**placements, part: T}
        if not reaches(trial, arm) and reaches(trial, other):
            return T, True
    return T, False
