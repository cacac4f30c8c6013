"""Compilations to classical tasks: drop preferences, compile trajectory constraints and
negative preconditions away, keeping what is needed to map plans back to the original actions.

``sometime-before φ ψ`` over ground atoms (the demonstrated orderings of PAD problems) is
compiled with a monitor fluent instead of a generic automaton: ``seen(ψ)`` is added by every
action that adds ψ's predicate, and every action that adds φ's predicate needs
``free(φ-args) ∨ ∃w: need(φ-args, w) ∧ seen(w)``, with static tables ``need`` (each ordered
φ with its ψ) and ``free`` (the φ atoms no ordering constrains). That is one precondition and
one effect per action and ordering group: the task grows linearly with the orderings.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

from planner.model import (
    And,
    AndEffect,
    Atom,
    BinOp,
    Compare,
    Domain,
    Effect,
    FExp,
    ForallEffect,
    Formula,
    Imply,
    IsViolated,
    Metric,
    Not,
    NumericEffect,
    NumericFact,
    NumExpr,
    Or,
    Predicate,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    Typed,
    When,
)
from planner.world import World, substitute

MAX_TUPLES = 200_000


@dataclass(frozen=True)
class Compiled:
    """A classical task and how to read its plans: extra parameters appended to each action."""

    domain: Domain
    problem: Problem
    arity: dict[str, int] = field(default_factory=dict)  # original arity of each action
    general: tuple[Formula, ...] = ()  # hard constraints left for a generic compilation
    impossible: str | None = None  # a reason the task has no plan (known before search)
    monitored: int = 0  # orderings compiled to monitors


def strip_preferences(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """The hard part: preferences removed from preconditions, goal and constraints."""
    actions = tuple(replace(a, precondition=_drop(a.precondition)) for a in domain.actions)
    metric = _hard_metric(problem.metric)
    return (
        replace(domain, actions=actions, constraints=_drop(domain.constraints),
                requirements=tuple(r for r in domain.requirements if r != ":preferences")),
        replace(problem, goal=_drop(problem.goal), constraints=_drop(problem.constraints), metric=metric,
                requirements=tuple(r for r in problem.requirements if r != ":preferences")),
    )


def _hard_metric(metric: Metric | None) -> Metric | None:
    """The metric without its ``is-violated`` terms (None when nothing else is left).

    ``(+ (* 5 (is-violated p)) (cost))`` keeps ``(cost)``; a metric that mixes preferences in
    any other way is dropped (the plan is then judged by the original metric only).
    """
    def violated(e: NumExpr) -> bool:
        return isinstance(e, IsViolated) or (isinstance(e, BinOp) and any(violated(a) for a in e.args))

    if metric is None or not violated(metric.expr):
        return metric
    e = metric.expr
    if isinstance(e, BinOp) and e.op == "+":
        rest = [a for a in e.args if not violated(a)]
        if len(rest) == 1:
            return replace(metric, expr=rest[0])
        if rest:
            return replace(metric, expr=BinOp("+", tuple(rest)))
    return None


def uses_total_cost(metric: Metric | None) -> bool:
    """Whether the metric is ``(:metric minimize (total-cost))``, the one classical planners optimise."""
    return (metric is not None and metric.direction == "minimize" and isinstance(metric.expr, FExp)
            and metric.expr.name == "total-cost" and not metric.expr.args)


def _drop(f: Formula | None) -> Formula | None:
    if f is None or isinstance(f, Preference):
        return None
    if isinstance(f, And):
        parts = [g for g in (_drop(x) for x in f.args) if g is not None]
        return And(tuple(parts), f.pos) if parts else None
    if isinstance(f, Quantified) and f.kind == "forall":
        body = _drop(f.body)
        return replace(f, body=body) if body is not None else None
    return f


def hard_constraints(world: World) -> list[Formula]:
    """Ground hard trajectory constraints of domain and problem (forall expanded)."""
    out: list[Formula] = []

    def walk(f: Formula | None, b: dict[str, str]) -> None:
        if f is None:
            return
        if isinstance(f, And):
            for g in f.args:
                walk(g, b)
        elif isinstance(f, Quantified) and f.kind == "forall":
            for x in world.bindings(f.vars, b):
                walk(f.body, x)
        elif isinstance(f, Trajectory):
            out.append(Trajectory(f.op, f.times, tuple(substitute(g, b) for g in f.args)))
        else:
            out.append(Trajectory("at-end", (), (substitute(f, b),)))

    walk(world.domain.constraints, {})
    walk(world.problem.constraints, {})
    return out


def _adds(e: Effect | None, top: bool = True) -> list[tuple[Atom, bool]]:
    """(atom, unconditional) for every add effect."""
    if e is None:
        return []
    if isinstance(e, Atom):
        return [(e, top)]
    if isinstance(e, AndEffect):
        return [x for a in e.args for x in _adds(a, top)]
    if isinstance(e, (When, ForallEffect)):
        return _adds(e.effect, False)
    return []


def compile_constraints(domain: Domain, problem: Problem) -> Compiled:
    """Compile ``at end`` and atom-to-atom ``sometime-before`` away; others are left in ``general``."""
    world = World(domain, problem)
    constraints = hard_constraints(world)
    goal_extra: list[Formula] = []
    orderings: list[tuple[Atom, Atom]] = []
    general: list[Formula] = []
    init = {(f.pred, *f.args) for f in problem.init if isinstance(f, Atom)}
    impossible: str | None = None
    for c in constraints:
        assert isinstance(c, Trajectory)
        if c.op == "at-end":
            goal_extra.append(c.args[0])
        elif c.op == "sometime-before" and all(isinstance(a, Atom) and a.pred != "=" for a in c.args):
            phi, psi = c.args
            assert isinstance(phi, Atom) and isinstance(psi, Atom)
            if (phi.pred, *phi.args) in init:
                impossible = f"sometime-before: ({' '.join((phi.pred, *phi.args))}) holds initially"
            orderings.append((phi, psi))
        else:
            general.append(c)
    # Each ordering of a φ goes to its own slot so one seen/need table pairs one ψ per φ.
    groups: dict[tuple[str, str, int], list[tuple[Atom, Atom]]] = {}
    slot_of: dict[tuple[str, ...], int] = {}
    for phi, psi in orderings:
        atom_key = (phi.pred, *phi.args)
        slot = slot_of.get(atom_key, 0)
        slot_of[atom_key] = slot + 1
        groups.setdefault((phi.pred, psi.pred, slot), []).append((phi, psi))
    preds = {p.name: p for p in domain.predicates}
    # a group whose predicates are added conditionally (or derived) cannot use the simple monitor
    cond_added = {a.pred for act in domain.actions for a, top in _adds(act.effect) if not top}
    cond_added |= {r.pred for r in domain.derived}
    for key in list(groups):
        if key[0] in cond_added or key[1] in cond_added or tuple_count(world, preds[key[0]]) > MAX_TUPLES:
            general += [Trajectory("sometime-before", (), pair) for pair in groups.pop(key)]
    new_preds: list[Predicate] = []
    new_init: list[Atom] = []
    extra_pre: dict[str, list[Formula]] = {}
    extra_eff: dict[str, list[Effect]] = {}
    for gi, ((phi_pred, psi_pred, _slot), pairs) in enumerate(sorted(groups.items())):
        pp, qp = preds[phi_pred], preds[psi_pred]
        seen, need, free = f"pad-sb{gi}-seen", f"pad-sb{gi}-need", f"pad-sb{gi}-free"
        xs = tuple(Typed(f"?x{k}", p.types) for k, p in enumerate(pp.params))
        ws = tuple(Typed(f"?w{k}", p.types) for k, p in enumerate(qp.params))
        new_preds += [Predicate(seen, ws), Predicate(need, xs + ws), Predicate(free, xs)]
        new_init += [Atom(seen, psi.args) for _, psi in pairs if (psi.pred, *psi.args) in init]
        constrained = {phi.args: psi.args for phi, psi in pairs}
        new_init += [Atom(need, phi_args + psi_args) for phi_args, psi_args in constrained.items()]
        new_init += [Atom(free, combo) for combo in itertools.product(*(world.objects_of(p.types) for p in pp.params))
                     if combo not in constrained]
        for act in domain.actions:
            for k, (atom, _top) in enumerate(a for a in _adds(act.effect) if a[0].pred == phi_pred):
                w = tuple(Typed(f"?pad-w{gi}-{k}-{j}", t.types) for j, t in enumerate(ws))
                names = tuple(v.name for v in w)
                ordered = Quantified("exists", w, And((Atom(need, atom.args + names), Atom(seen, names))))
                extra_pre.setdefault(act.name, []).append(Or((Atom(free, atom.args), ordered)))
            for atom, _top in _adds(act.effect):
                if atom.pred == psi_pred:
                    extra_eff.setdefault(act.name, []).append(Atom(seen, atom.args))
    actions = []
    for act in domain.actions:
        pre_parts = [p for p in (act.precondition,) if p is not None] + extra_pre.get(act.name, [])
        eff_parts = [e for e in (act.effect,) if e is not None] + extra_eff.get(act.name, [])
        actions.append(replace(act, precondition=conjoin(pre_parts), effect=flatten_effects(eff_parts)))
    goal_parts = [g for g in (problem.goal,) if g is not None] + goal_extra
    reqs = [r for r in domain.requirements if r != ":constraints"]
    if groups:
        reqs += [r for r in (":disjunctive-preconditions", ":existential-preconditions") if r not in reqs]
    new_domain = replace(domain, predicates=domain.predicates + tuple(new_preds), actions=tuple(actions),
                         constraints=None, requirements=tuple(reqs))
    new_problem = replace(problem, init=problem.init + tuple(new_init),
                          goal=conjoin(goal_parts), constraints=None,
                          requirements=tuple(r for r in problem.requirements if r != ":constraints"))
    return Compiled(new_domain, new_problem, {a.name: len(a.params) for a in domain.actions}, tuple(general),
                    impossible, sum(len(v) for v in groups.values()))


def conjoin(parts: list[Formula]) -> Formula | None:
    """One flat conjunction of the parts (None when empty); STRIPS readers need it flat."""
    flat: list[Formula] = []
    for p in parts:
        flat.extend(p.args if isinstance(p, And) else (p,))
    return flat[0] if len(flat) == 1 else And(tuple(flat)) if flat else None


def flatten_effects(parts: list[Effect]) -> Effect | None:
    """One flat conjunction of effects (None when empty)."""
    flat: list[Effect] = []
    for p in parts:
        flat.extend(p.args if isinstance(p, AndEffect) else (p,))
    return flat[0] if len(flat) == 1 else AndEffect(tuple(flat)) if flat else None


def tuple_count(world: World, pred: Predicate) -> int:
    """How many ground atoms the predicate has."""
    n = 1
    for p in pred.params:
        n *= len(world.objects_of(p.types))
    return n


def features(domain: Domain, problem: Problem) -> set[str]:
    """Requirement-like features the (compiled) task actually uses."""
    used: set[str] = set()

    def f_walk(f: Formula | None) -> None:
        if f is None:
            return
        if isinstance(f, Atom) and f.pred == "=":
            used.add(":equality")
        elif isinstance(f, Not):
            used.add(":negative-preconditions")
            f_walk(f.arg)
        elif isinstance(f, And):
            for g in f.args:
                f_walk(g)
        elif isinstance(f, (Or, Imply)):
            used.add(":disjunctive-preconditions")
            for g in (f.args if isinstance(f, Or) else (f.left, f.right)):
                f_walk(g)
        elif isinstance(f, Quantified):
            used.add(":universal-preconditions" if f.kind == "forall" else ":existential-preconditions")
            f_walk(f.body)
        elif isinstance(f, Trajectory):
            used.add(":constraints")
        elif isinstance(f, Preference):
            used.add(":preferences")
        elif isinstance(f, Compare):
            used.add(":numeric-fluents")

    def e_walk(e: Effect | None) -> None:
        if isinstance(e, AndEffect):
            for x in e.args:
                e_walk(x)
        elif isinstance(e, (When, ForallEffect)):
            used.add(":conditional-effects")
            if isinstance(e, When):
                f_walk(e.cond)
            e_walk(e.effect)
        elif isinstance(e, NumericEffect):
            used.add(":action-costs" if e.fluent.name == "total-cost" else ":numeric-fluents")

    for a in domain.actions:
        f_walk(a.precondition)
        e_walk(a.effect)
    f_walk(problem.goal)
    f_walk(problem.constraints)
    f_walk(domain.constraints)
    for r in domain.derived:
        used.add(":derived-predicates")
        f_walk(r.body)
    if any(len(t.types) > 1 for a in domain.actions for t in a.params):
        used.add(":either")
    return used


def engine_requirements(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """The task with ``:requirements`` saying what it uses (classical readers such as Fast
    Downward's refuse flags they do not plan for, like ``:fluents`` or ``:preferences``)."""
    used = features(domain, problem) - {":either", ":constraints", ":preferences"}
    base = [":strips"] + ([":typing"] if domain.types or _typed(domain, problem) else [])
    if ":action-costs" in used and not any(isinstance(f, NumericFact) and f.fluent.name == "total-cost"
                                           for f in problem.init):
        # total-cost starts at 0 (Fast Downward and VAL assume it; unified-planning's reader needs it said)
        problem = replace(problem, init=problem.init + (NumericFact(FExp("total-cost"), 0.0),))
    order = {r: i for i, r in enumerate(REQUIREMENT_ORDER)}
    reqs = tuple(base + sorted(used - set(base), key=lambda r: order.get(r, len(order))))
    return replace(domain, requirements=reqs), replace(problem, requirements=())


REQUIREMENT_ORDER = (":strips", ":typing", ":negative-preconditions", ":disjunctive-preconditions", ":equality",
                     ":existential-preconditions", ":universal-preconditions", ":conditional-effects",
                     ":derived-predicates", ":action-costs", ":numeric-fluents")


def _typed(domain: Domain, problem: Problem) -> bool:
    names = [*domain.constants, *problem.objects, *(p for a in domain.actions for p in a.params),
             *(p for q in domain.predicates for p in q.params)]
    return any(t.types != ("object",) for t in names)
