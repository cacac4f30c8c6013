"""A minimal subset of hard constraints and goals that has no plan (deletion-based).

Each item is dropped in turn and the rest re-checked; an item whose removal leaves the rest
without a plan is dropped for good. Constraints are tried before goals, so the subset keeps
the goals the constraints stop. A re-check is first decided, when it can be, by the delete
relaxation of the task with its orderings compiled to monitors (planner.compile): an
unreachable goal there proves the subset has no plan without a search. Otherwise the project's
planner front end decides; a re-check that runs out of time keeps the item, and the subset is
then reported as possibly not minimal.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from planner.compile import compile_constraints, conjoin, hard_constraints, strip_preferences
from planner.model import And, Domain, Formula, Problem
from planner.world import World

#: Seconds one planner re-check may take at most.
CHECK_TIMEOUT = 20.0


@dataclass(frozen=True)
class Conflict:
    """Goals and constraints that together have no plan; ``proven``: every re-check finished."""

    goals: tuple[str, ...]
    constraints: tuple[str, ...]
    proven: bool
    checks: int

    def to_json(self) -> dict[str, object]:
        """The conflict as a JSON object."""
        return {"goals": list(self.goals), "constraints": list(self.constraints), "minimal": self.proven,
                "checks": self.checks}

    def lines(self) -> list[str]:
        """The conflict as text lines."""
        what = "minimal conflicting subset" if self.proven else "conflicting subset"
        out = [f"{what} of the goals and hard constraints (no plan satisfies them together):"]
        out += [f"  goal {g}" for g in self.goals]
        out += [f"  constraint {c}" for c in self.constraints]
        return out


@dataclass(frozen=True)
class _Item:
    kind: str  # 'goal' | 'constraint'
    formula: Formula


class _Checker:
    def __init__(self, domain: Domain, problem: Problem, planner: str, deadline: float, files: tuple[str, str]
                 ) -> None:
        self.domain, self.problem = domain, problem
        self.planner, self.deadline, self.files = planner, deadline, files
        self.checks = 0

    def unsolvable(self, items: list[_Item]) -> bool | None:
        """Whether the task with only these goals and constraints has no plan (None: unknown)."""
        from planner.reach import explore, ground_goals
        from planner.solve import plan

        self.checks += 1
        goal = conjoin([i.formula for i in items if i.kind == "goal"])
        cons = conjoin([i.formula for i in items if i.kind == "constraint"])
        d = dataclasses.replace(self.domain, constraints=None)
        p = dataclasses.replace(self.problem, goal=goal or And(()), constraints=cons, metric=None)
        compiled = compile_constraints(*strip_preferences(d, p))
        if compiled.impossible:
            return True
        if not compiled.general:
            relaxed = explore(compiled.domain, compiled.problem)
            if not all(relaxed.holds(g, {}) for g in ground_goals(relaxed)):
                return True
        left = self.deadline - time.perf_counter()
        if left < 0.5:
            return None
        result = plan(d, p, planner=self.planner, timeout=min(CHECK_TIMEOUT, left), optimise=False,
                      domain_file=self.files[0], problem_file=self.files[1])
        return {"solved": False, "unsolvable": True}.get(result.status)


def minimal_conflict(domain: Domain, problem: Problem, goals: list[Formula], *, planner: str, deadline: float,
                     known_unsolvable: bool = False, domain_file: str = "<domain>",
                     problem_file: str = "<problem>") -> Conflict | None:
    """A minimal subset of ``goals`` and the task's hard constraints with no plan; None if they have one.

    None also when that cannot be decided before ``deadline``.
    """
    from planner.why import text

    d, p = strip_preferences(domain, problem)
    items = [_Item("constraint", c) for c in hard_constraints(World(d, p))] + [_Item("goal", g) for g in goals]
    checker = _Checker(d, p, planner, deadline, (domain_file, problem_file))
    if not known_unsolvable and checker.unsolvable(items) is not True:
        return None
    core = list(items)
    proven = True
    for item in items:
        if time.perf_counter() > deadline:
            proven = False
            break
        trial = [x for x in core if x is not item]
        verdict = checker.unsolvable(trial)
        if verdict is True:
            core = trial
        elif verdict is None:
            proven = False
    return Conflict(tuple(text(i.formula) for i in core if i.kind == "goal"),
                    tuple(text(i.formula) for i in core if i.kind == "constraint"),
                    proven, checker.checks)

