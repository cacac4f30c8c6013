"""Execution reports: one per plan step (attempts, final state error, success, failure cause)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

#: Failure causes of execution reports (CONTRACTS.md §9).
CAUSES = ("torque", "timeout", "unreachable", "no-primitive", "collision", "perception")
FORMAT = "pad.execution-report/1"


@dataclass(frozen=True)
class StepReport:
    """One plan step: attempts made, success, cause (None when it succeeded), true final state and its error."""

    step: int
    text: str
    action: str
    attempts: int
    success: bool
    cause: str | None = None
    detail: str = ""
    error_mm: float | None = None  # true state vs S'i, modulo symmetry
    error_deg: float | None = None
    state: dict[str, Any] | None = None  # true final state: translation_mm, euler_deg (Eq. 15)
    sim_time_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict."""
        return asdict(self)


@dataclass(frozen=True)
class ExecutionReport:
    """A whole execution: its steps (up to the first failure), the failure, and timing."""

    success: bool
    steps: tuple[StepReport, ...]
    failure: dict[str, Any] | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The ``pad execute --json`` object."""
        return {
            "format": FORMAT,
            "success": self.success,
            "steps": [s.to_json() for s in self.steps],
            "failure": self.failure,
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "real_time_factor": round(self.real_time_factor, 3),
            **self.extra,
        }
