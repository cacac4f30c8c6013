"""Plan validation with PDDL 3.0 semantics: preconditions, goal, trajectory constraints, preferences.

Trajectory constraints are evaluated over the state sequence S0..Sn of a sequential plan, state
S_i at time i (Gerevini & Long 2005, as VAL times a plan without timestamps). A preference is
counted once per violated ground instance: a ``forall`` preference once per binding, a
precondition preference once per action occurrence whose state violates it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from domains.errors import InputError, PDDLError, PDDLSemanticError
from planner.model import (
    And,
    Atom,
    Domain,
    Formula,
    Not,
    Preference,
    Problem,
    Quantified,
    Trajectory,
)
from planner.plans import Plan
from planner.world import State, World


@dataclass(frozen=True)
class Failure:
    """Why a plan is invalid: 1-based plan ``step`` (len(plan)+1 for the goal or the whole run)."""

    step: int
    reason: str


@dataclass(frozen=True)
class Validation:
    """Outcome of validating a plan; ``metric`` is the metric value (plan cost when no metric)."""

    valid: bool
    metric: float | None
    violated: tuple[str, ...]
    violations: Mapping[str, int]
    failure: Failure | None
    cost: float
    length: int

    def to_json(self) -> dict[str, object]:
        """The ``pad validate --json`` object."""
        return {
            "valid": self.valid,
            "metric": self.metric,
            "violated": list(self.violated),
            "failure": None if self.failure is None else {"step": self.failure.step, "reason": self.failure.reason},
            "violations": dict(self.violations),
            "cost": self.cost,
            "length": self.length,
        }


Binding = Mapping[str, str]


def instances(f: Formula | None, b: Binding, world: World) -> Iterator[tuple[str | None, Formula, Binding]]:
    """(preference name or None for hard, formula, binding) of a goal or constraint formula."""
    if f is None:
        return
    if isinstance(f, And):
        for g in f.args:
            yield from instances(g, b, world)
    elif isinstance(f, Quantified) and f.kind == "forall" and _has_pref_or_traj(f.body):
        for x in world.bindings(f.vars, b):
            yield from instances(f.body, x, world)
    elif isinstance(f, Preference):
        yield f.name, f.body, b
    else:
        yield None, f, b


def _has_pref_or_traj(f: Formula) -> bool:
    if isinstance(f, (Preference, Trajectory)):
        return True
    if isinstance(f, And):
        return any(_has_pref_or_traj(g) for g in f.args)
    if isinstance(f, Quantified):
        return _has_pref_or_traj(f.body)
    return False


class Timeline:
    """Truth of state formulas along S0..Sn, cached per ground atom (constraints repeat atoms)."""

    def __init__(self, world: World, states: list[State]) -> None:
        self.world, self.states = world, states
        self._atoms: dict[tuple[str, ...], list[bool]] = {}
        self._changes: dict[tuple[str, ...], list[int]] | None = None

    def _truth(self, key: tuple[str, ...]) -> list[bool]:
        if self._changes is None:  # one pass over the run: at which states each atom flips
            self._changes = {}
            for i in range(1, len(self.states)):
                for a in self.states[i].atoms ^ self.states[i - 1].atoms:
                    self._changes.setdefault(a, []).append(i)
        value = key in self.states[0].atoms
        out: list[bool] = []
        last = 0
        for i in self._changes.get(key, ()):
            out.extend([value] * (i - last))
            value, last = not value, i
        out.extend([value] * (len(self.states) - last))
        return out

    def vector(self, f: Formula, b: Binding) -> list[bool]:
        """[S_i |= f] for i = 0..n."""
        if isinstance(f, Atom) and f.pred != "=":
            key = self.world.ground(f, b)
            if key not in self._atoms:
                self._atoms[key] = self._truth(key)
            return self._atoms[key]
        if isinstance(f, Not) and isinstance(f.arg, Atom) and f.arg.pred != "=":
            return [not x for x in self.vector(f.arg, b)]
        return [self.world.holds(f, s, b) for s in self.states]


def trajectory_holds(world: World, f: Formula, states: list[State], b: Binding,
                     cache: Timeline | None = None) -> tuple[bool, int]:
    """Truth of a constraint over S0..Sn and the index of the state where it first fails."""
    n = len(states) - 1
    cache = cache or Timeline(world, states)
    if not isinstance(f, Trajectory):  # a plain formula among the constraints must hold at the end
        return world.holds(f, states[-1], b), n
    h = [cache.vector(g, b) for g in f.args]
    op = f.op
    if op == "at-end":
        return h[0][n], n
    if op == "always":
        bad = next((i for i, x in enumerate(h[0]) if not x), -1)
        return bad < 0, bad
    if op == "sometime":
        return any(h[0]), n
    if op == "within":
        return any(h[0][i] for i in range(n + 1) if i <= f.times[0]), min(n, int(f.times[0]))
    if op == "hold-after":
        return any(h[0][i] for i in range(n + 1) if i > f.times[0]), n
    if op == "hold-during":
        bad = next((i for i in range(n + 1) if f.times[0] <= i < f.times[1] and not h[0][i]), -1)
        return bad < 0, bad
    if op == "at-most-once":
        rises = [i for i in range(n + 1) if h[0][i] and (i == 0 or not h[0][i - 1])]
        return (len(rises) <= 1), (rises[1] if len(rises) > 1 else -1)
    if op == "sometime-after":
        last_psi = max((j for j in range(n + 1) if h[1][j]), default=-1)
        bad = next((i for i in range(n + 1) if h[0][i] and i > last_psi), -1)
        return bad < 0, (n if bad >= 0 else -1)
    if op == "sometime-before":
        first_psi = next((j for j in range(n + 1) if h[1][j]), n + 1)
        first_phi = next((i for i in range(n + 1) if h[0][i]), -1)
        ok = first_phi < 0 or first_psi < first_phi
        return ok, (first_phi if not ok else -1)
    if op == "always-within":
        for i in range(n + 1):
            if h[0][i] and not any(h[1][j] for j in range(i, min(n, i + int(f.times[0])) + 1)):
                return False, i
        return True, -1
    raise InputError(f"unknown trajectory operator '{op}'")


def _describe(f: Formula, b: Binding) -> str:
    from planner.fmt import format_tree
    from planner.world import substitute
    from planner.writer import formula_node

    inner = f
    if isinstance(f, Trajectory):
        inner = Trajectory(f.op, f.times, tuple(substitute(g, b) for g in f.args))
    else:
        inner = substitute(f, b)
    return " ".join(format_tree((formula_node(inner),)).split())


def malformed_steps(domain: Domain, problem: Problem, plan: Plan, *, file: str = "<plan>") -> list[PDDLError]:
    """Steps that are no ground instance of a domain action, located in the plan file.

    A step naming an action the domain lacks, with the wrong number of arguments, an unknown
    object or an object of the wrong type is malformed input (exit 2), not a plan that fails
    (exit 1): ``pad validate`` and ``pad execute`` reject it before running the plan.
    """
    world = World(domain, problem)
    out: list[PDDLError] = []
    for step in plan.steps:
        action = world.actions.get(step.name)
        why = None
        if action is None:
            why = f"unknown action '{step.name}'; the domain has: {', '.join(sorted(world.actions)) or 'none'}"
        else:
            try:
                world.bind_action(action, step.args)
            except InputError as err:
                why = f"{step}: {err}"
        if why is not None:
            out.append(PDDLSemanticError(why, file=file, line=step.line or 1, column=step.col or 1))
    return out


def describe_failure(failure: Failure, length: int) -> str:
    """One line saying where and why a plan fails (the empty plan's goal is the initial state's)."""
    if failure.step <= length:
        return f"step {failure.step}: {failure.reason}"
    if length == 0:
        reason = failure.reason.replace("goal not satisfied", "the goal does not hold in the initial state", 1)
        return f"the empty plan: {reason}"
    return f"after the last step ({length}): {failure.reason}"


def validate(domain: Domain, problem: Problem, plan: Plan, *, world: World | None = None) -> Validation:
    """Execute ``plan`` from the initial state and check everything PDDL 3.0 asks of it.

    ``world``: the task's World made beforehand (its derived-predicate rules ground once), e.g.
    while an engine searches.
    """
    world = world if world is not None else World(domain, problem)
    state = world.initial_state()
    states = [state]
    # without trajectory constraints or derived predicates only the current state matters: it
    # is changed in place instead of copied at every step
    in_place = domain.constraints is None and problem.constraints is None and not world.derived
    if in_place:
        atoms, values = set(state.atoms), dict(state.values)
        state = State(atoms, values)  # type: ignore[arg-type]  # read only through membership tests
    violations: dict[str, int] = {}
    failure: Failure | None = None

    def count(name: str, broken: bool) -> None:
        violations[name] = violations.get(name, 0) + (1 if broken else 0)

    for index, step in enumerate(plan.steps, start=1):
        action = world.actions.get(step.name)
        if action is None:
            known = ", ".join(sorted(world.actions))
            failure = Failure(index, f"unknown action '{step.name}'; known: {known}")
            break
        shown = "(" + " ".join((step.name, *step.args)) + ")"
        try:
            binding = world.bind_action(action, step.args)
        except InputError as err:
            failure = Failure(index, f"{shown}: {err}")
            break
        if action.precondition is not None:
            if not world.holds(action.precondition, state, binding):
                why = world.first_false(action.precondition, state, binding)
                failure = Failure(index, f"precondition of {shown} not satisfied: {why}")
                break
            for name, body, b in instances(action.precondition, binding, world):
                if name is not None:
                    count(name, not world.holds(body, state, b))
        try:
            if in_place:
                world.apply_in_place(action, binding, atoms, values)
            else:
                state = world.apply(action, binding, state)
                states.append(state)
        except InputError as err:
            failure = Failure(index, f"{shown}: {err}")
            break

    n = len(plan.steps)
    if failure is None:
        found: list[Failure] = []
        goal = problem.goal
        if goal is not None and not world.holds(goal, state, {}):
            found.append(Failure(n + 1, f"goal not satisfied: {world.first_false(goal, state, {})}"))
        for name, body, b in instances(goal, {}, world):
            if name is not None:
                count(name, not world.holds(body, state, b))
        along = Timeline(world, states)
        for source in (domain.constraints, problem.constraints):
            for name, body, b in instances(source, {}, world):
                ok, where = trajectory_holds(world, body, states, b, along)
                if name is not None:
                    count(name, not ok)
                elif not ok:
                    found.append(Failure(where if 0 < where <= n else n + 1,
                                         f"constraint violated: {_describe(body, b)}"))
        # the earliest cause first: a step breaking an ordering comes before the unmet goal
        failure = min(found, key=lambda f: f.step) if found else None
    cost = float(state.values.get(("total-cost",), n))
    metric: float | None = None
    if failure is None:
        metric = world.value(problem.metric.expr, state, {}, violations, n) if problem.metric else cost
    violated = tuple(sorted(k for k, v in violations.items() if v > 0))
    return Validation(failure is None, metric, violated, dict(violations), failure, cost, n)
