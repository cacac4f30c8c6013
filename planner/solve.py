"""Planning front end: check, drop preferences, compile constraints, run an engine, map back, validate."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

from domains.errors import EngineError, UnsupportedFeature
from planner.check import check
from planner.compile import (
    Compiled,
    compile_constraints,
    engine_requirements,
    features,
    strip_preferences,
    uses_total_cost,
)
from planner.costs import compile_cost_fluents, constant_costs, integer_costs
from planner.engines import Engine, get_engine
from planner.fast_downward import Run, TranslatorRejected
from planner.model import And, Domain, Problem, Typed
from planner.plans import Plan, PlanStep
from planner.reader import raise_errors
from planner.status import RawResult, Search, Status
from planner.strips import compile_disjunctions, compile_negative_preconditions, original_action
from planner.validate import Validation, validate
from planner.world import World


@dataclass(frozen=True)
class PlanResult:
    """Outcome of ``plan``: its status, the plan and its validation, how the task was compiled."""

    status: Status
    planner: str
    plan: Plan | None
    time_s: float
    validation: Validation | None = None
    compilation: str = "direct"

    @property
    def cost(self) -> float | None:
        """The plan's cost (metric value when the problem has one)."""
        if self.plan is None:
            return None
        return self.validation.metric if self.validation and self.validation.metric is not None else self.plan.cost

    def to_json(self) -> dict[str, Any]:
        """The ``pad plan --json`` object: status, planner, plan, cost, time, violated preferences."""
        return {
            "status": self.status.value,
            "planner": self.planner,
            "plan": [str(s) for s in self.plan.steps] if self.plan else [],
            "cost": self.cost,
            "time_s": round(self.time_s, 4),
            "violated": list(self.validation.violated) if self.validation else [],
            "length": len(self.plan.steps) if self.plan else 0,
            "compilation": self.compilation,
        }


def plan(domain: Domain, problem: Problem, *, planner: str = "fast-downward", timeout: float = 60.0,
         optimise: bool = True, domain_file: str = "<domain>", problem_file: str = "<problem>",
         mode: Search = Search.FIRST, speculation: Run | None = None, checked: bool = False) -> PlanResult:
    """Solve ``problem`` within ``timeout`` s: hard constraints enforced, violated preferences reported.

    ``mode`` asks the engine for the first plan (default), an optimal one, or improving plans
    until the time-out. With ``optimise`` the violated preferences are then made hard one by
    one, heaviest metric weight first, keeping each one whose plan improves the metric
    (greedy, within the time-out). ``speculation`` is Fast Downward already started on the
    files as written (``FastDownward.speculate``): used when the task needs no compilation,
    cancelled otherwise. ``checked``: the caller has just checked this very task
    (``planner.load.load_task``), so it is not checked again.
    """
    t0 = time.perf_counter()
    try:
        if not checked:
            raise_errors(check(domain, problem, domain_file=domain_file, problem_file=problem_file))
        engine = get_engine(planner)
        if not engine.installed():
            from domains.errors import BackendMissing

            raise BackendMissing(f"planner '{planner}' is not installed; install it with: {engine.install_hint}")
        result = _solve(domain, problem, domain, problem, engine, planner, timeout, t0, mode, speculation)
    finally:
        if speculation is not None:
            speculation.cancel()
    if optimise and result.status is Status.SOLVED and result.validation and result.validation.violated:
        from planner.preferences import improve

        def again(d: Domain, p: Problem, left: float) -> PlanResult:
            return _solve(domain, problem, d, p, engine, planner, left, time.perf_counter(), mode)

        result = improve(domain, problem, result, again, t0 + timeout)
    return dataclasses.replace(result, time_s=time.perf_counter() - t0)


def _declares_constraints(domain: Domain, problem: Problem) -> bool:
    return ":constraints" in domain.requirements or ":constraints" in problem.requirements


def _run_engine(d: Domain, p: Problem, engine: Engine, planner: str, timeout: float, mode: Search,
                constrained: bool) -> RawResult:
    """The compiled classical task through the engine: the last compilations it needs, its text, its plan."""
    # imported here: a task Fast Downward takes as written (the speculative run) needs none of them
    from planner.joins import compile_static_joins
    from planner.pddl_bridge import write_strips
    from planner.writer import write_domain, write_problem

    if ":disjunctive-preconditions" not in engine.features:
        d = compile_disjunctions(d)
    if ":negative-preconditions" not in engine.features:
        d, p = compile_negative_preconditions(d, p)
    used = features(d, p) - set(engine.features)
    if used:
        raise UnsupportedFeature(
            f"planner '{planner}' does not support {', '.join(sorted(used))}; use --planner fast-downward"
        )
    if constrained:  # PAD's tasks: their static relations joined before FD's grounder sees them
        d, p = compile_static_joins(d, p)
    d, p = engine_requirements(d, p)
    back: dict[str, str] = {}
    acts: dict[str, str] = {}
    if planner.startswith("up:"):
        d, p = constant_costs(d, p)
        d, p, back = avoid_name_clashes(d, p)
        d, acts = rename_clashing_actions(d)
    if ":disjunctive-preconditions" in engine.features:
        texts = write_domain(d), write_problem(p)
    else:  # STRIPS engines get the task as the `pddl` package models and writes it
        texts = write_strips(d, p)
    raw = engine.solve(*texts, timeout, costs=uses_total_cost(p.metric), mode=mode, constrained=constrained)
    return dataclasses.replace(raw, steps=tuple((acts.get(n, n), tuple(back.get(a, a) for a in args))
                                                for n, args in raw.steps))


def _as_written(domain: Domain, problem: Problem, compiled: Compiled, d: Domain, p: Problem) -> bool:
    """Whether the task goes to the engine as the user wrote it (no PDDL 3.0, no cost rewriting)."""
    used = features(domain, problem)
    return (not used & {":preferences", ":constraints"} and not compiled.general and not compiled.monitored
            and d is compiled.domain and p is compiled.problem
            and (problem.metric is None or uses_total_cost(problem.metric)))


def _empty_plan_suffices(domain: Domain, problem: Problem) -> bool:
    """Whether the empty plan solves the hard task (a goal true initially, constraints kept).

    Nothing is searched then: an engine may refuse a task with nothing to achieve or spend its
    time grounding one, and the empty plan is also the cheapest (action costs are never
    negative). With derived predicates the initial fixpoint can take a second on large tasks,
    so only an empty goal is tried there; Fast Downward finds a goal true initially itself.
    """
    goal = problem.goal
    if domain.derived and not (goal is None or (isinstance(goal, And) and not goal.args)):
        return False
    return validate(domain, problem, Plan(())).valid


def _solve(domain: Domain, problem: Problem, task_d: Domain, task_p: Problem, engine: Engine, planner: str,
           timeout: float, t0: float, mode: Search, speculation: Run | None = None) -> PlanResult:
    """Plan for the hard part of (task_d, task_p); validate against the original (domain, problem)."""
    hard_d, hard_p = strip_preferences(task_d, task_p)
    if _empty_plan_suffices(hard_d, hard_p):
        validation = validate(domain, problem, Plan(()))
        if validation.valid:
            return PlanResult(Status.SOLVED, planner, Plan((), validation.cost), time.perf_counter() - t0,
                              validation, "none")
    constrained = _declares_constraints(hard_d, hard_p) or hard_d.constraints is not None \
        or hard_p.constraints is not None
    compiled = compile_constraints(hard_d, hard_p)
    world: World | None = None  # the validator's, when made early
    if compiled.impossible:
        return PlanResult(Status.UNSOLVABLE, planner, None, time.perf_counter() - t0, None, "monitor")
    if compiled.general:
        left = timeout - (time.perf_counter() - t0)
        raw, how = _solve_with_up_tcr(hard_d, hard_p, planner, left), "unified-planning TrajectoryConstraintsRemover"
        arity: dict[str, int] = {}
    else:
        d, p = compile_cost_fluents(compiled.domain, compiled.problem)
        if uses_total_cost(p.metric):
            d, p = integer_costs(d, p)
        early: RawResult | None = None
        if speculation is not None and not constrained and mode is Search.FIRST and task_d is domain \
                and task_p is problem and _as_written(domain, problem, compiled, d, p):
            # the validator's World (derived rules ground once) is made while Fast Downward searches
            world = World(domain, problem)
            world.initial_state()
            try:
                early = speculation.finish()  # Fast Downward on the files as written: its own plan
            except TranslatorRejected:  # sloppiness PAD reads and FD does not: hand it PAD's text
                early = None
        if speculation is not None:
            speculation.cancel()
        if not uses_total_cost(p.metric):  # classical engines optimise total-cost, nothing else
            p = dataclasses.replace(p, metric=None)
        arity, how = compiled.arity, ("monitor" if compiled.monitored else "direct")
        raw = early if early is not None else _run_engine(d, p, engine, planner, timeout - (time.perf_counter() - t0),
                                                          mode, constrained)
    elapsed = time.perf_counter() - t0
    if raw.status is not Status.SOLVED:
        return PlanResult(raw.status, planner, None, elapsed, None, how)
    named = [(original_action(n), args) for n, args in raw.steps]
    steps = tuple(PlanStep(n, args[: arity.get(n, len(args))], i) for i, (n, args) in enumerate(named, 1))
    result_plan = Plan(steps, float(len(steps)))
    validation = validate(domain, problem, result_plan, world=world)
    if not validation.valid:
        assert validation.failure is not None
        raise EngineError(f"{planner} returned a plan that does not validate: step {validation.failure.step}: "
                          f"{validation.failure.reason}")
    result_plan = Plan(steps, validation.cost)
    return PlanResult(Status.SOLVED, planner, result_plan, elapsed, validation, how)


# ---------------------------------------------------------------- names unified-planning refuses
def avoid_name_clashes(domain: Domain, problem: Problem) -> tuple[Domain, Problem, dict[str, str]]:
    """Rename objects named like an action, type, predicate or function (UP refuses those).

    Returns the renamed task and the map new name -> original name.
    """
    taken = {a.name for a in domain.actions} | {t.name for t in domain.types} | {p.name for p in domain.predicates}
    taken |= {f.name for f in domain.functions}
    names = {o.name for o in (*domain.constants, *problem.objects)}
    clash = sorted(names & taken)
    if not clash:
        return domain, problem, {}
    forward: dict[str, str] = {}
    for c in clash:
        new, k = f"{c}-obj", 1
        while new in names or new in taken or new in forward.values():
            k += 1
            new = f"{c}-obj{k}"
        forward[c] = new
    return _rename(domain, forward), _rename(problem, forward), {v: k for k, v in forward.items()}


def rename_clashing_actions(domain: Domain) -> tuple[Domain, dict[str, str]]:
    """Rename actions named like a predicate, type or function (unified-planning refuses a name
    used twice: IPC floortile's action and predicate 'up'); the map new name -> original."""
    taken = {t.name for t in domain.types} | {p.name for p in domain.predicates} | {f.name for f in domain.functions}
    taken |= {c.name for c in domain.constants}
    back: dict[str, str] = {}
    actions = []
    for a in domain.actions:
        if a.name in taken:
            new, k = f"{a.name}-act", 1
            while new in taken or new in back or any(x.name == new for x in domain.actions):
                k += 1
                new = f"{a.name}-act{k}"
            back[new] = a.name
            a = dataclasses.replace(a, name=new)
        actions.append(a)
    return (dataclasses.replace(domain, actions=tuple(actions)), back) if back else (domain, {})


def _rename(obj: Any, m: dict[str, str]) -> Any:
    """Rename object names everywhere in a model tree (terms, typed object/constant names)."""
    from planner import model as M

    if isinstance(obj, tuple):
        return tuple(_rename(x, m) for x in obj)
    if isinstance(obj, (M.Atom, M.FExp)):
        return dataclasses.replace(obj, args=tuple(m.get(a, a) for a in obj.args))
    if isinstance(obj, Typed):
        return dataclasses.replace(obj, name=m.get(obj.name, obj.name))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        changes = {f.name: _rename(getattr(obj, f.name), m) for f in dataclasses.fields(obj)
                   if f.name not in ("pos", "name", "types", "pred", "op", "kind", "direction", "domain")}
        if isinstance(obj, (M.Domain, M.Predicate, M.Action, M.Function)):
            changes.pop("params", None)  # parameter names are variables, never objects
        return dataclasses.replace(obj, **changes)
    return obj


# ---------------------------------------------------------------- the generic route
_UP_NAMES = {"fast-downward": "fast-downward", "pyperplan": "pyperplan"}


def _solve_with_up_tcr(domain: Domain, problem: Problem, planner: str, timeout: float) -> RawResult:
    """Constraints our monitors do not cover: unified-planning's TrajectoryConstraintsRemover + engine,
    both in a child process (the compilation has no time limit of its own)."""
    from planner.engines import run_up_child
    from planner.joins import compile_static_joins
    from planner.writer import write_domain, write_problem

    up_name = planner[3:] if planner.startswith("up:") else _UP_NAMES.get(planner, planner)
    d, p = compile_negative_preconditions(domain, problem)  # TCR takes positive conditions only
    # One static table per action: UP's grounder removes an object once per static precondition
    # that excludes it and fails (list.remove) when two exclude the same one (partial reach facts)
    d, p = compile_static_joins(d, p)
    d, p, back = avoid_name_clashes(d, p)
    d, acts = rename_clashing_actions(d)
    obj, raw = run_up_child(up_name, write_domain(d), write_problem(p), timeout, constraints=True)
    if obj.get("status") == "error":
        stage, message = obj.get("stage"), obj.get("message", "")
        if stage == "read":
            raise UnsupportedFeature(f"these constraints need unified-planning, which cannot read the task: {message}")
        if stage == "compile":
            raise UnsupportedFeature(f"cannot compile these trajectory constraints with unified-planning: {message}; "
                                     "PAD compiles 'sometime-before' between atoms and 'at end' itself")
        raise EngineError(f"{planner} failed on the compiled task: {message}")
    return dataclasses.replace(raw, steps=tuple((acts.get(n, n), tuple(back.get(a, a) for a in args))
                                                for n, args in raw.steps))
