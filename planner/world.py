"""Ground semantics of a domain + problem: objects by type, formula truth, action application."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from domains.errors import InputError
from planner.check import type_table
from planner.derived import Deriver, changed_predicates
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
    Imply,
    IsViolated,
    Not,
    Num,
    NumericEffect,
    NumericFact,
    NumExpr,
    Or,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    Typed,
    When,
)

GroundAtom = tuple[str, ...]  # (pred, arg1, ...)
Fluent = tuple[str, ...]  # (function, arg1, ...)


@dataclass(frozen=True)
class State:
    """A state: the true ground atoms and the numeric fluent values."""

    atoms: frozenset[GroundAtom]
    values: Mapping[Fluent, float]


class World:
    """Objects, types and ground semantics of one domain/problem pair (ADL + numeric basics)."""

    def __init__(self, domain: Domain, problem: Problem) -> None:
        self.domain, self.problem = domain, problem
        self.types = type_table(domain)
        self.object_types: dict[str, tuple[str, ...]] = {}
        for o in (*domain.constants, *problem.objects):
            self.object_types[o.name] = o.types
        self._by_type: dict[tuple[str, ...], tuple[str, ...]] = {}
        self.actions = {a.name: a for a in domain.actions}
        self._deriver: Deriver | None = None
        self.derived = {r.pred for r in domain.derived}

    @functools.cached_property
    def static_true(self) -> frozenset[GroundAtom]:
        """Initial atoms of the predicates no action changes (true in every state)."""
        changed = changed_predicates(self.domain) | self.derived
        return frozenset((f.pred, *f.args) for f in self.problem.init if isinstance(f, Atom) and f.pred not in changed)

    def _with_derived(self, atoms: frozenset[GroundAtom]) -> frozenset[GroundAtom]:
        """The basic atoms plus the derived ones they imply (rules ground on first use)."""
        if not self.derived:
            return atoms
        if self._deriver is None:
            self._deriver = Deriver(self)
        return self._deriver.closure(atoms)

    def objects_of(self, types: tuple[str, ...]) -> tuple[str, ...]:
        """Objects of any of ``types`` (declaration order)."""
        if types not in self._by_type:
            self._by_type[types] = tuple(
                o for o, ts in self.object_types.items() if any(self.types.is_subtype(t, w) for t in ts for w in types)
            )
        return self._by_type[types]

    def bindings(self, vars_: tuple[Typed, ...], binding: Mapping[str, str]) -> Iterator[dict[str, str]]:
        """Every extension of ``binding`` to the quantified variables."""
        pools = [self.objects_of(v.types) for v in vars_]
        for combo in itertools.product(*pools):
            b = dict(binding)
            b.update({v.name: o for v, o in zip(vars_, combo, strict=True)})
            yield b

    def initial_state(self) -> State:
        """The problem's initial state."""
        atoms = frozenset((f.pred, *f.args) for f in self.problem.init if isinstance(f, Atom))
        values = {(f.fluent.name, *f.fluent.args): f.value for f in self.problem.init if isinstance(f, NumericFact)}
        if any(f.name == "total-cost" and not f.params for f in self.domain.functions):
            # a total-cost the problem leaves out starts at 0 (IPC settlers), as VAL and FD read it
            values.setdefault(("total-cost",), 0.0)
        return State(self._with_derived(atoms), values)

    # ---------------------------------------------------------------- truth
    def ground(self, a: Atom, b: Mapping[str, str]) -> GroundAtom:
        """The ground atom of ``a`` under binding ``b``."""
        return (a.pred, *(b.get(t, t) if t.startswith("?") else t for t in a.args))

    def holds(self, f: Formula, s: State, b: Mapping[str, str]) -> bool:
        """Truth of a (non-trajectory) formula in state ``s``; preferences count as true."""
        if isinstance(f, Atom):
            g = self.ground(f, b)
            return g[1] == g[2] if f.pred == "=" else g in s.atoms
        if isinstance(f, Not):
            return not self.holds(f.arg, s, b)
        if isinstance(f, And):
            return all(self.holds(g, s, b) for g in f.args)
        if isinstance(f, Or):
            return any(self.holds(g, s, b) for g in f.args)
        if isinstance(f, Imply):
            return not self.holds(f.left, s, b) or self.holds(f.right, s, b)
        if isinstance(f, Quantified):
            test = all if f.kind == "forall" else any
            return test(self.holds(f.body, s, x) for x in self.bindings(f.vars, b))
        if isinstance(f, Compare):
            left, right = self.value(f.left, s, b), self.value(f.right, s, b)
            return {"<": left < right, "<=": left <= right, "=": left == right, ">=": left >= right,
                    ">": left > right}[f.op]
        if isinstance(f, Preference):
            return True
        if isinstance(f, Trajectory):
            raise InputError(f"trajectory constraint '{f.op}' used where a state formula is expected")
        raise TypeError(f"not a formula: {f!r}")

    def first_false(self, f: Formula, s: State, b: Mapping[str, str]) -> str:
        """A short description of why ``f`` is false in ``s`` (its first false conjunct)."""
        if isinstance(f, And):
            for g in f.args:
                if not self.holds(g, s, b):
                    return self.first_false(g, s, b)
        if isinstance(f, Quantified) and f.kind == "forall":
            for qb in self.bindings(f.vars, b):
                if not self.holds(f.body, s, qb):
                    return self.first_false(f.body, s, qb)
        if isinstance(f, Atom):
            ga = self.ground(f, b)
            return f"({' '.join(ga)}) is false" if f.pred != "=" else f"{ga[1]} = {ga[2]} is false"
        if isinstance(f, Not) and isinstance(f.arg, Atom):
            return f"({' '.join(self.ground(f.arg, b))}) is true"
        from planner.fmt import format_tree
        from planner.writer import formula_node

        return format_tree((formula_node(substitute(f, b)),)).strip() + " is false"

    def value(self, e: NumExpr, s: State, b: Mapping[str, str], violations: Mapping[str, int] | None = None,
              steps: int = 0) -> float:
        """Value of a numeric expression (``is-violated`` from ``violations``, total-time = steps)."""
        if isinstance(e, Num):
            return e.value
        if isinstance(e, FExp):
            if e.name == "total-time" and not e.args:
                return float(steps)
            key = (e.name, *(b.get(t, t) if t.startswith("?") else t for t in e.args))
            if key not in s.values:
                raise InputError(f"numeric fluent ({' '.join(key)}) has no value")
            return s.values[key]
        if isinstance(e, IsViolated):
            return float((violations or {}).get(e.name, 0))
        if isinstance(e, BinOp):
            vals = [self.value(a, s, b, violations, steps) for a in e.args]
            if e.op == "-" and len(vals) == 1:
                return -vals[0]
            out = vals[0]
            for v in vals[1:]:
                out = out + v if e.op == "+" else out - v if e.op == "-" else out * v if e.op == "*" else out / v
            return out
        raise TypeError(f"not a numeric expression: {e!r}")

    # ---------------------------------------------------------------- actions
    def bind_action(self, action: Action, args: tuple[str, ...]) -> dict[str, str]:
        """Binding of the action's parameters; raises InputError on wrong arity, object or type."""
        if len(args) != len(action.params):
            raise InputError(f"'{action.name}' takes {len(action.params)} argument(s), got {len(args)}")
        for p, o in zip(action.params, args, strict=True):
            if o not in self.object_types:
                raise InputError(f"unknown object '{o}'")
            if not self.types.compatible(self.object_types[o], p.types):
                raise InputError(f"'{o}' is not of type {' or '.join(p.types)} (parameter {p.name})")
        return {p.name: o for p, o in zip(action.params, args, strict=True)}

    def apply(self, action: Action, b: Mapping[str, str], s: State) -> State:
        """Successor state (effects evaluated in ``s``; deletes before adds, as PDDL defines)."""
        adds, dels, values = self._changes(action, b, s)
        atoms = (s.atoms - dels) | adds
        if self.derived:
            atoms = self._with_derived(frozenset(a for a in atoms if a[0] not in self.derived))
        return State(frozenset(atoms), {**s.values, **values})

    def apply_in_place(self, action: Action, b: Mapping[str, str], atoms: set[GroundAtom],
                       values: dict[Fluent, float]) -> None:
        """``apply`` on a state held as a set and a dict, changed in place (no derived predicates).

        For runs whose earlier states are not needed: copying every state is what makes a long
        plan on a large task slow to validate (IPC visitall: 1130 steps, thousands of atoms).
        """
        adds, dels, new = self._changes(action, b, State(atoms, values))  # type: ignore[arg-type]
        atoms -= dels
        atoms |= adds
        values.update(new)

    def _changes(self, action: Action, b: Mapping[str, str], s: State
                 ) -> tuple[set[GroundAtom], set[GroundAtom], dict[Fluent, float]]:
        """The atoms ``action`` adds and deletes in ``s`` and the fluent values it sets."""
        adds: set[GroundAtom] = set()
        dels: set[GroundAtom] = set()
        updates: list[tuple[str, Fluent, float]] = []
        if action.effect is not None:
            self._collect(action.effect, s, b, adds, dels, updates)
        values: dict[Fluent, float] = {}
        for op, key, v in updates:
            old = values.get(key, s.values.get(key))
            if old is None and op != "assign":
                raise InputError(f"numeric fluent ({' '.join(key)}) has no value")
            values[key] = {"assign": v, "increase": (old or 0) + v, "decrease": (old or 0) - v,
                           "scale-up": (old or 0) * v, "scale-down": (old or 0) / v if v else float("nan")}[op]
        return adds, dels, values

    def _collect(self, e: Effect, s: State, b: Mapping[str, str], adds: set[GroundAtom], dels: set[GroundAtom],
                 updates: list[tuple[str, Fluent, float]]) -> None:
        if isinstance(e, Atom):
            adds.add(self.ground(e, b))
        elif isinstance(e, Not):
            assert isinstance(e.arg, Atom)
            dels.add(self.ground(e.arg, b))
        elif isinstance(e, AndEffect):
            for x in e.args:
                self._collect(x, s, b, adds, dels, updates)
        elif isinstance(e, When):
            if self.holds(e.cond, s, b):
                self._collect(e.effect, s, b, adds, dels, updates)
        elif isinstance(e, ForallEffect):
            for xb in self.bindings(e.vars, b):
                self._collect(e.effect, s, xb, adds, dels, updates)
        elif isinstance(e, NumericEffect):
            key = (e.fluent.name, *(b.get(t, t) if t.startswith("?") else t for t in e.fluent.args))
            updates.append((e.op, key, self.value(e.value, s, b)))


def substitute(f: Formula, b: Mapping[str, str]) -> Formula:
    """``f`` with the variables bound in ``b`` replaced by their objects (bound ones shadowed)."""
    if isinstance(f, Atom):
        return Atom(f.pred, tuple(b.get(t, t) if t.startswith("?") else t for t in f.args))
    if isinstance(f, Not):
        return Not(substitute(f.arg, b))
    if isinstance(f, (And, Or)):
        return type(f)(tuple(substitute(g, b) for g in f.args))
    if isinstance(f, Imply):
        return Imply(substitute(f.left, b), substitute(f.right, b))
    if isinstance(f, Quantified):
        inner = {k: v for k, v in b.items() if k not in {x.name for x in f.vars}}
        return Quantified(f.kind, f.vars, substitute(f.body, inner))
    return f
