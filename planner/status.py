"""What a planning run can end in, shared by the engines and the front end."""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass, field


class Status(enum.StrEnum):
    """How a planning run ended (the value is what ``--json`` prints)."""

    SOLVED = "solved"
    UNSOLVABLE = "unsolvable"
    TIMEOUT = "timeout"

    @property
    def exit_code(self) -> int:
        """The CLI's exit code: 0 solved, 1 no plan exists, 3 time-out."""
        return {Status.SOLVED: 0, Status.UNSOLVABLE: 1, Status.TIMEOUT: 3}[self]


class Search(enum.StrEnum):
    """What the engine is asked for: the first plan, an optimal one, or improving plans."""

    FIRST = "first"
    OPTIMAL = "optimal"
    ANYTIME = "anytime"


@dataclass(frozen=True)
class RawResult:
    """What an engine returned: status, ground steps (name, args), seconds, its log."""

    status: Status
    steps: tuple[tuple[str, tuple[str, ...]], ...] = ()
    time_s: float = 0.0
    log: str = field(default="", repr=False)


_STEP = re.compile(r"^\s*\(([^()]*)\)")


def read_steps(text: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The ``(name arg ...)`` lines of an engine's plan output, lower case."""
    out = []
    for line in text.splitlines():
        m = _STEP.match(line.split(";", 1)[0])
        if m:
            words = m.group(1).lower().split()
            out.append((words[0], tuple(words[1:])))
    return tuple(out)
