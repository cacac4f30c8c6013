"""Derived predicates (PDDL 2.2 axioms): stratification and the derived atoms of a state.

A state's derived atoms are the least fixpoint of the rules, stratum by stratum (a negated
derived atom only ever refers to a lower stratum), as in VAL. To compute it quickly on every
state of a plan, each rule body is put in negation normal form and split into conjunctive
rules: a disjunction inside a conjunction, and a universally quantified part (through its
negation), become auxiliary derived predicates over their free variables, as Fast Downward's
translator does; existential variables become rule variables. The conjunctive rules are
grounded once against the static facts (predicates no action changes), and a state's fixpoint
is then one pass over the ground rules with a counter of unmet conditions per rule.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from domains.errors import UnsupportedFeature
from planner.model import (
    And,
    AndEffect,
    Atom,
    Derived,
    Domain,
    Effect,
    ForallEffect,
    Formula,
    Imply,
    Not,
    Or,
    Quantified,
    Typed,
    When,
    nnf,
)

if TYPE_CHECKING:
    from planner.world import World

GroundAtom = tuple[str, ...]
MAX_GROUND_RULES = 2_000_000


# ---------------------------------------------------------------- dependencies and strata
def _polar_atoms(f: Formula, negative: bool, out: list[tuple[Atom, bool]]) -> None:
    """Every atom of ``f`` with whether it occurs negatively (``imply``'s left side counts so)."""
    if isinstance(f, Atom):
        out.append((f, negative))
    elif isinstance(f, Not):
        _polar_atoms(f.arg, not negative, out)
    elif isinstance(f, (And, Or)):
        for g in f.args:
            _polar_atoms(g, negative, out)
    elif isinstance(f, Imply):
        _polar_atoms(f.left, not negative, out)
        _polar_atoms(f.right, negative, out)
    elif isinstance(f, Quantified):
        _polar_atoms(f.body, negative, out)


def strata(rules: tuple[Derived, ...]) -> tuple[dict[str, int], Derived | None]:
    """Stratum of each derived predicate, and a rule through which negation is cyclic (or None).

    stratum(head) >= stratum(p) for a derived p in its body, > when p occurs negatively.
    """
    heads = {r.pred for r in rules}
    level = dict.fromkeys(heads, 0)
    edges: list[tuple[Derived, str, bool]] = []
    for r in rules:
        found: list[tuple[Atom, bool]] = []
        _polar_atoms(r.body, False, found)
        edges += [(r, a.pred, neg) for a, neg in found if a.pred in heads]
    for _ in range(len(heads) + 1):
        changed = False
        for r, dep, neg in edges:
            need = level[dep] + (1 if neg else 0)
            if level[r.pred] < need:
                level[r.pred] = need
                changed = True
                if need > len(heads):
                    return level, r
        if not changed:
            return level, None
    return level, next((r for r, _, neg in edges if neg), rules[0])


# ---------------------------------------------------------------- conjunctive rules
@dataclass(frozen=True)
class _Rule:
    """``head(args) <- pos ∧ ¬neg ∧ equalities`` over the typed ``vars``."""

    head: str
    args: tuple[str, ...]
    vars: tuple[Typed, ...]
    pos: tuple[Atom, ...]
    neg: tuple[Atom, ...]


def _check_body(f: Formula) -> None:
    """Raise for what a derived predicate's body (in NNF) may not hold: only literals of atoms,
    ``and``, ``or`` and the quantifiers."""
    if isinstance(f, Not) and isinstance(f.arg, Atom) or isinstance(f, Atom):
        return
    if isinstance(f, (And, Or)):
        for g in f.args:
            _check_body(g)
        return
    if isinstance(f, Quantified):
        _check_body(f.body)
        return
    node = f.arg if isinstance(f, Not) else f
    raise UnsupportedFeature(f"'{type(node).__name__.lower()}' is not supported in a derived predicate's body")


def _free(f: Formula, bound: frozenset[str] = frozenset()) -> list[str]:
    """Free variables of ``f`` in order of appearance."""
    out: list[str] = []

    def walk(g: Formula, b: frozenset[str]) -> None:
        if isinstance(g, Atom):
            out.extend(t for t in g.args if t.startswith("?") and t not in b and t not in out)
        elif isinstance(g, Not):
            walk(g.arg, b)
        elif isinstance(g, (And, Or)):
            for x in g.args:
                walk(x, b)
        elif isinstance(g, Quantified):
            walk(g.body, b | {v.name for v in g.vars})

    walk(f, bound)
    return out


class _Splitter:
    """Rules -> conjunctive rules, adding auxiliary predicates ``pad-aux-N``."""

    def __init__(self) -> None:
        self.rules: list[_Rule] = []
        self.count = 0

    def rule(self, head: str, params: tuple[Typed, ...], body: Formula) -> None:
        scope = {p.name: p for p in params}
        body = nnf(body)
        _check_body(body)
        for vars_, pos, neg in self.conjuncts(body, scope):
            self.rules.append(_Rule(head, tuple(p.name for p in params), tuple(params) + tuple(vars_),
                                    tuple(pos), tuple(neg)))

    def aux(self, body: Formula, scope: dict[str, Typed],
            parts: list[tuple[list[Typed], list[Atom], list[Atom]]] | None = None) -> Atom:
        """A new derived predicate over the free variables of ``body`` (in NNF; ``parts``: its conjuncts)."""
        self.count += 1
        name = f"pad-aux-{self.count}"
        params = tuple(scope[v] for v in _free(body) if v in scope)
        for vars_, pos, neg in parts if parts is not None else self.conjuncts(body, scope):
            self.rules.append(_Rule(name, tuple(p.name for p in params), params + tuple(vars_), tuple(pos),
                                    tuple(neg)))
        return Atom(name, tuple(p.name for p in params))

    def conjuncts(self, f: Formula, scope: dict[str, Typed]) -> list[tuple[list[Typed], list[Atom], list[Atom]]]:
        """One (extra variables, positive literals, negative literals) per conjunctive rule."""
        if isinstance(f, Atom):
            return [([], [f], [])]
        if isinstance(f, Not):
            assert isinstance(f.arg, Atom)
            return [([], [], [f.arg])]
        if isinstance(f, Or):
            return [c for g in f.args for c in self.conjuncts(g, scope)]
        if isinstance(f, Quantified) and f.kind == "exists":
            fresh = {v.name: f"{v.name}-{self.count}-{i}" for i, v in enumerate(f.vars)}
            self.count += 1
            from planner.world import substitute

            vars_ = [Typed(fresh[v.name], v.types) for v in f.vars]
            inner = dict(scope, **{v.name: v for v in vars_})
            return [(vars_ + v, p, n) for v, p, n in self.conjuncts(substitute(f.body, fresh), inner)]
        if isinstance(f, Quantified):  # forall x: φ  ==  not exists x: not φ
            return [([], [], [self.aux(nnf(Quantified("exists", f.vars, nnf(f.body, True))), scope)])]
        assert isinstance(f, And)
        out: list[tuple[list[Typed], list[Atom], list[Atom]]] = [([], [], [])]
        for g in f.args:
            parts = self.conjuncts(g, scope)
            if len(parts) > 1:  # a disjunction (maybe under an existential) inside a conjunction
                parts = [([], [self.aux(g, scope, parts)], [])]
            vs, ps, ns = parts[0]
            out = [(v + vs, p + ps, n + ns) for v, p, n in out]
            for v in vs:
                scope = dict(scope, **{v.name: v})
        return out


# ---------------------------------------------------------------- grounding
def changed_predicates(domain: Domain) -> set[str]:
    """Predicates some action adds or deletes."""
    out: set[str] = set()

    def walk(e: Effect | None) -> None:
        if isinstance(e, Atom):
            out.add(e.pred)
        elif isinstance(e, Not) and isinstance(e.arg, Atom):
            out.add(e.arg.pred)
        elif isinstance(e, AndEffect):
            for x in e.args:
                walk(x)
        elif isinstance(e, (When, ForallEffect)):
            walk(e.effect)

    for a in domain.actions:
        walk(a.effect)
    return out


def _spec(a: Atom) -> tuple[str, tuple[tuple[str, bool], ...]]:
    """An atom as (predicate, ((term, is-variable), ...)) for fast grounding."""
    return a.pred, tuple((x, x.startswith("?")) for x in a.args)


def _ground(spec: tuple[str, tuple[tuple[str, bool], ...]], b: Mapping[str, str]) -> GroundAtom:
    return (spec[0], *[b[x] if var else x for x, var in spec[1]])


def _grounder(pred: str, args: tuple[str, ...]) -> Callable[[Mapping[str, str]], GroundAtom]:
    """A function binding -> ground atom, compiled once per literal (rules are ground by the
    ten thousand: one call instead of a loop over the arguments each time)."""
    parts = ", ".join([repr(pred)] + [f"b[{a!r}]" if a.startswith("?") else repr(a) for a in args])
    return eval(f"lambda b: ({parts},)")  # noqa: S307 - built from names the reader checked


class _Facts:
    """The static facts, indexed on demand by the argument positions a join knows."""

    def __init__(self, true: frozenset[GroundAtom]) -> None:
        self.by_pred: dict[str, list[GroundAtom]] = {}
        for g in true:
            self.by_pred.setdefault(g[0], []).append(g)
        self.index: dict[tuple[str, tuple[int, ...]], dict[tuple[str, ...], list[GroundAtom]]] = {}

    def matching(self, pred: str, known: tuple[int, ...], values: tuple[str, ...]) -> list[GroundAtom]:
        """Facts of ``pred`` whose arguments at positions ``known`` (1-based) are ``values``."""
        if not known:
            return self.by_pred.get(pred, [])
        key = (pred, known)
        table = self.index.get(key)
        if table is None:
            table = self.index[key] = {}
            for g in self.by_pred.get(pred, ()):
                table.setdefault(tuple(g[i] for i in known), []).append(g)
        return table.get(values, [])


def _bindings(rule: _Rule, world: World, facts: _Facts, static: set[str]) -> list[dict[str, str]]:
    """Bindings of the rule's variables meeting its static literals and (in)equalities.

    The static atoms are joined first (the one with most known arguments next, through an
    index), then the remaining variables range over their types, each (in)equality and negated
    static atom tested as soon as its variables are bound.
    """
    domains = {v.name: world.objects_of(v.types) for v in rule.vars}
    allowed = {k: set(v) for k, v in domains.items()}
    atoms = [a for a in rule.pos if a.pred in static and a.pred != "="]
    checks = [(_spec(a), {x for x in a.args if x.startswith("?")}, True) for a in rule.pos if a.pred == "="]
    checks += [(_spec(a), {x for x in a.args if x.startswith("?")}, False) for a in rule.neg
               if a.pred in static or a.pred == "="]
    true = world.static_true

    def holds(check: tuple[tuple[str, tuple[tuple[str, bool], ...]], set[str], bool], b: Mapping[str, str]) -> bool:
        spec, _, positive = check
        g = _ground(spec, b)
        return (g[1] == g[2] if spec[0] == "=" else g in true) == positive

    if not all(holds(c, {}) for c in checks if not c[1]):
        return []
    partial: list[dict[str, str]] = [{}]
    todo = list(atoms)
    while todo and partial:
        before = set(partial[0])
        k = max(range(len(todo)), key=lambda i: sum(1 for x in todo[i].args if not x.startswith("?") or x in before))
        atom = todo.pop(k)
        known = tuple(i for i, x in enumerate(atom.args, 1) if not x.startswith("?") or x in before)
        fresh = [(i, x) for i, x in enumerate(atom.args, 1) if x.startswith("?") and x not in before]
        after = before | {x for _, x in fresh}
        due = [c for c in checks if c[1] and c[1] <= after and not c[1] <= before]
        grown: list[dict[str, str]] = []
        for b in partial:
            values = tuple(b[x] if x.startswith("?") else x for i, x in enumerate(atom.args, 1) if i in known)
            for fact in facts.matching(atom.pred, known, values):
                nb = dict(b)
                good = True
                for i, x in fresh:
                    value = fact[i]
                    if nb.setdefault(x, value) != value or value not in allowed[x]:
                        good = False
                        break
                if good and all(holds(c, nb) for c in due):
                    grown.append(nb)
        partial = grown
    if not partial:
        return []
    bound = set(partial[0])
    for v in (v.name for v in rule.vars):
        if v in bound:
            continue
        due = [c for c in checks if c[1] and v in c[1] and c[1] <= bound | {v}]
        bound.add(v)
        grown = []
        for b in partial:
            for value in domains[v]:
                nb = dict(b)
                nb[v] = value
                if all(holds(c, nb) for c in due):
                    grown.append(nb)
        partial = grown
        if len(partial) > MAX_GROUND_RULES:
            raise UnsupportedFeature(f"the derived predicates have more than {MAX_GROUND_RULES} ground rules")
    return partial


class Deriver:
    """The derived atoms of states of one task (rules ground once, fixpoint per state).

    Atoms get integer ids (0 is always true, 1 always false, to pad rules to one width); a
    stratum's fixpoint repeats "every rule whose positive conditions hold and negative ones do
    not adds its head" on arrays until nothing changes (as many rounds as the longest chain).
    """

    def __init__(self, world: World) -> None:
        import numpy as np

        domain = world.domain
        splitter = _Splitter()
        for rule in domain.derived:
            splitter.rule(rule.pred, rule.params, rule.body)
        heads = {c.head for c in splitter.rules}
        self.aux = heads - {rule.pred for rule in domain.derived}
        level, cyclic = strata(tuple(Derived(c.head, c.vars, And((*c.pos, *(Not(a) for a in c.neg))))
                                     for c in splitter.rules))
        if cyclic is not None:
            raise UnsupportedFeature(f"derived predicate '{cyclic.pred}' depends on its own negation")
        static = ({p.name for p in domain.predicates} - changed_predicates(domain) - heads) | {"="}
        facts = _Facts(world.static_true)
        self.ids: dict[GroundAtom, int] = {}
        self.atoms: list[GroundAtom] = [("pad-true",), ("pad-false",)]
        layers: list[list[tuple[int, list[int], list[int]]]] = [[] for _ in range(max(level.values(), default=0) + 1)]
        total = 0
        ids, atoms = self.ids, self.atoms
        for r in splitter.rules:
            pos_g = [_grounder(a.pred, a.args) for a in r.pos if a.pred not in static]
            neg_g = [_grounder(a.pred, a.args) for a in r.neg if a.pred not in static]
            head_g = _grounder(r.head, r.args)
            layer = layers[level[r.head]]
            for b in _bindings(r, world, facts, static):
                row: list[list[int]] = [[], []]
                for out, makers in ((row[0], pos_g), (row[1], neg_g)):
                    for make in makers:
                        g = make(b)
                        i = ids.get(g)
                        if i is None:
                            i = ids[g] = len(atoms)
                            atoms.append(g)
                        out.append(i)
                layer.append((self._id(head_g(b)), row[0], row[1]))
                total += 1
                if total > MAX_GROUND_RULES:
                    raise UnsupportedFeature(f"the derived predicates have more than {MAX_GROUND_RULES} ground rules")
        self.layers = []
        for layer in layers:
            if not layer:
                continue
            width_p = max(1, max(len(p) for _, p, _ in layer))
            width_n = max(1, max(len(n) for _, _, n in layer))
            heads_a = np.array([h for h, _, _ in layer], dtype=np.int64)
            pos_a = np.array([p + [0] * (width_p - len(p)) for _, p, _ in layer], dtype=np.int64)
            neg_a = np.array([n + [1] * (width_n - len(n)) for _, _, n in layer], dtype=np.int64)
            self.layers.append((heads_a, pos_a, neg_a))
        derived = np.zeros(len(self.atoms), dtype=bool)
        for i, a in enumerate(self.atoms):
            derived[i] = a[0] in heads and a[0] not in self.aux
        self.derived_ids = derived

    def _id(self, atom: GroundAtom) -> int:
        i = self.ids.get(atom)
        if i is None:
            i = self.ids[atom] = len(self.atoms)
            self.atoms.append(atom)
        return i

    def closure(self, basic: frozenset[GroundAtom]) -> frozenset[GroundAtom]:
        """``basic`` plus every derived atom it implies (auxiliary ones left out)."""
        import numpy as np

        true = np.zeros(len(self.atoms), dtype=bool)
        true[0] = True
        ids = self.ids
        known = [ids[a] for a in basic if a in ids]
        true[known] = True
        for heads, pos, neg in self.layers:
            blocked = true[neg].any(axis=1)
            while True:
                fire = heads[true[pos].all(axis=1) & ~blocked]
                if true[fire].all():
                    break
                true[fire] = True
        new = np.flatnonzero(true & self.derived_ids)
        return basic | frozenset(self.atoms[i] for i in new)
