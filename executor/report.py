"""Execution reports (``pad.execution-report/1``): one entry per plan step (attempts, final state
error, success, failure cause), the failure that stopped the run, and timing."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

from domains.files import write_atomic

FORMAT = "pad.execution-report/1"


class Cause(StrEnum):
    """Why a step failed (the paper's criteria 1 and 2, and what a simulated robot adds)."""

    TORQUE = "torque"  # criterion 1: a joint at its torque limit for a while
    TIMEOUT = "timeout"  # criterion 2: attempts or simulated time used up
    UNREACHABLE = "unreachable"  # no IK solution for a waypoint or a target
    NO_PRIMITIVE = "no-primitive"  # the action has no learned primitive
    COLLISION = "collision"  # an arm link pushed on something
    PERCEPTION = "perception"  # a marker out of view, or the observation misled the robot
    DROPPED = "dropped"  # the carried part is not in the gripper (it slipped out)
    NO_PLAN = "no-plan"  # replanning: no plan reaches the goal from what is observed


#: The failure causes' names, as reports write them.
CAUSES = tuple(c.value for c in Cause)


@dataclass(frozen=True)
class StepReport:
    """One plan step: attempts made, success, cause (None when it succeeded), true final state and its error."""

    step: int
    text: str
    action: str
    attempts: int
    success: bool
    cause: Cause | None = None
    detail: str = ""
    error_mm: float | None = None  # true state vs S'i, modulo symmetry
    error_deg: float | None = None
    state: dict[str, Any] | None = None  # true final state: translation_mm, euler_deg (Eq. 15)
    sim_time_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict."""
        out = asdict(self)
        out["cause"] = None if self.cause is None else self.cause.value
        return out


@dataclass(frozen=True)
class Failure:
    """The step that stopped an execution: its index and action, the cause, a detail, its true state."""

    step: int | None
    action: str | None
    cause: Cause
    detail: str
    state: dict[str, Any] | None = None
    when: str | None = None  # set when the execution never started (e.g. the reachability check)

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict (``when`` only when set)."""
        out: dict[str, Any] = {
            "step": self.step,
            "action": self.action,
            "cause": self.cause.value,
            "detail": self.detail,
            "state": self.state,
        }
        if self.when is not None:
            out["when"] = self.when
        return out


@dataclass(frozen=True)
class ExecutionReport:
    """A whole execution: its steps (up to the first failure), the failure, and timing."""

    success: bool
    steps: tuple[StepReport, ...]
    failure: Failure | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    extra: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def not_started(failure: Failure) -> ExecutionReport:
        """The report of an execution stopped before anything moved."""
        return ExecutionReport(False, (), failure, 0.0, 0.0, 0.0)

    def to_json(self) -> dict[str, Any]:
        """The ``pad.execution-report/1`` object (timing only when a step ran: else nothing was simulated)."""
        out: dict[str, Any] = {
            "format": FORMAT,
            "success": self.success,
            "steps": [s.to_json() for s in self.steps],
            "failure": None if self.failure is None else self.failure.to_json(),
        }
        if self.steps:
            out["sim_time_s"] = round(self.sim_time_s, 3)
            out["wall_time_s"] = round(self.wall_time_s, 3)
            out["real_time_factor"] = round(self.real_time_factor, 3)
        return {**out, **self.extra}


def write_report(path: Path, doc: dict[str, Any]) -> Path:
    """Write a report document (``ExecutionReport.to_json()`` and what a caller adds) atomically."""
    write_atomic(path, json.dumps(doc, indent=2) + "\n")
    return path
