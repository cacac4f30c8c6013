"""Action costs as classical planners take them: whole numbers in ``total-cost``.

A minimised 0-ary fluent that only ever grows is renamed ``total-cost``; fractional costs are
scaled to whole numbers; costs read from static functions become constant costs of action
copies, for engines that take costs but no functions.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace
from typing import Any

from planner.compile import conjoin, flatten_effects
from planner.model import (
    Action,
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
    Function,
    Imply,
    Not,
    Num,
    NumericEffect,
    NumericFact,
    NumExpr,
    Or,
    Predicate,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    When,
)


def _increases(e: Effect | None) -> list[NumericEffect]:
    if isinstance(e, NumericEffect):
        return [e]
    if isinstance(e, AndEffect):
        return [x for a in e.args for x in _increases(a)]
    if isinstance(e, (When, ForallEffect)):
        return _increases(e.effect)
    return []


def _compared(f: Formula | None, out: set[str]) -> None:
    """Functions a formula compares (numeric conditions)."""
    if isinstance(f, Compare):
        for side in (f.left, f.right):
            for x in _functions(side):
                out.add(x)
    elif isinstance(f, (And, Or)):
        for g in f.args:
            _compared(g, out)
    elif isinstance(f, Not):
        _compared(f.arg, out)
    elif isinstance(f, Imply):
        _compared(f.left, out)
        _compared(f.right, out)
    elif isinstance(f, (Quantified, Preference)):
        _compared(f.body, out)
    elif isinstance(f, Trajectory):
        for g in f.args:
            _compared(g, out)


def _functions(e: NumExpr) -> list[str]:
    if isinstance(e, FExp):
        return [e.name]
    if isinstance(e, BinOp):
        return [x for a in e.args for x in _functions(a)]
    return []


def compile_cost_fluents(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """A metric over a cost-like fluent becomes ``(:metric minimize (total-cost))``.

    A 0-ary function that actions only ``increase`` by a number or a function no action
    changes, that no condition reads and that is the whole minimised metric is an action
    cost under another name (IPC-2006 rovers' ``sum-traverse-cost``): it is renamed
    ``total-cost``, which classical planners optimise.
    """
    metric = problem.metric
    if metric is None or metric.direction != "minimize" or not isinstance(metric.expr, FExp) or metric.expr.args:
        return domain, problem
    name = metric.expr.name
    if name == "total-cost" or any(f.name == "total-cost" for f in domain.functions):
        return domain, problem
    effects = [e for a in domain.actions for e in _increases(a.effect)]
    changed = {e.fluent.name for e in effects}
    read: set[str] = set()
    for a in domain.actions:
        _compared(a.precondition, read)
    _compared(problem.goal, read)
    ok = name not in read and all(
        e.op == "increase" and not e.fluent.args and (isinstance(e.value, Num) and e.value.value >= 0
                                                        or isinstance(e.value, FExp) and e.value.name not in changed)
        for e in effects if e.fluent.name == name)
    if not ok or name not in changed:
        return domain, problem
    rename = {name: "total-cost"}
    return integer_costs(_rename_function(domain, rename), _rename_function(problem, rename))


def integer_costs(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """Action costs scaled by the least power of ten that makes them whole numbers.

    Fast Downward reads only whole costs; scaling keeps their ratios, so the plans it prefers
    are the same (each plan is judged by the original metric afterwards).
    """
    effects = [e for a in domain.actions for e in _increases(a.effect) if e.fluent.name == "total-cost"]
    static = {e.value.name for e in effects if isinstance(e.value, FExp)}
    values = [e.value.value for e in effects if isinstance(e.value, Num)]
    values += [f.value for f in problem.init if isinstance(f, NumericFact) and f.fluent.name in static]
    scale = next((10 ** k for k in range(5) if all(abs(v * 10 ** k - round(v * 10 ** k)) < 1e-9 for v in values)),
                 10 ** 4)
    if scale == 1:
        return domain, problem

    def scaled(e: Effect) -> Effect:
        if isinstance(e, NumericEffect) and e.fluent.name == "total-cost" and isinstance(e.value, Num):
            return replace(e, value=Num(float(round(e.value.value * scale))))
        if isinstance(e, AndEffect):
            return replace(e, args=tuple(scaled(x) for x in e.args))
        if isinstance(e, (When, ForallEffect)):
            return replace(e, effect=scaled(e.effect))
        return e

    actions = tuple(replace(a, effect=scaled(a.effect) if a.effect is not None else None) for a in domain.actions)
    init = tuple(replace(f, value=float(round(f.value * scale))) if isinstance(f, NumericFact)
                 and f.fluent.name in static else f for f in problem.init)
    return replace(domain, actions=actions), replace(problem, init=init)


MAX_COST_VALUES = 64


def constant_costs(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """Actions whose cost is a static function split into one copy per cost value.

    ``(increase (total-cost) (f ?x))`` with ``f`` given in ``:init`` only becomes, for each
    value v of f, an action ``NAME--padcK`` with the static precondition ``(pad-cost-f-K ?x)``
    (the tuples where f is v) and the constant cost v. For engines that take action costs but
    not functions (unified-planning writes such tasks with ``:numeric-fluents``, which Fast
    Downward refuses); plans map back by name (``strips.original_action``).
    """
    changed = {e.fluent.name for a in domain.actions for e in _increases(a.effect)}
    values: dict[str, dict[float, list[tuple[str, ...]]]] = {}
    for f in problem.init:
        if isinstance(f, NumericFact) and f.fluent.name not in changed:
            values.setdefault(f.fluent.name, {}).setdefault(f.value, []).append(f.fluent.args)
    funcs = {f.name: f for f in domain.functions}
    actions: list[Action] = []
    preds: list[Predicate] = []
    init: list[Atom] = []
    made: set[str] = set()
    for a in domain.actions:
        costs = [e for e in _increases(a.effect) if e.fluent.name == "total-cost"]
        top: tuple[Effect, ...] = a.effect.args if isinstance(a.effect, AndEffect) else (
            (a.effect,) if a.effect is not None else ())
        cost = costs[0] if len(costs) == 1 and costs[0] in top else None
        if cost is None or not isinstance(cost.value, FExp) or cost.value.name not in values or \
                len(values[cost.value.name]) > MAX_COST_VALUES:
            actions.append(a)
            continue
        fexp = cost.value
        for k, (v, tuples) in enumerate(sorted(values[fexp.name].items())):
            name = f"pad-cost-{fexp.name}-{k}"
            if name not in made:
                made.add(name)
                preds.append(Predicate(name, funcs[fexp.name].params))
                init += [Atom(name, args) for args in tuples]
            rest = [e for e in top if e is not cost] + [replace(cost, value=Num(v))]
            pre = conjoin([x for x in (a.precondition, Atom(name, fexp.args)) if x is not None])
            actions.append(replace(a, name=f"{a.name}--padc{k}", precondition=pre, effect=flatten_effects(rest)))
    if not made:
        return domain, problem
    # the split functions are no longer read: drop them (their values are the new static facts)
    read = {x for a in actions for e in _increases(a.effect) for x in _functions(e.value)} | {"total-cost"}
    for a in actions:
        _compared(a.precondition, read)
    functions = tuple(f for f in domain.functions if f.name in read)
    kept = tuple(f for f in problem.init if not isinstance(f, NumericFact) or f.fluent.name in read)
    return (replace(domain, actions=tuple(actions), predicates=domain.predicates + tuple(preds), functions=functions),
            replace(problem, init=kept + tuple(init)))


def _rename_function(obj: Any, m: dict[str, str]) -> Any:
    """Rename functions everywhere in a model tree (declarations and applications)."""
    if isinstance(obj, tuple):
        return tuple(_rename_function(x, m) for x in obj)
    if isinstance(obj, (FExp, Function)):
        return replace(obj, name=m.get(obj.name, obj.name))
    if is_dataclass(obj) and not isinstance(obj, type):
        return replace(obj, **{f.name: _rename_function(getattr(obj, f.name), m) for f in fields(obj)
                               if f.name not in ("pos", "domain_pos")})
    return obj
