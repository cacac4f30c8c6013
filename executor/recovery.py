"""Executions with replanning and injected faults: what ``pad execute --replan/--fault`` and the
faults table run. A trial's scene is drawn as executor.execution draws it (trial k of seed s is
the same scene with and without replanning); the fault's own randomness is seeded apart.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path

import numpy as np

from domains.catalogue import Catalogue
from domains.se3 import FloatArray
from domains.skills import SkillScript
from executor.closed_loop import ClosedLoop, LoopConfig, Replanning
from executor.execution import PlanTask
from executor.reach import model_for, object_needs
from executor.replan import objects_of
from executor.report import ExecutionReport
from executor.run import Executor
from executor.sim.faults import FaultSpec, Injector, Reaches
from executor.sim.scene import random_setup
from learning.primitives import Primitive
from planner.model import Domain, Problem
from planner.plans import Plan
from robots import Robot


def scene_reaches(
    robot: Robot, catalogue: Catalogue, primitives: Mapping[str, Primitive], script: SkillScript, part: str
) -> Reaches:
    """Whether an arm reaches ``part`` in a scene: every need of the script's steps on it (executor.reach)."""
    model = model_for(robot)

    def reaches(placements: Mapping[str, FloatArray], arm: str) -> bool:
        needs = object_needs(script, placements, catalogue, primitives).get(part, [])
        return all(model.meets(arm, n) is None for n in needs)

    return reaches


def loop_trial(
    task: PlanTask,
    domain: Domain,
    problem: Problem,
    script: SkillScript,
    plan: Plan,
    robot: Robot,
    scene_rng: np.random.Generator,
    *,
    fault: FaultSpec | None = None,
    fault_seed: int = 0,
    replan: bool = True,
    config: LoopConfig | None = None,
    problems_dir: Path | None = None,
    on_replan: Callable[[Replanning], None] | None = None,
    watch: Callable[[Executor], None] | None = None,
) -> tuple[Executor, ExecutionReport]:
    """One execution of ``plan`` in a scene drawn from ``scene_rng`` (as execution.run_trial draws
    it), with ``fault`` injected, closed loop when ``replan``. Without replanning the pre-check
    refuses a step out of reach (ExecutionError) before anything moves, as ``pad execute`` does."""
    tools = [t for t in objects_of(problem, "tool") if t in task.catalogue and t not in task.objects]
    setup = random_setup(task.catalogue, [*task.objects, *tools], scene_rng)
    seed = int(scene_rng.integers(2**31))
    ex = Executor(task.catalogue, setup, task.primitives, robot=robot, seed=seed)
    injector = None
    if fault is not None:
        injector = Injector(fault, task.steps, script, fault_seed,
                            scene_reaches(robot, task.catalogue, task.primitives, script, fault.subject), setup)
    if watch is not None:
        watch(ex)
    if not replan:
        if injector is not None:
            injector.start(ex.cell)
        ex.check_reachable(task.steps)
        report = ex.execute(task.steps, around=None if injector is None else injector.around(ex.cell))
        if injector is not None:
            report = dataclasses.replace(report, extra={**report.extra, "faults": [e.to_json() for e in injector.events]})
        return ex, report
    loop = ClosedLoop(ex, domain, problem, script, config=config, faults=injector, problems_dir=problems_dir,
                      on_replan=on_replan)
    return ex, loop.run(plan, task.steps).report


def execute_replanning(
    task: PlanTask,
    domain: Domain,
    problem: Problem,
    script: SkillScript,
    plan: Plan,
    robot: Robot,
    *,
    trials: int = 1,
    seed: int = 0,
    fault: FaultSpec | None = None,
    replan: bool = True,
    config: LoopConfig | None = None,
    problems_dir: Path | None = None,
    on_replan: Callable[[int, Replanning], None] | None = None,
    watch: Callable[[int, Executor], None] | None = None,
    done: Callable[[int, Executor, ExecutionReport], None] | None = None,
) -> list[ExecutionReport]:
    """``trials`` closed-loop executions; trial k's scene and noise from ``default_rng([seed, k])``
    (the scenes of execution.execute_plan), its fault from ``[seed, k]`` too. Replan problems go
    to ``problems_dir`` (``trial-<k>/`` beneath it when there are several trials)."""
    reports = []
    for k in range(trials):
        folder = problems_dir if problems_dir is None or trials == 1 else problems_dir / f"trial-{k + 1}"
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
        ex, report = loop_trial(
            task, domain, problem, script, plan, robot, np.random.default_rng([seed, k]), fault=fault,
            fault_seed=int(np.random.SeedSequence([seed, k]).generate_state(1)[0]), replan=replan, config=config,
            problems_dir=folder, on_replan=None if on_replan is None else partial(on_replan, k),
            watch=None if watch is None else partial(watch, k),
        )
        if done is not None:
            done(k, ex, report)
        reports.append(report)
    return reports
