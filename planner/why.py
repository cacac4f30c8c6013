"""Why a condition can never be true in the delete relaxation, as a chain in the user's names.

Given the relaxed exploration of a task (planner.reach), a condition that is never reached is
explained by the actions that could add it and, for each, the first precondition that stops
it: a static fact missing from ``:init``, a parameter type without objects, a negated fact
that always holds, another unreachable fact (followed further), or preconditions that each
hold but never together.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from planner.conditions import Adder, adders_of, conjuncts, free_vars, variants
from planner.model import Action, And, Atom, Formula, Not, Or, Quantified, Typed
from planner.reach import Binding, Relaxed, join

#: Chains stop after this many links (deeper causes are rarely the user's mistake).
MAX_DEPTH = 6
#: Reasons built for one explanation before the rest are cut short.
MAX_NODES = 400
#: Bindings followed when tracing preconditions that hold apart but never together.
MAX_BINDINGS = 20_000


@dataclass(frozen=True)
class Reason:
    """Why ``text`` (a condition in the user's names) is never true.

    ``kind``: missing (a static fact not in :init), no-object (a parameter type with no
    objects), negated (a negated fact that always holds), unreachable (every action that adds
    it is blocked: see ``via``), no-adder (no action adds it with these arguments), conflict
    (true only where other preconditions are false: see ``parts``), cycle (needed to reach
    itself), above (explained earlier in the report), never (any other condition), cut (the
    chain was cut short).
    """

    text: str
    kind: str
    detail: str
    via: tuple[Via, ...] = ()
    parts: tuple[Reason, ...] = ()

    def to_json(self) -> dict[str, object]:
        """The reason as a JSON object (``via`` and ``parts`` recursively)."""
        out: dict[str, object] = {"condition": self.text, "kind": self.kind, "detail": self.detail}
        if self.via:
            out["via"] = [v.to_json() for v in self.via]
        if self.parts:
            out["parts"] = [p.to_json() for p in self.parts]
        return out

    def lines(self, indent: int = 0) -> list[str]:
        """The chain as indented text lines."""
        pad = "  " * indent
        out = [f"{pad}{self.text} {self.detail}"]
        for v in self.via:
            if v.blocked_by is None:
                out.append(f"{pad}  {v.action} applies when deletes are ignored")
            else:
                out.append(f"{pad}  {v.action} needs")
                out += v.blocked_by.lines(indent + 2)
        for p in self.parts:
            out += p.lines(indent + 1)
        return out


@dataclass(frozen=True)
class Via:
    """An action instance that could add a condition and what blocks it (None: nothing)."""

    action: str
    blocked_by: Reason | None

    def to_json(self) -> dict[str, object]:
        """The link as a JSON object."""
        return {"action": self.action, "blocked_by": self.blocked_by.to_json() if self.blocked_by else None}


def text(f: Formula, b: Binding | None = None) -> str:
    """A condition as one line of PDDL, ``b``'s variables replaced by their objects."""
    from planner.fmt import format_tree
    from planner.world import substitute
    from planner.writer import formula_node

    g = substitute(f, b) if b else f
    if isinstance(g, Atom):
        return "(" + " ".join((g.pred, *g.args)) + ")"
    return " ".join(line.strip() for line in format_tree((formula_node(g),)).splitlines())


def action_text(action: Action, b: Binding) -> str:
    """``(name arg ...)`` with the bound parameters replaced by objects (derived rules as written)."""
    from planner.reach import RULE

    if action.name.startswith(RULE):
        head = " ".join((action.name[len(RULE):], *(b.get(p.name, p.name) for p in action.params)))
        return f"(:derived ({head}) ...)"
    return "(" + " ".join((action.name, *(b.get(p.name, p.name) for p in action.params))) + ")"


class Why:
    """Builds reasons over one relaxed exploration."""

    def __init__(self, relaxed: Relaxed, *, max_depth: int = MAX_DEPTH) -> None:
        self.r = relaxed
        self.max_depth = max_depth
        self.nodes = 0
        self.done: set[tuple[str, ...]] = set()  # patterns explained already
        self.adders: dict[str, list[Adder]] = {}
        for a in relaxed.domain.actions:
            for add in adders_of(a):
                self.adders.setdefault(add.atom.pred, []).append(add)

    # ---------------------------------------------------------------- conditions
    def condition(self, f: Formula, b: Binding, depth: int, stack: frozenset[tuple[str, ...]],
                  pools: Mapping[str, frozenset[str]] | None = None) -> Reason:
        """Why ``f`` (never true under ``b``) is never true."""
        self.nodes += 1
        shown = text(f, b)
        if isinstance(f, Atom) and f.pred == "=":
            return Reason(shown, "never", "is never true for these arguments")
        if isinstance(f, Atom):
            return self.atom(f, b, depth, stack)
        if isinstance(f, Not) and isinstance(f.arg, Atom) and f.arg.pred != "=":
            fact = text(f.arg, b)
            return Reason(shown, "negated", f"is never true: {fact} is in :init and no action deletes it")
        if isinstance(f, Or):
            parts = tuple(self.condition(g, b, depth, stack, pools) for g in f.args)
            return Reason(shown, "never", "is never true: none of its alternatives can hold", parts=parts)
        if isinstance(f, (And, Quantified)) and (not isinstance(f, Quantified) or f.kind == "exists"):
            inner = conjuncts(f.body if isinstance(f, Quantified) else f)
            extra = f.vars if isinstance(f, Quantified) else ()
            allowed = {**(pools or {}), **self.r.allowed(extra)}
            why = self.first_blocker(inner, dict(b), allowed, depth, stack)
            parts = (why,) if why is not None else ()
            return Reason(shown, "never", "is never true", parts=parts)
        return Reason(shown, "never", "is never true")

    def atom(self, a: Atom, b: Binding, depth: int, stack: frozenset[tuple[str, ...]]) -> Reason:
        """Why the atom pattern ``a`` (never reached under ``b``) is never true."""
        shown = text(a, b)
        ground = all(not t.startswith("?") or t in b for t in a.args)
        key = (a.pred, *(b.get(t, "?") if t.startswith("?") else t for t in a.args))
        if a.pred not in self.r.added:
            where = "is not in :init" if ground else "has no fact in :init"
            return Reason(shown, "missing", f"{where}, and no action adds '{a.pred}'")
        if any(_overlap(key, k) for k in stack):
            return Reason(shown, "cycle", "is never true: reaching it needs what it is needed for")
        if key in self.done:
            return Reason(shown, "above", "is never true (see above)")
        if depth >= self.max_depth or self.nodes > MAX_NODES:
            return Reason(shown, "cut", "is never true")
        self.done.add(key)
        vias: list[Via] = []
        for add in self.adders.get(a.pred, []):
            b0 = _unify_effect(add, a, b, self.r)
            if b0 is None:
                continue
            blocker = self.action(add.action, b0, add.conditions, depth + 1, stack | {key},
                                  add.variables)
            vias.append(Via(action_text(add.action, b0), blocker))
        if not vias:
            return Reason(shown, "no-adder", f"is never true: actions add '{a.pred}', never with these arguments")
        where = "is not in :init, and" if ground else "is never true;"
        return Reason(shown, "unreachable", f"{where} it is added only by", via=tuple(vias))

    # ---------------------------------------------------------------- actions
    def action(self, action: Action, b0: Binding, extra: tuple[Formula, ...] = (), depth: int = 0,
               stack: frozenset[tuple[str, ...]] = frozenset(), variables: tuple[Typed, ...] = ()) -> Reason | None:
        """The first precondition that keeps ``action`` (under ``b0``) from ever applying; None if none."""
        pools = self.r.allowed((*action.params, *variables))
        for p in (*action.params, *variables):
            if p.name not in b0 and not pools[p.name]:
                kind = " or ".join(p.types)
                return Reason(f"{p.name} - {kind}", "no-object", f"has no value: there is no object of type '{kind}'")
        conds = conjuncts(action.precondition) + list(extra)
        return self.first_blocker(conds, dict(b0), pools, depth, stack)

    def first_blocker(self, conds: list[Formula], b0: dict[str, str], pools: Mapping[str, frozenset[str]],
                      depth: int, stack: frozenset[tuple[str, ...]]) -> Reason | None:
        """The first condition never true on its own, else the first never true with those before it."""
        for c in conds:
            if not self.solutions([c], b0, pools, 1):
                return self.condition(c, b0, depth, stack, pools)
        binds: list[dict[str, str]] = [b0]
        for i, c in enumerate(conds):
            nxt: list[dict[str, str]] = []
            for bi in binds:
                nxt += self.solutions([c], bi, pools, MAX_BINDINGS - len(nxt))
                if len(nxt) >= MAX_BINDINGS:
                    return Reason(text(c, b0), "conflict", "never holds together with the preconditions before it "
                                  "(too many combinations to trace further)")
            if not nxt:
                return self.conflict(conds[:i], c, b0, pools, depth, stack)
            binds = nxt
        return None

    def conflict(self, before: list[Formula], c: Formula, b0: dict[str, str], pools: Mapping[str, frozenset[str]],
                 depth: int, stack: frozenset[tuple[str, ...]]) -> Reason:
        """``c`` holds on its own but never with ``before``: for a few of its instances, which one fails."""
        shared = free_vars(c) - b0.keys()
        related = [p for p in before if free_vars(p) & shared] or before
        parts: list[Reason] = []
        seen: set[str] = set()
        for bi in self.solutions([c], b0, pools, 3):
            for p in related:
                if not self.solutions([p], bi, pools, 1):
                    reason = self.condition(p, bi, depth, stack, pools)
                    if reason.text not in seen:
                        seen.add(reason.text)
                        parts.append(reason)
                    break
        names = ", ".join(text(p, b0) for p in related)
        return Reason(text(c, b0), "conflict", f"never holds together with {names}", parts=tuple(parts))

    def solutions(self, conds: list[Formula], b: Binding, pools: Mapping[str, frozenset[str]],
                  limit: int) -> list[dict[str, str]]:
        """Up to ``limit`` extensions of ``b`` under which every condition holds in the relaxation."""
        out: list[dict[str, str]] = []
        if limit <= 0:
            return out
        parts = variants(And(tuple(conds)))
        for lits, lifted in parts if parts is not None else [(tuple(conds), ())]:
            allowed = {**pools, **self.r.allowed(lifted)}
            atoms = [x for x in lits if isinstance(x, Atom) and x.pred != "="]
            rest = [x for x in lits if not (isinstance(x, Atom) and x.pred != "=")]
            filters = tuple((x, free_vars(x)) for x in rest)
            for ext in join(self.r, atoms, b, allowed, filters):
                open_vars = tuple(Typed(v, ()) for v in sorted(set().union(*(free_vars(x) for x in rest)) - ext.keys()))
                for full in self._complete(open_vars, ext, allowed):
                    if all(self.r.holds(x, full) for x in rest):
                        out.append({k: v for k, v in full.items() if "~" not in k})
                        if len(out) >= limit:
                            return out
        return out

    def _complete(self, open_vars: tuple[Typed, ...], b: dict[str, str], allowed: Mapping[str, frozenset[str]]
                  ) -> list[dict[str, str]]:
        out = [b]
        for v in open_vars:
            pool = sorted(allowed.get(v.name, self.r.world.object_types))
            out = [{**x, v.name: o} for x in out for o in pool]
            if len(out) > MAX_BINDINGS:
                return out[:MAX_BINDINGS]
        return out


def _overlap(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    """Whether two atom patterns ('?' for any object) share an instance."""
    return len(a) == len(b) and a[0] == b[0] and all(x == y or "?" in (x, y) for x, y in zip(a[1:], b[1:], strict=True))


def _unify_effect(add: Adder, a: Atom, b: Binding, r: Relaxed) -> dict[str, str] | None:
    """Binding of the action's parameters under which ``add`` adds an instance of ``a`` under ``b``."""
    if len(add.atom.args) != len(a.args):
        return None
    pools = r.allowed((*add.action.params, *add.variables))
    out: dict[str, str] = {}
    for e, t in zip(add.atom.args, a.args, strict=True):
        v = b.get(t) if t.startswith("?") else t
        if v is None:
            continue
        if e.startswith("?"):
            if out.setdefault(e, v) != v or (e in pools and v not in pools[e]):
                return None
        elif e != v:
            return None
    return out
