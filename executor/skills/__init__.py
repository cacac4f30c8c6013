"""The robot's skills, one attempt at a plan step each, and the registry the step loop uses.

A skill is a function ``(cell, step) -> None`` (executor.skills.cell.Skill): it acts in the
workcell and returns when its attempt is over; the step loop then observes whether S'i holds.
Add an action by writing its skill and registering it in ``SKILLS``.
"""

from __future__ import annotations

from executor.skills.carrying import carry
from executor.skills.cell import Cell, Skill, StepFailed
from executor.skills.tooling import hammer, turn

#: Robot skill per action.
SKILLS: dict[str, Skill] = {
    "inserting": carry,
    "aligning": carry,
    "hammering": hammer,
    "wrenching": turn,
    "screwing": turn,
}

__all__ = ["SKILLS", "Cell", "Skill", "StepFailed"]
