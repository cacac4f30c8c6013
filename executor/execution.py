"""Plan execution as a library: check a plan, make it ready to run (grounded steps, the objects of
the scene, primitives), run it on the simulated Baxter for one or more trials, and write
``pad.execution-report/1`` (executor.report). ``pad execute`` and ``pad demo`` both call this.

A trial builds the workcell with the scene's objects in seeded random poses (executor.sim.scene),
checks that every part and goal is within reach before anything moves, and runs the steps.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from domains.catalogue import Catalogue
from domains.errors import InputError
from domains.skills import SkillScript
from executor.grounding import GroundedStep, check_primitives, ground
from executor.report import ExecutionReport
from executor.run import Executor
from executor.sim.scene import random_setup
from learning.primitives import Primitive
from planner.model import Domain, Problem
from planner.plans import Plan
from planner.validate import validate
from robots import Robot

#: Format of ``pad execute``'s document: the trials' execution reports and what was run.
EXECUTION_FORMAT = "pad.execution/1"


@dataclass(frozen=True)
class PlanTask:
    """A plan made ready to run: grounded steps, the scene's objects, catalogue and primitives."""

    steps: tuple[GroundedStep, ...]
    objects: tuple[str, ...]
    catalogue: Catalogue
    primitives: Mapping[str, Primitive]


def check_plan(
    domain: Domain, problem: Problem, plan: Plan, *, name: str = "plan", problem_name: str = "the problem"
) -> bool:
    """InputError unless every step is an applicable action of ``domain``; True when the plan
    stops short of the goal (every step applicable: a part of a plan, which may still run)."""
    if not plan.steps:  # nothing would move, and "succeeded" would mislead
        raise InputError(f"{name}: the plan has no steps")
    for i, step in enumerate(plan.steps, start=1):
        if domain.action(step.name) is None:
            known = ", ".join(a.name for a in domain.actions)
            raise InputError(
                f"{name}: step {i} {step} is not an action of domain '{domain.name}'; known: {known}"
            )
    verdict = validate(domain, problem, plan)
    if verdict.failure is not None and verdict.failure.step > len(plan.steps):
        return True
    if not verdict.valid:
        why = f": step {verdict.failure.step}: {verdict.failure.reason}" if verdict.failure else ""
        raise InputError(f"{name}: the plan is not valid for {problem_name}{why}")
    return False


def prepare(
    plan: Plan,
    script: SkillScript,
    catalogue: Catalogue,
    primitives: Mapping[str, Primitive] | Callable[[], Mapping[str, Primitive]],
) -> PlanTask:
    """Ground the plan on the skill scripts, then get the primitives (a callable is called only
    once the plan grounds: training takes a while) and select the scene's objects: the scripts'
    and the plan's tools that the catalogue knows. InputError/ExecutionError on what does not fit."""
    steps = ground(plan, script)
    prims = primitives() if callable(primitives) else primitives
    check_primitives(steps, prims)
    objects = [o for o in dict.fromkeys([*script.objects, *(s.tool for s in steps if s.tool)])]
    objects = [o for o in objects if o in catalogue]
    if "baseboard" not in objects:
        raise InputError(
            "the scripts name no baseboard: the executor needs the board the parts go on"
        )
    return PlanTask(tuple(steps), tuple(objects), catalogue, prims)


def new_executor(
    task: PlanTask, robot: Robot, scene_rng: np.random.Generator, seed: int | None = None
) -> Executor:
    """A workcell with the task's objects placed by ``scene_rng``; the tracker's and IK's seed is
    ``seed``, or drawn from ``scene_rng`` after the scene when None."""
    setup = random_setup(task.catalogue, task.objects, scene_rng)
    if seed is None:
        seed = int(scene_rng.integers(2**31))
    return Executor(task.catalogue, setup, task.primitives, robot=robot, seed=seed)


def run_trial(
    task: PlanTask,
    robot: Robot,
    scene_rng: np.random.Generator,
    seed: int | None = None,
    *,
    watch: Callable[[Executor], None] | None = None,
) -> tuple[Executor, ExecutionReport]:
    """One execution of the task. ExecutionError (bad input) when a target is out of reach,
    before anything moves; ``watch`` sees the executor just before it starts (renderers)."""
    ex = new_executor(task, robot, scene_rng, seed)
    ex.check_reachable(task.steps)
    if watch is not None:
        watch(ex)
    return ex, ex.execute(task.steps)


def execute_plan(
    task: PlanTask,
    robot: Robot,
    *,
    trials: int = 1,
    seed: int = 0,
    watch: Callable[[int, Executor], None] | None = None,
    done: Callable[[int, Executor, ExecutionReport], None] | None = None,
) -> list[ExecutionReport]:
    """``trials`` executions, trial k with its scene and noise from ``default_rng([seed, k])``;
    ``watch(k, ex)`` before and ``done(k, ex, report)`` after each one."""
    if trials < 1:
        raise InputError(f"trials must be at least 1, got {trials}")
    reports = []
    for k in range(trials):
        look = None if watch is None else partial(watch, k)
        ex, report = run_trial(task, robot, np.random.default_rng([seed, k]), watch=look)
        if done is not None:
            done(k, ex, report)
        reports.append(report)
    return reports


def execution_document(
    reports: Sequence[ExecutionReport], *, seed: int, **about: Any
) -> dict[str, Any]:
    """The ``pad.execution/1`` object: what was run (``about``), success over the trials, the
    first trial's steps and failure, the tolerances, and every trial's ``pad.execution-report/1``."""
    docs = [r.to_json() for r in reports]
    ok = [r.success for r in reports]
    return {
        "format": EXECUTION_FORMAT,
        **about,
        "seed": seed,
        "success": all(ok),
        "success_rate": sum(ok) / len(ok),
        "steps": docs[0]["steps"],
        "failure": docs[0]["failure"],
        "real_time_factor": docs[0].get("real_time_factor", 0.0),
        "tolerances": docs[0].get("tolerances"),
        "trials": docs,
    }
