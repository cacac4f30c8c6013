"""IPC plan files: read, write, and the frozen plan model shared with the executor."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from domains.errors import InputError, PDDLSyntaxError

_STEP = re.compile(
    r"^\s*(?:(?P<time>\d+(?:\.\d*)?)\s*:\s*)?\(\s*(?P<body>[^()]*?)\s*\)\s*(?:\[\s*(?P<dur>[^\]]*)\])?\s*$"
)
_COST = re.compile(r"cost\s*=\s*(?P<cost>-?\d+(?:\.\d+)?)", re.IGNORECASE)
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")


@dataclass(frozen=True)
class PlanStep:
    """One ground action of a plan: lower-case name, arguments, 1-based source line and column
    of the action name (0 if built)."""

    name: str
    args: tuple[str, ...]
    line: int = 0
    col: int = field(default=0, compare=False)

    def __str__(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"


@dataclass(frozen=True)
class Plan:
    """A sequential plan; ``cost`` is the declared or computed cost (number of steps when unit)."""

    steps: tuple[PlanStep, ...]
    cost: float | None = None

    def __len__(self) -> int:
        return len(self.steps)


def parse_plan(text: str, *, file: str = "<plan>") -> Plan:
    """Parse IPC plan text: ``(action a b)`` per line, optional ``t: (...) [d]``, ``;`` comments."""
    steps: list[PlanStep] = []
    cost: float | None = None
    if "\x00" in text:
        raise PDDLSyntaxError("binary file, not a plan", file=file, line=1, column=1)
    for number, raw in enumerate(text.splitlines(), start=1):
        code, _, comment = raw.partition(";")
        if comment:
            m = _COST.search(comment)
            if m:
                cost = float(m.group("cost"))
        if not code.strip():
            continue
        m = _STEP.match(code)
        column = len(code) - len(code.lstrip()) + 1
        if not m:
            raise PDDLSyntaxError(
                f"expected '(action arg ...)', got {code.strip()!r}", file=file, line=number, column=column
            )
        words = m.group("body").split()
        if not words:
            raise PDDLSyntaxError("empty action '()'", file=file, line=number, column=column)
        for word in words:
            if not _NAME.match(word):
                raise PDDLSyntaxError(f"invalid name {word!r} in plan step", file=file, line=number, column=column)
        steps.append(PlanStep(words[0].lower(), tuple(w.lower() for w in words[1:]), number, m.start("body") + 1))
    if cost is not None and cost == int(cost):
        cost = float(int(cost))
    return Plan(tuple(steps), cost)


def read_plan(path: str | Path) -> Plan:
    """Read an IPC plan file (raises InputError when it cannot be read)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read plan {str(p)!r}: {err.strerror or err}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise PDDLSyntaxError("binary file, not a plan", file=str(p), line=1, column=1) from None
    return parse_plan(text, file=str(p))


def format_plan(plan: Plan) -> str:
    """One ``(action arg ...)`` per line, then ``; cost = N`` (N = plan cost or its length)."""
    lines = [str(step) for step in plan.steps]
    cost = plan.cost if plan.cost is not None else float(len(plan.steps))
    shown = str(int(cost)) if float(cost).is_integer() else repr(cost)
    unit = " (unit cost)" if plan.cost is None or cost == len(plan.steps) else ""
    lines.append(f"; cost = {shown}{unit}")
    return "\n".join(lines) + "\n"
