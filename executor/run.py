"""Executing a plan on the simulated robot: each step repeated until its postcondition S'i holds.

Per skill step (paper §5): observe the reference part through its marker (Eq. 26) -> generalise
the action's primitive in the anchor frame (Eq. 25) -> gripper poses via the tool or the part in
hand -> IK -> position commands -> MuJoCo. After each attempt the state is observed again and
compared with S'i modulo the part's symmetry. A step fails on excessive joint torque (paper's
criterion 1), on time-out (criterion 2: attempts or simulated time used up), on an unreachable
waypoint, an arm collision, or a lost marker; later steps then do not run.

The skills (executor.skills) make one attempt each; this module holds the step loop, the
postcondition check and the reports. Anchor frames per action are the skills' business (see
executor.skills.carrying and executor.skills.tooling).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field

import numpy as np

from domains.catalogue import Catalogue
from domains.se3 import FloatArray, inv_T
from domains.state import AssemblyState
from executor.grounding import GroundedStep
from executor.motion import Limits, Unreachable
from executor.reach import check_steps, model_for
from executor.report import Cause, ExecutionReport, Failure, StepReport
from executor.sim.markers import MarkerNoise, PerceptionLost
from executor.sim.objects import Friction
from executor.sim.scene import Setup
from executor.skills import SKILLS, Cell, StepFailed
from executor.tolerances import TOLERANCES, Tolerances
from learning.primitives import Primitive
from robots import Robot

LOG = logging.getLogger("pad.executor")


@dataclass(frozen=True)
class Budget:
    """Criterion 2: attempts per action and simulated seconds per step."""

    attempts: Mapping[str, int] = field(
        default_factory=lambda: {
            "inserting": 4,
            "aligning": 4,
            "hammering": 8,
            # the wrench's jaw can slip off the head part-way through the primitive's turn (the
            # arm lags under the turn's load): an attempt may leave most of the turn to do, and
            # the turn within the fine turn's reach is made by the fine turn on a later attempt
            "wrenching": 6,
            "screwing": 12,
        }
    )
    seconds: float = 240.0


class Executor:
    """Runs grounded plan steps in one workcell (executor.skills.Cell) with the learned primitives."""

    def __init__(
        self,
        catalogue: Catalogue,
        setup: Setup,
        primitives: Mapping[str, Primitive],
        *,
        robot: Robot | None,
        seed: int = 0,
        noise: MarkerNoise | None = None,
        tolerances: Tolerances | None = None,
        budget: Budget | None = None,
        limits: Limits | None = None,
        friction: Friction | None = None,
        active_arm: str = "left",
    ) -> None:
        self.cell = Cell(
            catalogue,
            setup,
            primitives,
            robot=robot,
            seed=seed,
            noise=noise,
            limits=limits,
            friction=friction,
            active_arm=active_arm,
        )
        self.catalogue = catalogue
        self.setup = setup
        self.world = self.cell.world
        self.physics = self.cell.physics
        self.tracker = self.cell.tracker
        self.drivers = self.cell.drivers
        self.log = self.cell.log
        self.primitives = primitives
        self.tol = tolerances or TOLERANCES
        self.coordinate = False  # set by execute (the plan uses several arms) or by a caller running steps
        self.budget = budget or Budget()
        self.keyframes: list[tuple[str, float]] = []  # (label, sim time) for renders
        self.on_keyframe: Callable[[str], object] | None = None  # set by renderers

    # ---- the loop ---------------------------------------------------------------------------
    def execute(
        self, steps: Sequence[GroundedStep], *, around: Callable[[GroundedStep], AbstractContextManager[object]] | None = None
    ) -> ExecutionReport:
        """Run the steps in order; stop at the first failure. ``around(step)`` wraps each step
        (the simulator's fault injection, executor.sim.faults)."""
        wall0, sim0 = time.perf_counter(), self.world.data.time
        reports: list[StepReport] = []
        failure = None
        # a plan using several arms parks the idle one before each step (one-arm plans keep the
        # parking the workcell starts with; every motion is checked against it either way)
        self.coordinate = len({st.arm for st in steps}) > 1
        for st in steps:
            with around(st) if around is not None else nullcontext():
                rep = self.run_step(st)
            reports.append(rep)
            if not rep.success:
                failure = Failure(
                    st.index, st.action, rep.cause or Cause.PERCEPTION, rep.detail, rep.state
                )
                break
        wall = time.perf_counter() - wall0
        sim = float(self.world.data.time - sim0)
        coord = self.cell.coordinator
        return ExecutionReport(
            success=failure is None,
            steps=tuple(reports),
            failure=failure,
            sim_time_s=sim,
            wall_time_s=wall,
            real_time_factor=sim / wall if wall > 0 else 0.0,
            extra={"tolerances": self.tol.to_json(), **({} if coord is None else {"arms": coord.counts()})},
        )

    def run_step(self, st: GroundedStep) -> StepReport:
        """One plan step with its repetitions; never raises for a physical failure."""
        t0 = self.world.data.time
        if st.action == "mount-tool":
            T = self.cell.mount_pose(st.arm, st.tool or "")
            self.world.mount(st.arm, st.tool or "", T)
            return StepReport(st.index, st.text, st.action, attempts=1, success=True)
        if st.action == "unmount-tool":
            rest = self.setup.rests.get(
                st.tool or "", self.setup.placements.get(st.tool or "", np.eye(4))
            )
            self.world.unmount(st.arm, np.asarray(rest))
            return StepReport(st.index, st.text, st.action, attempts=1, success=True)
        if st.action not in self.primitives:
            return self._report(
                st, 0, Cause.NO_PRIMITIVE, f"no learned primitive for '{st.action}'", t0
            )
        attempts = 0
        try:
            if self.coordinate:
                self.cell.make_room(st)
            while True:
                stop = self._out_of_budget(st, attempts, t0)
                if stop:
                    return self._report(st, attempts, Cause.TIMEOUT, stop, t0)
                attempts += 1
                self.cell.ready(st.arm)
                SKILLS[st.action](self.cell, st)
                self._keyframe(f"step{st.index}-{st.action}-{attempts}")
                if self._believed_done(st, attempts):
                    break
        except StepFailed as f:
            self.cell.safe_stop(st.arm)
            return self._report(st, attempts, f.cause, f.detail, t0)
        except Unreachable as u:
            self.cell.safe_stop(st.arm)
            return self._report(st, attempts, Cause.UNREACHABLE, str(u), t0)
        except PerceptionLost as p:
            self.cell.safe_stop(st.arm)
            return self._report(st, attempts, Cause.PERCEPTION, str(p), t0)
        rep = self._report(st, attempts, None, "", t0)
        if not rep.success:  # the robot believed it done: the observation misled it
            return StepReport(
                **{
                    **rep.__dict__,
                    "cause": Cause.PERCEPTION,
                    "detail": "observed state within tolerance, true state not",
                }
            )
        return rep

    def _out_of_budget(self, st: GroundedStep, attempts: int, t0: float) -> str:
        """Why criterion 2 stops the step now ('' while attempts and simulated time remain)."""
        if attempts >= self.budget.attempts.get(st.action, 4):
            return f"postcondition not reached in {attempts} attempts"
        if self.world.data.time - t0 > self.budget.seconds:
            return f"postcondition not reached in {self.budget.seconds:.0f} s"
        return ""

    def _believed_done(self, st: GroundedStep, attempts: int) -> bool:
        """The postcondition check on the observed state, after an attempt."""
        err = self._observed_error(st)
        LOG.debug(
            "step %d %s attempt %d: observed error %.1f mm %.1f deg; true %s",
            st.index,
            st.action,
            attempts,
            err[0],
            err[1],
            self._error(st, self._state(st, observed=False)),
        )
        return err[0] <= self.tol.observed_mm and err[1] <= self.tol.observed_deg

    def place(self, part: str, frame: str, S: FloatArray) -> bool:
        """The operator puts ``part`` at state S (4x4, in ``frame``'s model frame) and lets it settle.

        For starting a step from the state an earlier step leaves; True when the part sits in a hole.
        """
        self.world.set_object_pose(part, self.world.pose(frame) @ np.asarray(S, dtype=float))
        seated = self.physics.try_seat(part) is not None
        self.cell.do(self.drivers[self.world.arms[0]].hold(0.2))
        return seated

    def check_reachable(self, steps: Sequence[GroundedStep]) -> None:
        """Before anything moves: ExecutionError (bad input) naming the first step its arm cannot make.

        The poses each step needs where the scene puts the parts (executor.reach, the same needs
        the reach facts of a problem come from).
        """
        if self.world.robot is None:
            return
        check_steps(steps, self.setup.placements, self.catalogue, self.primitives, model_for(self.world.robot))

    # ---- observation ------------------------------------------------------------------------
    def _state(self, st: GroundedStep, observed: bool) -> FloatArray:
        assert st.part is not None and st.frame is not None
        if observed:  # a long look: the check averages several observations' worth of looks
            looks = self.tracker.noise.looks * self.tol.check_observations
            T_frame = self.tracker.observe(st.frame, looks=looks)
            return inv_T(T_frame) @ self.tracker.observe(st.part, looks=looks)
        return inv_T(self.world.pose(st.frame)) @ self.world.pose(st.part)

    def _error(self, st: GroundedStep, S: FloatArray) -> tuple[float, float]:
        assert st.part is not None and st.goal is not None
        sym = self.catalogue.get(st.part).symmetry
        return AssemblyState.from_matrix(S).error_to(AssemblyState.from_matrix(st.goal), sym)

    def _observed_error(self, st: GroundedStep) -> tuple[float, float]:
        return self._error(st, self._state(st, observed=True))

    def _report(
        self, st: GroundedStep, attempts: int, cause: Cause | None, detail: str, t0: float
    ) -> StepReport:
        S = self._state(st, observed=False)
        e_mm, e_deg = self._error(st, S)
        ok = cause is None and e_mm <= self.tol.true_mm and e_deg <= self.tol.true_deg
        state = AssemblyState.from_matrix(S)
        return StepReport(
            st.index,
            st.text,
            st.action,
            attempts=attempts,
            success=ok,
            cause=cause,
            detail=detail,
            error_mm=round(e_mm, 3),
            error_deg=round(e_deg, 3),
            state={
                "translation_mm": [round(v, 2) for v in state.translation_mm],
                "euler_deg": [round(v, 2) for v in state.euler_deg],
            },
            sim_time_s=round(float(self.world.data.time - t0), 3),
        )

    def _keyframe(self, label: str) -> None:
        self.keyframes.append((label, float(self.world.data.time)))
        if self.on_keyframe is not None:
            self.on_keyframe(label)
