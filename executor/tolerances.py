"""The executor's tolerances, in one place: when a step succeeds, and when the robot believes so.

- **Success** is judged on the simulator's *true* final state: within ``true_mm`` and
  ``true_deg`` of the learned state S'i, modulo the part's symmetry (3 mm / 3 deg, the precision
  perception reaches: Table 5).
- **The robot's own check** (the postcondition it repeats a step for) sees the state only
  through the AR markers. It averages ``check_observations`` observations (each one the mean of
  the tracker's looks) and accepts within ``observed_mm`` / ``observed_deg``: the margin to the
  true tolerance is the marker noise, so that a state the robot believes done is within the
  true tolerance but for rare noise (such a step counts as a ``perception`` failure).

``TOLERANCES`` is what every execution uses unless told otherwise; reports state it
(``Tolerances.to_json``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Tolerances:
    """Success on the truth, and the robot's check on its observation (mm, deg)."""

    true_mm: float = 3.0
    true_deg: float = 3.0
    observed_mm: float = 2.0
    observed_deg: float = 2.0
    check_observations: int = 4

    def __post_init__(self) -> None:
        for name in ("true_mm", "true_deg", "observed_mm", "observed_deg"):
            value = getattr(self, name)
            if not value > 0 or value == float("inf"):
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        if self.check_observations < 1:
            raise ValueError(f"check_observations must be at least 1, got {self.check_observations}")

    def to_json(self) -> dict[str, float | int]:
        """The tolerances as reports state them."""
        return asdict(self)


#: The tolerances every execution uses unless told otherwise.
TOLERANCES = Tolerances()
