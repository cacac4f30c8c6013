"""Closing the loop: execute, observe, and replan from what is observed until the goal is seen.

Before anything moves the robot looks at the cell (executor.observe) and writes what it sees as
facts (executor.replan). The given plan is kept while it still works from the observed state
(``pad validate``'s semantics on the new problem: every precondition, the remaining
constraints, the goal); otherwise the robot replans at once (a part that starts out of the arm's
reach, a part that is missing). After every step it looks again; when the rest of the plan no
longer works from what it sees (the step failed its postcondition or its retries, or something
changed: a part slipped, was pushed, a tool fell off, an effect was undone) it writes the new
problem, plans with the same front end (planner.solve.plan) and goes on. When no plan remains,
planner.explain names the unreachable goal and the report the objects the robot does not see.

A step whose motion proved unreachable takes its arm's reach of the part out of the next
problems (the geometry said it could, the motion said not). The run stops after ``max_replans``
replans, or when the same step fails ``max_failures`` times. At the end the executed sequence is
checked against the original problem (executor.audit), and the belief is compared with the
simulator's truth (the faults table's referee: never an input of a decision).
"""

from __future__ import annotations

import dataclasses
import resource
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from domains.errors import ExecutionError
from domains.files import write_atomic
from domains.skills import SkillScript
from executor.audit import Audit, audit
from executor.grounding import GroundedStep, arm_of, check_primitives, ground
from executor.observe import Observation, Observer
from executor.reach import gripper_of, model_for
from executor.replan import (
    GroundAtom,
    ObservedReach,
    dynamic,
    initial_atoms,
    objects_of,
    observed_atoms,
    problem_for,
    state_of,
    static_atoms,
)
from executor.report import Cause, ExecutionReport, Failure, StepReport
from executor.run import Executor
from executor.sim.faults import Event, Injector
from planner.model import Domain, Problem
from planner.plans import Plan, PlanStep
from planner.validate import describe_failure, validate
from planner.world import World
from planner.writer import write_problem


@dataclass(frozen=True)
class LoopConfig:
    """Planner and limits of the closed loop."""

    planner: str = "fast-downward"
    timeout: float = 30.0
    max_replans: int = 8
    max_failures: int = 3


def cpu_s() -> float:
    """CPU seconds of this process and its finished children (the planner runs in a child)."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


def atom_text(a: GroundAtom) -> str:
    """A ground atom as PDDL: ``(part-state bolt inserted)``."""
    return "(" + " ".join(a) + ")"


@dataclass(frozen=True)
class Replanning:
    """One replan: when and why, the observed facts that differed from those expected, the new
    problem (PDDL text, and its file when written), the new plan, and the time of each phase."""

    index: int
    after_step: int  # executed steps before it
    reason: str
    added: tuple[str, ...]  # observed, not expected
    removed: tuple[str, ...]  # expected, not observed
    problem: str
    plan: tuple[str, ...]
    status: str
    violated: tuple[str, ...]  # hard orderings the run has broken (reported, not silently dropped)
    time_s: dict[str, float]
    file: str | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict."""
        return dataclasses.asdict(self) | {"added": list(self.added), "removed": list(self.removed),
                                           "plan": list(self.plan), "violated": list(self.violated)}


@dataclass(frozen=True)
class Stop:
    """Why the loop stopped short of the goal: a cause, a detail, what is missing and unreachable."""

    cause: Cause
    detail: str
    step: int | None = None
    missing: tuple[str, ...] = ()
    unreachable: tuple[str, ...] = ()
    explanation: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict."""
        return {"cause": self.cause.value, "detail": self.detail, "step": self.step, "missing": list(self.missing),
                "unreachable_goals": list(self.unreachable), "explanation": list(self.explanation)}


@dataclass(frozen=True)
class LoopResult:
    """A closed-loop run: the execution report, the replans, what was executed and its audit, the
    final belief against the truth (``lost``: believed facts the truth contradicts), the faults fired."""

    report: ExecutionReport
    replans: tuple[Replanning, ...]
    executed: tuple[str, ...]
    audit: Audit
    belief: Observation
    truth: Observation
    lost: tuple[str, ...]
    goal_believed: bool
    goal_true: bool
    stop: Stop | None
    events: tuple[Event, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """``pad.execution-report/1`` with a ``replanning`` object."""
        return self.report.to_json()

    def replanning_json(self) -> dict[str, Any]:
        """What the loop adds to the execution report."""
        return {
            "replans": [r.to_json() for r in self.replans],
            "executed": list(self.executed),
            "audit": self.audit.to_json(),
            "stop": None if self.stop is None else self.stop.to_json(),
            "goal_observed": self.goal_believed,
            "goal_true": self.goal_true,
            "lost": list(self.lost),
            "faults": [e.to_json() for e in self.events],
            "observed": self.belief.to_json(),
        }


class ClosedLoop:
    """Runs a plan in an executor's cell with observation and replanning (see the module doc)."""

    def __init__(
        self,
        executor: Executor,
        domain: Domain,
        problem: Problem,
        script: SkillScript,
        *,
        config: LoopConfig | None = None,
        faults: Injector | None = None,
        problems_dir: Path | None = None,
        on_replan: Callable[[Replanning], None] | None = None,
    ) -> None:
        self.ex, self.cell = executor, executor.cell
        self.domain, self.problem, self.script = domain, problem, script
        self.cfg = config or LoopConfig()
        self.faults = faults
        self.problems_dir = problems_dir
        self.on_replan = on_replan
        robot = executor.world.robot
        arms = [arm_of(g) for g in objects_of(problem, "gripper") if g.endswith("-gripper")]
        self.arms = [a for a in arms if robot is None or a in robot.arms]
        cat = executor.catalogue
        expected = [*script.objects, *objects_of(problem, "tool"), *objects_of(problem, "part")]
        self.observer = Observer(cat, script, [o for o in expected if o in cat], tolerances=executor.tol)
        self.reach = (ObservedReach(model_for(robot), cat, script, executor.primitives, self.arms)
                      if robot is not None else None)
        self.static = static_atoms(problem)
        self.world = World(domain, problem)
        self.replans: list[Replanning] = []
        self.stop: Stop | None = None
        self._states: dict[str, tuple[str, ...]] = {}
        self._look_s = self._look_cpu = 0.0
        self._obs: Observation | None = None

    # ---- looking ----------------------------------------------------------------------------
    def look(
        self, held: Mapping[str, str] | None = None, reached: frozenset[GroundAtom] = frozenset()
    ) -> frozenset[GroundAtom]:
        """Observe the cell; the believed state (static facts and the observed ones). ``held``:
        the tools the robot believes it holds (arm -> tool; default: as last observed);
        ``reached``: ``part-state`` facts its own postcondition check has just seen hold (they
        join the believed states, so one look's noise does not undo the check's verdict)."""
        t0, c0 = time.perf_counter(), cpu_s()
        if held is None and self._obs is not None:
            held = self._obs.mounted
        for a in reached:
            if a[0] == "part-state" and a[2] not in self._states.get(a[1], ()):
                self._states[a[1]] = (*self._states.get(a[1], ()), a[2])
        obs = self.observer.observe(self.cell, believed=self._states, held=held,
                                    last=self._obs.poses if self._obs is not None else None)
        self._states = dict(obs.states)
        self._obs = obs
        reach = self.reach.reach(obs) if self.reach is not None else {g: tuple(obs.poses) for g in
                                                                        map(gripper_of, self.arms)}
        self._look_s, self._look_cpu = time.perf_counter() - t0, cpu_s() - c0
        return self.static | observed_atoms(obs, self.problem, reach)

    def works(self, steps: Sequence[tuple[PlanStep, GroundedStep]], history: list[frozenset[GroundAtom]]) -> str:
        """'' when the steps still reach the goal from the believed state, else why not."""
        problem, _ = problem_for(self.domain, self.problem, history)
        v = validate(self.domain, problem, Plan(tuple(p for p, _ in steps)))
        if v.valid:
            return ""
        assert v.failure is not None
        return describe_failure(v.failure, len(steps))

    # ---- the loop ---------------------------------------------------------------------------
    def run(self, plan: Plan, steps: Sequence[GroundedStep]) -> LoopResult:
        """Execute ``plan`` (grounded as ``steps``) with replanning; never raises for a physical failure."""
        wall0, sim0 = time.perf_counter(), self.ex.world.data.time
        self.ex.coordinate = len(self.arms) > 1
        if self.faults is not None:
            self.faults.start(self.cell)
        belief = self.look()
        history = [belief]
        todo = list(zip(plan.steps, steps, strict=True))
        executed: list[PlanStep] = []
        reports: list[StepReport] = []
        failures: dict[str, int] = {}
        why = self.works(todo, history)
        if why:
            todo = self._replan(f"the cell as observed differs from the problem's :init: {why}", history,
                                initial_atoms(self.problem), 0) or []
        while self.stop is None:
            if not todo:
                if self.world.holds(self.problem.goal, state_of(belief), {}) if self.problem.goal else True:
                    break
                todo = self._replan("the plan is done but the goal is not observed", history, belief,
                                    len(reports)) or []
                continue
            step, st = todo.pop(0)
            k = len(reports) + 1
            expected = self._expected(step, belief)
            rep = self._execute(st, k)
            # the tools in the hands as the robot's own steps left them (a mount that succeeded
            # holds its tool even when the tool's markers face away from the camera)
            held = _held(expected) if rep.success else None
            belief = self.look(held, expected if rep.success else frozenset())
            if rep.cause == Cause.UNREACHABLE and st.part is not None and self.reach is not None:
                self.reach.refused.add((gripper_of(st.arm), st.part))
                belief = self.look(held)
            history.append(belief)
            executed.append(step)
            reports.append(rep)
            seen = dynamic(belief) - _reach_facts(belief) == dynamic(expected) - _reach_facts(expected)
            if not seen:
                failures[st.text] = failures.get(st.text, 0) + 1
                if failures[st.text] >= self.cfg.max_failures:
                    self.stop = Stop(rep.cause or Cause.TIMEOUT, f"step {st.text} failed {failures[st.text]} times: "
                                     f"{rep.detail or 'its effect was not observed'}", k)
                    break
            why = self.works(todo, history)
            if why:
                cause = f"step {k} {st.text} failed ({rep.cause}: {rep.detail}); " if rep.cause else ""
                todo = self._replan(f"{cause}the rest of the plan does not work from what is observed: {why}",
                                    history, expected, k) or []
        return self._result(wall0, sim0, reports, executed, history)

    def _expected(self, step: PlanStep, belief: frozenset[GroundAtom]) -> frozenset[GroundAtom]:
        """The believed state after ``step`` as the domain predicts it (the belief itself if it cannot apply)."""
        action = self.world.actions.get(step.name)
        if action is None:
            return belief
        b = self.world.bind_action(action, step.args)
        s = state_of(belief)
        if action.precondition is not None and not self.world.holds(action.precondition, s, b):
            return belief
        return self.world.apply(action, b, s).atoms

    def _execute(self, st: GroundedStep, k: int) -> StepReport:
        st = dataclasses.replace(st, index=k)
        if self.faults is None:
            return self.ex.run_step(st)
        with self.faults.step(self.cell, st, k):
            return self.ex.run_step(st)

    # ---- replanning -------------------------------------------------------------------------
    def _replan(
        self, reason: str, history: list[frozenset[GroundAtom]], expected: frozenset[GroundAtom], k: int
    ) -> list[tuple[PlanStep, GroundedStep]] | None:
        """A new plan from the believed state ``history[-1]``; None (and ``self.stop``) when none."""
        from planner.solve import plan as solve

        n = len(self.replans) + 1
        if n > self.cfg.max_replans:
            self.stop = Stop(Cause.TIMEOUT, f"{self.cfg.max_replans} replans did not reach the goal", k)
            return None
        t0, c0 = time.perf_counter(), cpu_s()
        problem, verdicts = problem_for(self.domain, self.problem, history, name=f"{self.problem.name}-replan-{n}")
        text = write_problem(problem)
        t1 = time.perf_counter()
        result = solve(self.domain, problem, planner=self.cfg.planner, timeout=self.cfg.timeout)
        t2, c2 = time.perf_counter(), cpu_s()
        now = dynamic(history[-1])
        file = None
        if self.problems_dir is not None:
            path = self.problems_dir / f"replan-{n}.pddl"
            write_atomic(path, text)
            file = str(path)
        steps: list[tuple[PlanStep, GroundedStep]] = []
        if result.plan is not None:
            try:
                grounded = ground(result.plan, self.script)
                check_primitives(grounded, self.ex.primitives)
                steps = list(zip(result.plan.steps, grounded, strict=True))
            except ExecutionError as err:
                self.stop = Stop(Cause.NO_PLAN, f"the new plan has a step the robot cannot make: {err}", k)
        else:
            self.stop = self._no_plan(problem, result.status.value, k)
        entry = Replanning(
            n, k, reason,
            tuple(sorted(map(atom_text, now - dynamic(expected)))),
            tuple(sorted(map(atom_text, dynamic(expected) - now))),
            text, tuple(str(s) for s, _ in steps), result.status.value,
            tuple(v.text for v in verdicts if v.verdict == "violated"),
            {"observe": round(self._look_s, 4), "problem": round(t1 - t0, 4), "plan": round(t2 - t1, 4),
             "total": round(self._look_s + t2 - t0, 4), "cpu": round(self._look_cpu + c2 - c0, 4)},
            file,
        )
        self.replans.append(entry)
        if self.on_replan is not None:
            self.on_replan(entry)
        return steps if self.stop is None else None

    def _no_plan(self, problem: Problem, status: str, k: int) -> Stop:
        """The stop when the planner finds no plan: the missing objects and planner.explain's reasons."""
        from planner.explain import explain

        missing = tuple(o for o in (self._obs.unseen if self._obs else ()) if o in {x.name for x in problem.objects})
        if status == "timeout":
            return Stop(Cause.TIMEOUT, f"the planner found no plan within {self.cfg.timeout:g} s", k, missing)
        why = explain(self.domain, problem, planner=self.cfg.planner, timeout=self.cfg.timeout)
        unreachable = tuple(r.text for r in why.unreachable)
        seen = f"{', '.join(missing)} not seen in the cell; " if missing else ""
        goals = f"unreachable: {', '.join(unreachable)}" if unreachable else (why.lines() or [status])[0]
        return Stop(Cause.NO_PLAN, f"no plan reaches the goal from what is observed: {seen}{goals}", k,
                    missing, unreachable, tuple(why.lines()))

    # ---- the end ----------------------------------------------------------------------------
    def _result(
        self, wall0: float, sim0: float, reports: list[StepReport], executed: list[PlanStep],
        history: list[frozenset[GroundAtom]],
    ) -> LoopResult:
        belief = history[-1]
        truth = self.observer.truth(self.cell)
        true_atoms = self.static | observed_atoms(truth, self.problem, {})
        goal = self.problem.goal
        goal_believed = goal is None or self.world.holds(goal, state_of(belief), {})
        goal_true = goal is None or self.world.holds(goal, state_of(true_atoms), {})
        lost = tuple(sorted(atom_text(a) for a in dynamic(belief) - _reach_facts(belief) - true_atoms))
        failure = None
        if self.stop is not None:
            s = self.stop
            action = executed[s.step - 1].name if s.step and s.step <= len(executed) else None
            failure = Failure(s.step, action, s.cause, s.detail)
        elif not goal_true:
            failure = Failure(None, None, Cause.PERCEPTION, "the goal is observed, the true state not: " + ", ".join(lost))
        wall = time.perf_counter() - wall0
        sim = float(self.ex.world.data.time - sim0)
        coord = self.cell.coordinator
        loop = LoopResult(
            ExecutionReport(False, (), None, 0.0, 0.0, 0.0), tuple(self.replans), tuple(map(str, executed)),
            audit(self.domain, self.problem, executed, history), self._obs or truth, truth, lost,
            goal_believed, goal_true, self.stop, tuple(self.faults.events) if self.faults else (),
        )
        extra: dict[str, Any] = {"tolerances": self.ex.tol.to_json()}
        if coord is not None:
            extra["arms"] = coord.counts()
        extra["replanning"] = loop.replanning_json()
        report = ExecutionReport(
            success=self.stop is None and goal_believed and goal_true,
            steps=tuple(reports), failure=failure, sim_time_s=sim, wall_time_s=wall,
            real_time_factor=sim / wall if wall > 0 else 0.0, extra=extra,
        )
        return dataclasses.replace(loop, report=report)


def _held(atoms: frozenset[GroundAtom]) -> dict[str, str]:
    """arm -> tool of the ``tool-mounted`` facts among ``atoms``."""
    return {arm_of(a[2]): a[1] for a in atoms if a[0] == "tool-mounted"}


def _reach_facts(atoms: frozenset[GroundAtom]) -> frozenset[GroundAtom]:
    return frozenset(a for a in atoms if a[0] == "gripper-can-reach")
