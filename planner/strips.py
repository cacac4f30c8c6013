"""STRIPS compilations for engines without ADL preconditions: negative preconditions become
mirrored ``pad-not-P`` predicates; ``or``/``imply``/``exists`` preconditions split actions.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

from domains.errors import UnsupportedFeature
from planner.compile import MAX_TUPLES, conjoin, flatten_effects, tuple_count
from planner.model import (
    Action,
    And,
    AndEffect,
    Atom,
    Domain,
    Effect,
    ForallEffect,
    Formula,
    Imply,
    Not,
    Or,
    Predicate,
    Problem,
    Quantified,
    Typed,
    When,
    nnf,
)
from planner.world import World, substitute


# ---------------------------------------------------------------- negative preconditions
def _negated(f: Formula | None, out: set[str]) -> None:
    if f is None:
        return
    if isinstance(f, Not) and isinstance(f.arg, Atom) and f.arg.pred != "=":
        out.add(f.arg.pred)
    elif isinstance(f, (And, Or)):
        for g in f.args:
            _negated(g, out)
    elif isinstance(f, Imply):
        _negated(f.left, out)
        _negated(f.right, out)
    elif isinstance(f, Quantified):
        _negated(f.body, out)


def _positive(f: Formula | None, preds: set[str]) -> Formula | None:
    if f is None:
        return None
    if isinstance(f, Not) and isinstance(f.arg, Atom) and f.arg.pred in preds:
        return Atom(f"pad-not-{f.arg.pred}", f.arg.args, f.pos)
    if isinstance(f, (And, Or)):
        return type(f)(tuple(g for g in (_positive(x, preds) for x in f.args) if g is not None), f.pos)
    return f


def _mirror(e: Effect | None, preds: set[str]) -> Effect | None:
    if e is None:
        return None
    if isinstance(e, Atom) and e.pred in preds:
        return AndEffect((e, Not(Atom(f"pad-not-{e.pred}", e.args))))
    if isinstance(e, Not) and isinstance(e.arg, Atom) and e.arg.pred in preds:
        return AndEffect((e, Atom(f"pad-not-{e.arg.pred}", e.arg.args)))
    if isinstance(e, AndEffect):
        return flatten_effects([x for x in (_mirror(a, preds) for a in e.args) if x is not None])
    if isinstance(e, (When, ForallEffect)):
        inner = _mirror(e.effect, preds)
        assert inner is not None
        return replace(e, effect=inner)
    return e


def compile_negative_preconditions(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """Replace ``(not (p ..))`` in preconditions and goal by a mirrored ``pad-not-p`` predicate."""
    negs: set[str] = set()
    for a in domain.actions:
        _negated(a.precondition, negs)
    _negated(problem.goal, negs)
    negs -= {r.pred for r in domain.derived}  # no action changes those: nothing to mirror
    if not negs:
        return domain, problem
    world = World(domain, problem)
    preds = {p.name: p for p in domain.predicates}
    init = {(f.pred, *f.args) for f in problem.init if isinstance(f, Atom)}
    extra: list[Atom] = []
    for name in sorted(negs):
        if tuple_count(world, preds[name]) > MAX_TUPLES:
            raise UnsupportedFeature(f"negative precondition on '{name}' has too many ground atoms to compile")
        for combo in itertools.product(*(world.objects_of(p.types) for p in preds[name].params)):
            if (name, *combo) not in init:
                extra.append(Atom(f"pad-not-{name}", combo))
    new_preds = domain.predicates + tuple(Predicate(f"pad-not-{n}", preds[n].params) for n in sorted(negs))
    actions = tuple(replace(a, precondition=_positive(a.precondition, negs),
                            effect=flatten_effects([x for x in (_mirror(a.effect, negs),) if x is not None]))
                    for a in domain.actions)
    reqs = tuple(r for r in domain.requirements if r != ":negative-preconditions")
    return (replace(domain, predicates=new_preds, actions=actions, requirements=reqs),
            replace(problem, init=problem.init + tuple(extra), goal=_positive(problem.goal, negs)))


# ---------------------------------------------------------------- ADL preconditions -> STRIPS
MAX_DISJUNCTS = 64
SPLIT = "--pad"


def _no_forall(f: Formula) -> Formula:
    """``f`` (in NNF) itself; raises UnsupportedFeature when it quantifies universally."""
    if isinstance(f, (And, Or)):
        for g in f.args:
            _no_forall(g)
    elif isinstance(f, Quantified):
        if f.kind != "exists":
            raise UnsupportedFeature("a universally quantified precondition cannot be compiled to STRIPS")
        _no_forall(f.body)
    return f


def _dnf(f: Formula, counter: list[int]) -> list[tuple[tuple[Typed, ...], tuple[Formula, ...]]]:
    """Disjuncts (existential variables lifted to parameters, literals) of an NNF formula."""
    if not isinstance(f, (And, Or, Quantified)):  # a literal
        return [((), (f,))]
    if isinstance(f, Or):
        out = [d for g in f.args for d in _dnf(g, counter)]
    elif isinstance(f, And):
        out = [((), ())]
        for g in f.args:
            out = [(v1 + v2, l1 + l2) for v1, l1 in out for v2, l2 in _dnf(g, counter)]
            if len(out) > MAX_DISJUNCTS:
                break
    else:
        assert isinstance(f, Quantified)
        counter[0] += 1
        fresh = {v.name: f"{v.name}-pad{counter[0]}" for v in f.vars}
        vars_ = tuple(Typed(fresh[v.name], v.types) for v in f.vars)
        out = [(vars_ + v, lits) for v, lits in _dnf(substitute(f.body, fresh), counter)]
    if len(out) > MAX_DISJUNCTS:
        raise UnsupportedFeature(f"a precondition has more than {MAX_DISJUNCTS} disjuncts; cannot compile to STRIPS")
    return out


def compile_disjunctions(domain: Domain) -> Domain:
    """Split actions with ``or``/``imply``/``exists`` preconditions into STRIPS actions.

    Disjunct k of action ``a`` becomes ``a--padK`` with the existential variables appended as
    parameters; plans map back by dropping the suffix and the extra arguments.
    """
    actions: list[Action] = []
    for act in domain.actions:
        if act.precondition is None or not _needs_split(act.precondition):
            actions.append(act)
            continue
        disjuncts = _dnf(_no_forall(nnf(act.precondition)), [0])
        for k, (vars_, lits) in enumerate(disjuncts):
            name = act.name if len(disjuncts) == 1 else f"{act.name}{SPLIT}{k}"
            actions.append(replace(act, name=name, params=act.params + vars_, precondition=conjoin(list(lits))))
    return replace(domain, actions=tuple(actions))


def _needs_split(f: Formula) -> bool:
    if isinstance(f, (Or, Imply, Quantified)):
        return True
    if isinstance(f, And):
        return any(_needs_split(g) for g in f.args)
    return False


def original_action(name: str) -> str:
    """The original action name of a possibly split one."""
    return name.split(SPLIT, 1)[0]


