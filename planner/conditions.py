"""Lifted conditions and effects: conjuncts, polarity, free variables, DNF skeletons, add effects.

Shared by the relaxed exploration (planner.reach) and the explanations built on it (planner.why).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from planner.model import (
    Action,
    And,
    AndEffect,
    Atom,
    Effect,
    ForallEffect,
    Formula,
    Imply,
    Not,
    Or,
    Preference,
    Quantified,
    Typed,
    When,
)
from planner.world import substitute


def conjuncts(f: Formula | None) -> list[Formula]:
    """The top-level conjuncts of a formula (nested ``and`` flattened; None is empty)."""
    if f is None:
        return []
    if isinstance(f, And):
        return [c for g in f.args for c in conjuncts(g)]
    return [f]


@dataclass(frozen=True)
class Adder:
    """An add effect of an action: the atom, the conditions of its ``when``s, its ``forall`` variables."""

    action: Action
    atom: Atom
    conditions: tuple[Formula, ...] = ()
    variables: tuple[Typed, ...] = ()


def adders_of(action: Action) -> list[Adder]:
    """Every add effect of ``action`` with the conditions under which it happens."""
    out: list[Adder] = []

    def walk(e: Effect | None, conds: tuple[Formula, ...], vars_: tuple[Typed, ...]) -> None:
        if isinstance(e, Atom):
            out.append(Adder(action, e, conds, vars_))
        elif isinstance(e, AndEffect):
            for x in e.args:
                walk(x, conds, vars_)
        elif isinstance(e, When):
            walk(e.effect, conds + tuple(conjuncts(e.cond)), vars_)
        elif isinstance(e, ForallEffect):
            walk(e.effect, conds, vars_ + e.vars)

    walk(action.effect, (), ())
    return out


def deleted_predicates(e: Effect | None, out: set[str]) -> None:
    if isinstance(e, Not) and isinstance(e.arg, Atom):
        out.add(e.arg.pred)
    elif isinstance(e, AndEffect):
        for x in e.args:
            deleted_predicates(x, out)
    elif isinstance(e, (When, ForallEffect)):
        deleted_predicates(e.effect, out)


def positive_atoms(f: Formula, neg: bool = False) -> Iterator[Atom]:
    """Atoms of ``f`` that occur with positive polarity (the ones whose truth grows with the facts)."""
    if isinstance(f, Atom):
        if not neg and f.pred != "=":
            yield f
    elif isinstance(f, Not):
        yield from positive_atoms(f.arg, not neg)
    elif isinstance(f, (And, Or)):
        for g in f.args:
            yield from positive_atoms(g, neg)
    elif isinstance(f, Imply):
        yield from positive_atoms(f.left, not neg)
        yield from positive_atoms(f.right, neg)
    elif isinstance(f, Quantified):
        yield from positive_atoms(f.body, neg)


MAX_VARIANTS = 32

Variant = tuple[tuple[Formula, ...], tuple[Typed, ...]]  # (literals and other conditions, lifted variables)


def variants(f: Formula | None, counter: list[int] | None = None) -> list[Variant] | None:
    """The disjunctive normal form of a precondition's ``and``/``or``/``exists`` skeleton.

    Each variant is a conjunction of conditions plus the existential variables lifted out of
    it (renamed apart); other connectives stay whole conditions. None when it would exceed
    MAX_VARIANTS.
    """
    counter = counter if counter is not None else [0]
    if f is None:
        return [((), ())]
    if isinstance(f, And):
        out: list[Variant] = [((), ())]
        for g in f.args:
            sub = variants(g, counter)
            if sub is None:
                return None
            out = [(c1 + c2, v1 + v2) for c1, v1 in out for c2, v2 in sub]
            if len(out) > MAX_VARIANTS:
                return None
        return out
    if isinstance(f, Or):
        alts: list[Variant] = []
        for g in f.args:
            sub = variants(g, counter)
            if sub is None:
                return None
            alts += sub
        return alts if len(alts) <= MAX_VARIANTS else None
    if isinstance(f, Quantified) and f.kind == "exists":
        counter[0] += 1
        fresh = {v.name: f"{v.name}~{counter[0]}" for v in f.vars}
        lifted = tuple(Typed(fresh[v.name], v.types) for v in f.vars)
        sub = variants(substitute(f.body, fresh), counter)
        return None if sub is None else [(c, lifted + v) for c, v in sub]
    return [((f,), ())]


def free_vars(f: Formula) -> frozenset[str]:
    """The variables of ``f`` not bound by one of its quantifiers."""
    if isinstance(f, Atom):
        return frozenset(t for t in f.args if t.startswith("?"))
    if isinstance(f, Not):
        return free_vars(f.arg)
    if isinstance(f, (And, Or)):
        return frozenset().union(*(free_vars(g) for g in f.args))
    if isinstance(f, Imply):
        return free_vars(f.left) | free_vars(f.right)
    if isinstance(f, Quantified):
        return free_vars(f.body) - {v.name for v in f.vars}
    if isinstance(f, Preference):
        return free_vars(f.body)
    return frozenset()
