"""Greedy preference optimisation: make violated preferences hard, heaviest first, keep gains."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from domains.errors import PadError
from planner.model import (
    And,
    BinOp,
    Domain,
    Formula,
    IsViolated,
    Num,
    NumExpr,
    Or,
    Preference,
    Problem,
    Quantified,
    Trajectory,
)
from planner.status import Status
from planner.validate import instances
from planner.world import World, substitute

if TYPE_CHECKING:
    from planner.solve import PlanResult

Solver = Callable[[Domain, Problem, float], "PlanResult"]


def metric_weights(expr: NumExpr | None) -> dict[str, float]:
    """Coefficient of each ``is-violated`` term in a linear metric (1 where not linear)."""
    out: dict[str, float] = {}

    def walk(e: NumExpr, factor: float) -> None:
        if isinstance(e, IsViolated):
            out[e.name] = out.get(e.name, 0.0) + factor
        elif isinstance(e, BinOp) and e.op == "+":
            for a in e.args:
                walk(a, factor)
        elif isinstance(e, BinOp) and e.op == "*" and len(e.args) == 2:
            nums = [a for a in e.args if isinstance(a, Num)]
            rest = [a for a in e.args if not isinstance(a, Num)]
            if len(nums) == 1 and len(rest) == 1:
                walk(rest[0], factor * nums[0].value)
            else:
                for a in e.args:
                    walk(a, factor)
        elif isinstance(e, BinOp):
            for a in e.args:
                walk(a, factor)

    if expr is not None:
        walk(expr, 1.0)
    return out


def _harden_pre(f: Formula | None, name: str) -> Formula | None:
    """The precondition with preference ``name`` made a plain (hard) condition."""
    if isinstance(f, Preference):
        return f.body if f.name == name else f
    if isinstance(f, (And, Or)):
        return type(f)(tuple(_harden_pre(g, name) for g in f.args), f.pos)  # type: ignore[misc]
    if isinstance(f, Quantified):
        body = _harden_pre(f.body, name)
        assert body is not None
        return dataclasses.replace(f, body=body)
    return f


def harden(domain: Domain, problem: Problem, name: str) -> tuple[Domain, Problem]:
    """The task with every instance of preference ``name`` turned into a hard requirement."""
    world = World(domain, problem)
    goals = [substitute(body, b) for n, body, b in instances(problem.goal, {}, world) if n == name]
    constraints: list[Formula] = []
    for source in (domain.constraints, problem.constraints):
        for n, body, b in instances(source, {}, world):
            if n == name:
                constraints.append(
                    Trajectory(body.op, body.times, tuple(substitute(g, b) for g in body.args))
                    if isinstance(body, Trajectory) else Trajectory("at-end", (), (substitute(body, b),))
                )
    actions = tuple(dataclasses.replace(a, precondition=_harden_pre(a.precondition, name)) for a in domain.actions)
    goal = And(tuple(g for g in (problem.goal, *goals) if g is not None))
    cons = And(tuple(c for c in (problem.constraints, *constraints) if c is not None)) if constraints else problem.constraints
    return dataclasses.replace(domain, actions=actions), dataclasses.replace(problem, goal=goal, constraints=cons)


def improve(domain: Domain, problem: Problem, base: PlanResult, solve: Solver, deadline: float) -> PlanResult:
    """Greedy improvement of ``base`` (a solved PlanResult) before ``deadline`` (perf_counter s).

    Each round makes the heaviest preference the best plan so far violates (and that was not
    tried yet) hard, and keeps the new plan when its metric is better; a preference that the
    new plan violates afresh gets its turn in a later round.
    """
    best = base
    direction = problem.metric.direction if problem.metric else "minimize"
    weights = metric_weights(problem.metric.expr if problem.metric else None)
    task_d, task_p = domain, problem
    tried: set[str] = set()
    while best.validation is not None:
        # a tenth of what is left (and a third of a second) for compiling and validating around the engine
        left = (deadline - time.perf_counter()) * 0.9 - 0.3
        todo = sorted((n for n in best.validation.violated if n not in tried),
                      key=lambda n: (-abs(weights.get(n, 1.0)), n))
        if not todo or left < 1.0:
            break
        name = todo[0]
        tried.add(name)
        try_d, try_p = harden(task_d, task_p, name)
        try:
            result = solve(try_d, try_p, left)
        except PadError:  # this preference cannot be compiled or planned for: keep it soft
            continue
        if result.status != Status.SOLVED or result.validation is None:
            continue
        new, old = result.validation.metric, best.validation.metric
        if new is not None and old is not None and (new < old if direction == "minimize" else new > old):
            best, task_d, task_p = result, try_d, try_p
    return best
