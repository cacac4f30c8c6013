"""Delete-relaxed reachability: every fact and action instance reachable when deletes are ignored.

The exploration is a semi-naive fixpoint over the lifted actions: each layer joins an action's
positive precondition atoms with the facts found so far, at least one of them a fact new in the
previous layer, and checks the rest of the precondition on each binding. Conditions are
evaluated in the relaxation's sound over-approximation: a positive atom holds when it was
reached, a negated atom holds unless it is in ``:init`` and no action deletes its predicate,
numeric comparisons hold, equality is exact. So a fact this module does not reach is
unreachable in the real task too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

from domains.errors import EngineError
from planner.compile import strip_preferences
from planner.conditions import (
    Adder,
    adders_of,
    conjuncts,
    deleted_predicates,
    free_vars,
    positive_atoms,
    variants,
)
from planner.model import (
    Action,
    And,
    Atom,
    Compare,
    Domain,
    Formula,
    Imply,
    Not,
    Or,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    Typed,
)
from planner.world import World, substitute

GroundAtom = tuple[str, ...]  # (pred, arg1, ...)
Binding = Mapping[str, str]

#: Name prefix of the stand-in actions of derived-predicate rules.
RULE = ":derived "

#: Ground action instances explored before giving up (a grounding this large needs a real planner).
MAX_INSTANCES = 2_000_000


@dataclass
class _Schema:
    """An action prepared for the join: its positive atoms, the rest, its free parameters."""

    action: Action
    join: list[Atom]
    fixed: list[Formula]  # conditions whose truth does not depend on the facts reached
    growing: list[Formula]  # conditions that may become true as facts are reached
    free: list[Typed]  # parameters no join atom binds
    adds: list[Adder]
    watch: set[str]  # predicates whose new facts may make a growing condition true
    filters: tuple[tuple[Formula, frozenset[str]], ...] = ()  # fixed conditions with their variables
    lifted: tuple[Typed, ...] = ()  # existential variables lifted out of the precondition


@dataclass
class Relaxed:
    """The relaxed exploration of one task: facts with their first layer, action instances reached."""

    domain: Domain
    problem: Problem
    world: World
    init: frozenset[GroundAtom]
    deleted: frozenset[str]
    added: frozenset[str]
    layer: dict[GroundAtom, int] = field(default_factory=dict)
    achiever: dict[GroundAtom, tuple[str, tuple[str, ...]]] = field(default_factory=dict)
    fired: dict[str, set[tuple[str, ...]]] = field(default_factory=dict)
    _index: dict[tuple[str, int, str], list[GroundAtom]] = field(default_factory=dict, repr=False)
    _by_pred: dict[str, list[GroundAtom]] = field(default_factory=dict, repr=False)
    _pools: dict[tuple[str, ...], frozenset[str]] = field(default_factory=dict, repr=False)

    # ---------------------------------------------------------------- facts
    def reached(self, atom: GroundAtom) -> bool:
        """Whether the ground atom is reachable when deletes are ignored."""
        return atom in self.layer

    def _add(self, atom: GroundAtom) -> None:
        self._by_pred.setdefault(atom[0], []).append(atom)
        for i, v in enumerate(atom[1:]):
            self._index.setdefault((atom[0], i, v), []).append(atom)

    def candidates(self, a: Atom, b: Binding) -> list[GroundAtom]:
        """Reached facts of ``a``'s predicate, narrowed by one argument ``b`` (or a constant) fixes."""
        best: list[GroundAtom] | None = None
        for i, t in enumerate(a.args):
            v = b.get(t) if t.startswith("?") else t
            if v is not None:
                found = self._index.get((a.pred, i, v), [])
                if best is None or len(found) < len(best):
                    best = found
                if not best:
                    return []
        return self._by_pred.get(a.pred, []) if best is None else best

    def matches(self, a: Atom, b: Binding, allowed: Mapping[str, frozenset[str]]) -> Iterator[dict[str, str]]:
        """Extensions of ``b`` under which ``a`` is a reached fact (variables kept to ``allowed``)."""
        if a.pred == "=":
            yield from self._equal(a, b, allowed)
            return
        for fact in self.candidates(a, b):
            out = dict(b)
            for t, v in zip(a.args, fact[1:], strict=False):
                if t.startswith("?"):
                    have = out.get(t)
                    if have is None:
                        pool = allowed.get(t)
                        if pool is not None and v not in pool:
                            break
                        out[t] = v
                    elif have != v:
                        break
                elif t != v:
                    break
            else:
                if len(fact) == len(a.args) + 1:
                    yield out

    def _equal(self, a: Atom, b: Binding, allowed: Mapping[str, frozenset[str]]) -> Iterator[dict[str, str]]:
        x, y = (b.get(t, None) if t.startswith("?") else t for t in a.args)
        if x is not None and y is not None:
            if x == y:
                yield dict(b)
        elif x is not None or y is not None:
            value = x if x is not None else y
            assert value is not None
            var = a.args[1] if x is not None else a.args[0]
            if value in allowed.get(var, frozenset((value,))):
                yield {**b, var: value}

    # ---------------------------------------------------------------- truth in the relaxation
    def holds(self, f: Formula, b: Binding, neg: bool = False) -> bool:
        """Relaxed truth of ``f`` under ``b`` (``neg``: of its negation)."""
        if isinstance(f, Atom):
            g = (f.pred, *(b.get(t, t) if t.startswith("?") else t for t in f.args))
            if f.pred == "=":
                return (g[1] == g[2]) != neg
            if neg:
                return not (g in self.init and f.pred not in self.deleted)
            return g in self.layer
        if isinstance(f, Not):
            return self.holds(f.arg, b, not neg)
        if isinstance(f, And):
            test = any if neg else all
            return test(self.holds(g, b, neg) for g in f.args)
        if isinstance(f, Or):
            test = all if neg else any
            return test(self.holds(g, b, neg) for g in f.args)
        if isinstance(f, Imply):
            return self.holds(Or((Not(f.left), f.right)), b, neg)
        if isinstance(f, Quantified):
            universal = (f.kind == "forall") != neg
            if not universal and not neg:
                return self._exists(f.vars, f.body, b)
            test = all if universal else any
            return test(self.holds(f.body, x, neg) for x in self.world.bindings(f.vars, b))
        if isinstance(f, (Compare, Preference, Trajectory)):
            return True
        raise TypeError(f"not a formula: {f!r}")

    def _exists(self, vars_: tuple[Typed, ...], body: Formula, b: Binding) -> bool:
        """``exists vars: body`` by joining the body's atoms with the facts, not by enumeration."""
        inner = {k: v for k, v in b.items() if k not in {x.name for x in vars_}}
        parts = conjuncts(body)
        atoms = [c for c in parts if isinstance(c, Atom) and c.pred != "="]
        rest = [c for c in parts if not (isinstance(c, Atom) and c.pred != "=")]
        allowed = self.allowed(vars_)
        bound = {t for a in atoms for t in a.args}
        unbound = tuple(v for v in vars_ if v.name not in bound)
        for ext in join(self, atoms, inner, allowed):
            for x in self.world.bindings(unbound, ext) if unbound else iter((ext,)):
                if all(self.holds(c, x) for c in rest):
                    return True
        return False

    def possible(self, f: Formula, b: Binding, neg: bool = False) -> bool:
        """Whether ``f`` could ever hold under ``b``: relaxed truth with every changing atom true."""
        if isinstance(f, Atom):
            if f.pred != "=" and not neg and f.pred in self.added:
                return True
            return self.holds(f, b, neg)
        if isinstance(f, Not):
            return self.possible(f.arg, b, not neg)
        if isinstance(f, And):
            test = any if neg else all
            return test(self.possible(g, b, neg) for g in f.args)
        if isinstance(f, Or):
            test = all if neg else any
            return test(self.possible(g, b, neg) for g in f.args)
        if isinstance(f, Imply):
            return self.possible(Or((Not(f.left), f.right)), b, neg)
        if isinstance(f, Quantified):
            universal = (f.kind == "forall") != neg
            test = all if universal else any
            return test(self.possible(f.body, x, neg) for x in self.world.bindings(f.vars, b))
        return True

    def allowed(self, params: tuple[Typed, ...] | list[Typed]) -> dict[str, frozenset[str]]:
        """The objects each typed variable may take."""
        out = {}
        for p in params:
            if p.types not in self._pools:
                self._pools[p.types] = frozenset(self.world.objects_of(p.types))
            out[p.name] = self._pools[p.types]
        return out


#: Alternatives of an action's precondition explored as separate joins (more stay one condition).
def _schemas(action: Action) -> list[_Schema]:
    """One join per precondition variant (the precondition whole when it has too many)."""
    parts = variants(action.precondition)
    if parts is None:
        parts = [(tuple(conjuncts(action.precondition)), ())]
    adds = adders_of(action)
    return [_schema(action, conds, lifted, adds) for conds, lifted in parts]


def _schema(action: Action, conds: tuple[Formula, ...], lifted: tuple[Typed, ...], adds: list[Adder]) -> _Schema:
    joined: list[Atom] = []
    fixed: list[Formula] = []
    growing: list[Formula] = []
    for c in conds:
        if isinstance(c, Atom) and c.pred != "=":
            joined.append(c)
        elif any(True for _ in positive_atoms(c)):
            growing.append(c)
        else:
            fixed.append(c)
    bound = {t for a in joined for t in a.args if t.startswith("?")}
    free = [p for p in (*action.params, *lifted) if p.name not in bound]
    watch = {a.pred for c in growing for a in positive_atoms(c)}
    filters = tuple((c, free_vars(c)) for c in fixed)
    return _Schema(action, joined, fixed, growing, free, adds, watch, filters, lifted)


class _Explorer:
    def __init__(self, r: Relaxed) -> None:
        self.r = r
        self.schemas = [s for a in r.domain.actions for s in _schemas(a)]
        self.allowed = [r.allowed((*s.action.params, *s.lifted)) for s in self.schemas]
        self.pending: list[dict[tuple[str, ...], dict[str, str]]] = [{} for _ in self.schemas]
        for a in r.domain.actions:
            r.fired[a.name] = set()
        self.pending_effects: list[tuple[Adder, dict[str, str]]] = []
        self.count = 0
        self.new: list[GroundAtom] = []
        self.depth = 0

    def reach(self, atom: GroundAtom, how: tuple[str, tuple[str, ...]] | None) -> None:
        if atom not in self.r.layer:
            self.r.layer[atom] = self.depth
            if how is not None:
                self.r.achiever[atom] = how
            self.new.append(atom)

    def run(self) -> None:
        for atom in sorted(self.r.init):
            self.reach(atom, None)
        delta = self._commit()
        first = True
        while delta or first:
            self.depth += 1
            by_pred: dict[str, list[GroundAtom]] = {}
            for a in delta:
                by_pred.setdefault(a[0], []).append(a)
            for k in range(len(self.schemas)):
                self._explore(k, by_pred, first)
            if delta:
                self._retry(set(by_pred))
            first = False
            delta = self._commit()

    def _commit(self) -> list[GroundAtom]:
        out, self.new = self.new, []
        for a in out:
            self.r._add(a)
        return out

    def _explore(self, k: int, delta: dict[str, list[GroundAtom]], first: bool) -> None:
        s, allowed = self.schemas[k], self.allowed[k]
        if not s.join:
            if first:
                for fb in self._free(s, {}):
                    self._try(k, fb)
            return
        for i, atom in enumerate(s.join):
            for fact in delta.get(atom.pred, ()):
                b = _unify(atom, fact, {}, allowed)
                if b is None:
                    continue
                rest = s.join[:i] + s.join[i + 1:]
                for full in join(self.r, rest, b, allowed, s.filters):
                    for fb in self._free(s, full):
                        self._try(k, fb)

    def _free(self, s: _Schema, b: dict[str, str]) -> Iterator[dict[str, str]]:
        if not s.free:
            yield b
            return
        yield from self.r.world.bindings(tuple(s.free), b)

    def _try(self, k: int, b: dict[str, str]) -> None:
        s = self.schemas[k]
        args = tuple(b[p.name] for p in s.action.params)
        if args in self.r.fired[s.action.name]:
            return
        key = args + tuple(b[v.name] for v in s.lifted)
        if key in self.pending[k]:
            return
        if not all(self.r.holds(c, b) for c in s.fixed):
            return
        if not all(self.r.holds(c, b) for c in s.growing):
            if all(self.r.possible(c, b) for c in s.growing):
                self.pending[k][key] = b
            return
        self._fire(s, args, b)

    def _fire(self, s: _Schema, args: tuple[str, ...], b: dict[str, str]) -> None:
        self.r.fired[s.action.name].add(args)
        self.count += 1
        if self.count > MAX_INSTANCES:
            raise EngineError(f"relaxed exploration stopped after {MAX_INSTANCES} ground actions (task too large)")
        for add in s.adds:
            self._effect(add, b)

    def _effect(self, add: Adder, b: dict[str, str]) -> None:
        for xb in self.r.world.bindings(add.variables, b) if add.variables else iter((b,)):
            if all(self.r.holds(c, xb) for c in add.conditions):
                atom = (add.atom.pred, *(xb.get(t, t) if t.startswith("?") else t for t in add.atom.args))
                self.reach(atom, (add.action.name, tuple(b[p.name] for p in add.action.params)))
            elif add.conditions:
                self.pending_effects.append((add, dict(xb)))

    def _retry(self, delta: set[str]) -> None:
        """Bindings and conditional effects whose growing conditions may hold now."""
        for s, waiting in zip(self.schemas, self.pending, strict=True):
            if not waiting or not (s.watch & delta):
                continue
            fired = self.r.fired[s.action.name]
            for key, b in list(waiting.items()):
                args = key[: len(s.action.params)]
                if args in fired:
                    del waiting[key]
                elif all(self.r.holds(c, b) for c in s.growing):
                    del waiting[key]
                    self._fire(s, args, b)
        still: list[tuple[Adder, dict[str, str]]] = []
        for add, xb in self.pending_effects:
            if all(self.r.holds(c, xb) for c in add.conditions):
                atom = (add.atom.pred, *(xb.get(t, t) if t.startswith("?") else t for t in add.atom.args))
                self.reach(atom, (add.action.name, tuple(xb[p.name] for p in add.action.params)))
            else:
                still.append((add, xb))
        self.pending_effects = still


Filter = tuple[Formula, frozenset[str]]


def join(r: Relaxed, atoms: list[Atom], b: Binding, allowed: Mapping[str, frozenset[str]],
         filters: tuple[Filter, ...] = ()) -> Iterator[dict[str, str]]:
    """Extensions of ``b`` under which every atom is a reached fact (fewest candidates first).

    Each filter (a condition and its variables) is checked as soon as its variables are bound,
    so inequalities such as ``(not (= ?h1 ?h2))`` prune the join early.
    """
    if not atoms:
        yield dict(b)
        return
    k = min(range(len(atoms)), key=lambda j: len(r.candidates(atoms[j], b))) if len(atoms) > 1 else 0
    rest = atoms[:k] + atoms[k + 1:]
    for ext in r.matches(atoms[k], b, allowed):
        ok = True
        for cond, vars_ in filters:
            if vars_ <= ext.keys() and not vars_ <= b.keys() and not r.holds(cond, ext):
                ok = False
                break
        if ok:
            yield from join(r, rest, ext, allowed, filters)


def _unify(a: Atom, fact: GroundAtom, b: dict[str, str], allowed: Mapping[str, frozenset[str]]
           ) -> dict[str, str] | None:
    if len(fact) != len(a.args) + 1:
        return None
    out = dict(b)
    for t, v in zip(a.args, fact[1:], strict=True):
        if t.startswith("?"):
            if out.setdefault(t, v) != v:
                return None
            pool = allowed.get(t)
            if pool is not None and v not in pool:
                return None
        elif t != v:
            return None
    return out


def explore(domain: Domain, problem: Problem) -> Relaxed:
    """The delete relaxation of the hard part of (domain, problem), explored to its fixpoint."""
    d, p = strip_preferences(domain, problem)
    # a derived-predicate rule acts as an action that adds its head when its body holds
    rules = tuple(Action(f"{RULE}{r.pred}", r.params, r.body, Atom(r.pred, tuple(x.name for x in r.params)), r.pos)
                  for r in getattr(d, "derived", ()))
    d = dataclasses.replace(d, actions=d.actions + rules)
    deleted: set[str] = set()
    for a in d.actions:
        deleted_predicates(a.effect, deleted)
    added = {add.atom.pred for a in d.actions for add in adders_of(a)}
    init = frozenset((f.pred, *f.args) for f in p.init if isinstance(f, Atom))
    r = Relaxed(d, p, World(d, p), init, frozenset(deleted), frozenset(added))
    _Explorer(r).run()
    return r


def ground_goals(r: Relaxed) -> list[Formula]:
    """The hard goal's conjuncts, top-level ``forall`` expanded over the objects."""
    out: list[Formula] = []

    def walk(f: Formula, b: dict[str, str]) -> None:
        if isinstance(f, And):
            for g in f.args:
                walk(g, b)
        elif isinstance(f, Quantified) and f.kind == "forall":
            for x in r.world.bindings(f.vars, b):
                walk(f.body, x)
        else:
            out.append(substitute(f, b) if b else f)

    if r.problem.goal is not None:
        walk(r.problem.goal, {})
    return out


__all__ = ["Binding", "GroundAtom", "Relaxed", "explore", "ground_goals", "join"]
