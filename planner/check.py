"""Semantic checks of a read domain/problem: names, arities, types, requirements, duplicates."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from domains.errors import PDDLError, PDDLSemanticError, PDDLWarning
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
    Pos,
    Predicate,
    Preference,
    Problem,
    Quantified,
    Trajectory,
    Typed,
    When,
)

#: Requirements PAD knows; each maps to what it implies (PDDL 3.0 BNF, Gerevini & Long 2005).
REQUIREMENTS: dict[str, tuple[str, ...]] = {
    ":strips": (),
    ":typing": (),
    ":negative-preconditions": (),
    ":disjunctive-preconditions": (),
    ":equality": (),
    ":existential-preconditions": (),
    ":universal-preconditions": (),
    ":quantified-preconditions": (":existential-preconditions", ":universal-preconditions"),
    ":conditional-effects": (),
    ":fluents": (":numeric-fluents",),
    ":numeric-fluents": (),
    ":action-costs": (),
    ":adl": (
        ":strips", ":typing", ":disjunctive-preconditions", ":equality", ":quantified-preconditions",
        ":conditional-effects",
    ),
    ":constraints": (),
    ":preferences": (),
    ":durative-actions": (),
    ":derived-predicates": (),
    ":timed-initial-literals": (),
}


def expand_requirements(reqs: tuple[str, ...] | list[str]) -> set[str]:
    """The declared requirements plus everything they imply."""
    out: set[str] = set()
    todo = list(reqs) or [":strips"]
    while todo:
        r = todo.pop()
        if r not in out:
            out.add(r)
            todo.extend(REQUIREMENTS.get(r, ()))
    if ":existential-preconditions" in out and ":universal-preconditions" in out:
        out.add(":quantified-preconditions")
    return out


@dataclass
class TypeTable:
    """Declared types and their parents (``object`` is the root)."""

    parents: dict[str, tuple[str, ...]] = field(default_factory=lambda: {"object": ()})

    def is_subtype(self, t: str, s: str) -> bool:
        """True when every object of type ``t`` is of type ``s``."""
        seen: set[str] = set()
        todo = [t]
        while todo:
            x = todo.pop()
            if x == s or s == "object":
                return True
            if x not in seen:
                seen.add(x)
                todo.extend(self.parents.get(x, ()))
        return False

    def compatible(self, have: tuple[str, ...], want: tuple[str, ...]) -> bool:
        """Every alternative of ``have`` is a subtype of some alternative of ``want``."""
        return all(any(self.is_subtype(h, w) for w in want) for h in have)


def type_table(domain: Domain) -> TypeTable:
    """The domain's types; a type declared more than once has every parent it was given."""
    table = TypeTable()
    for t in domain.types:
        if t.name == "object":
            continue
        old = table.parents.get(t.name, ())
        table.parents[t.name] = old + tuple(p for p in t.types if p != t.name and p not in old)
    return table


class _Checker:
    def __init__(self, domain: Domain, domain_file: str) -> None:
        self.d = domain
        self.dfile = domain_file
        self.file = domain_file
        self.errors: list[PDDLError] = []
        self.reqs = expand_requirements(domain.requirements)
        self.types = TypeTable()
        self.objects: dict[str, tuple[str, ...]] = {}
        self.preds = {p.name: p for p in domain.predicates}
        self.funcs = {f.name: f for f in domain.functions}
        self.prefs: set[str] = set()
        self.derived: set[str] = set()
        self.told: set[tuple[str, str]] = set()

    def err(self, pos: Pos | None, message: str) -> None:
        line, col = (pos.line, pos.col) if pos else (1, 1)
        self.errors.append(PDDLSemanticError(message, file=self.file, line=line, column=col))

    def warn(self, pos: Pos | None, message: str) -> None:
        """Sloppy PDDL that VAL and Fast Downward accept (an error under ``strict``)."""
        line, col = (pos.line, pos.col) if pos else (1, 1)
        self.errors.append(PDDLWarning(message, file=self.file, line=line, column=col))

    def need(self, req: str, pos: Pos | None, what: str, *alternatives: str) -> None:
        # VAL warns and Fast Downward does not look: a missing flag never changes the meaning
        # (one warning per flag and file, at its first use: the flag is added once)
        if req not in self.reqs and not any(a in self.reqs for a in alternatives) and (self.file, req) not in self.told:
            self.told.add((self.file, req))
            self.warn(pos, f"{what} needs requirement '{req}' (add it to ':requirements')")

    # ---------------------------------------------------------------- declarations
    def domain(self) -> None:
        d = self.d
        if d.types:
            self.need(":typing", d.types[0].pos, "':types'")
        for t in d.types:
            if t.name in self.types.parents and t.name != "object":
                old = self.types.parents[t.name]
                new = tuple(p for p in t.types if p != t.name and p not in old)
                if new:
                    both = " and ".join(f"'{p}'" for p in old + new)
                    self.warn(t.pos, f"type '{t.name}' declared twice: it is a subtype of both {both}")
                else:
                    self.warn(t.pos, f"type '{t.name}' declared twice")
                self.types.parents[t.name] = old + new
                continue
            self.types.parents[t.name] = tuple(p for p in t.types if p != t.name) if t.name != "object" else ()
        for t in d.types:
            for p in t.types:
                if p not in self.types.parents:
                    # VAL and Fast Downward take a parent type as declared (under 'object')
                    self.warn(t.pos, f"type '{p}' (parent of '{t.name}') is not declared itself: read as a "
                                     "subtype of 'object'")
                    self.types.parents[p] = ()
                elif t.name != "object" and self.types.is_subtype(p, t.name):
                    self.err(t.pos, f"type '{t.name}' is its own ancestor (cycle through '{p}')")
        self.declare_objects(d.constants, "constant")
        seen: dict[str, Pos | None] = {}
        for pred in d.predicates:
            if pred.name in seen:
                self.err(pred.pos, f"predicate '{pred.name}' declared twice")
            seen[pred.name] = pred.pos
            self.params(pred.params, f"predicate '{pred.name}'", repeat_ok=True)
        self.derived_rules()
        for f in d.functions:
            self.need(":numeric-fluents", f.pos, "':functions'", ":action-costs")
            self.params(f.params, f"function '{f.name}'")
        names: set[str] = set()
        for a in d.actions:
            if a.name in names:
                self.err(a.pos, f"action '{a.name}' declared twice")
            names.add(a.name)
            self.action(a)
        if d.constraints is not None:
            self.need(":constraints", d.constraints.pos, "':constraints'")
            self.formula(d.constraints, {}, where="constraint")

    def derived_rules(self) -> None:
        """Derived predicates: declared (else declared here, with a warning), arity, bodies, strata."""
        if not self.d.derived:  # planner.derived is imported only for domains that need it (start-up)
            return
        from planner.derived import strata

        for r in self.d.derived:
            self.need(":derived-predicates", r.pos, "':derived'")
            pred = self.preds.get(r.pred)
            if pred is None:
                self.warn(r.pos, f"derived predicate '{r.pred}' is not declared in ':predicates'")
                self.preds[r.pred] = Predicate(r.pred, r.params, r.pos)
            elif len(pred.params) != len(r.params):
                self.err(r.pos, f"'{r.pred}' is declared with {len(pred.params)} argument(s), its rule has "
                                f"{len(r.params)}")
        self.derived = {r.pred for r in self.d.derived}
        for r in self.d.derived:
            self.formula(r.body, self.params(r.params, f"derived predicate '{r.pred}'"), where="derived")
        if self.d.derived:
            _, cyclic = strata(self.d.derived)
            if cyclic is not None:
                self.err(cyclic.pos, f"derived predicate '{cyclic.pred}' depends on its own negation (the rules "
                                     "are not stratified)")

    def params(self, params: tuple[Typed, ...], owner: str, *, repeat_ok: bool = False) -> dict[str, tuple[str, ...]]:
        """Scope of a parameter list; a repeated name is an error, or a warning with ``repeat_ok``."""
        scope: dict[str, tuple[str, ...]] = {}
        for p in params:
            if p.name in scope and repeat_ok:
                # a declaration's names only count its arguments: VAL warns, Fast Downward ignores them
                self.warn(p.pos, f"parameter '{p.name}' of {owner} declared twice (the arguments are read by "
                                 "position)")
            elif p.name in scope:
                self.err(p.pos, f"parameter '{p.name}' of {owner} declared twice")
            scope[p.name] = p.types
            self.type_refs(p)
        return scope

    def type_refs(self, t: Typed) -> None:
        if t.types != ("object",):
            self.need(":typing", t.pos, "a typed name")
            if len(t.types) > 1:
                self.need(":typing", t.pos, "'either'")
        for ty in t.types:
            if ty not in self.types.parents:
                known = ", ".join(sorted(self.types.parents))
                self.err(t.pos, f"undeclared type '{ty}' of '{t.name}'; declared: {known}")

    def declare_objects(self, objs: tuple[Typed, ...], what: str) -> None:
        for o in objs:
            if o.name in self.objects:
                self.err(o.pos, f"{what} '{o.name}' declared twice (or already a constant of the domain)")
            self.objects[o.name] = o.types
            self.type_refs(o)

    def action(self, a: Action) -> None:
        scope = self.params(a.params, f"action '{a.name}'")
        if a.precondition is not None:
            self.formula(a.precondition, scope, where="precondition")
        if a.effect is not None:
            self.effect(a.effect, scope)

    # ---------------------------------------------------------------- formulas
    def term_types(self, term: str, scope: dict[str, tuple[str, ...]], pos: Pos | None) -> tuple[str, ...] | None:
        if term.startswith("?"):
            if term not in scope:
                self.err(pos, f"unbound variable '{term}'")
                return None
            return scope[term]
        if term not in self.objects:
            self.err(pos, f"undeclared object or constant '{term}'")
            return None
        return self.objects[term]

    def atom(self, a: Atom, scope: dict[str, tuple[str, ...]], *, effect: bool = False, init: bool = False) -> None:
        if a.pred in self.derived and (effect or init):
            where = "an initial fact" if init else "an effect"
            self.err(a.pos, f"derived predicate '{a.pred}' cannot be {where} (its rules decide its truth)")
            return
        if a.pred == "=":
            if effect or init:
                self.err(a.pos, "equality cannot be an effect")
            self.need(":equality", a.pos, "'='")
            if len(a.args) != 2:
                self.err(a.pos, f"'=' takes 2 terms, got {len(a.args)}")
            for t in a.args:
                self.term_types(t, scope, a.pos)
            return
        pred = self.preds.get(a.pred)
        if pred is None:
            if a.pred == "before":
                self.err(a.pos, "'before' is not PDDL 3.0; did you mean 'sometime-before'?")
                return
            known = ", ".join(sorted(self.preds)) or "none"
            self.err(a.pos, f"undeclared predicate '{a.pred}'; declared: {known}")
            return
        if len(a.args) != len(pred.params):
            self.err(a.pos, f"'{a.pred}' takes {len(pred.params)} argument(s), got {len(a.args)}")
            return
        for t, p in zip(a.args, pred.params, strict=True):
            have = self.term_types(t, scope, a.pos)
            if have is not None and not self.types.compatible(have, p.types):
                self.err(
                    a.pos,
                    f"type mismatch: '{t}' is {_either(have)}, but argument '{p.name}' of '{a.pred}' "
                    f"wants {_either(p.types)}",
                )

    def bind(self, vars_: tuple[Typed, ...], scope: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
        inner = dict(scope)
        for v in vars_:
            self.type_refs(v)
            inner[v.name] = v.types
        return inner

    def formula(self, f: Formula, scope: dict[str, tuple[str, ...]], *, where: str) -> None:
        if isinstance(f, Atom):
            self.atom(f, scope)
        elif isinstance(f, Not):
            if not (isinstance(f.arg, Atom) and f.arg.pred == "="):
                self.need(":negative-preconditions", f.pos, "'not'", ":disjunctive-preconditions")
            self.formula(f.arg, scope, where=where)
        elif isinstance(f, And):
            for g in f.args:
                self.formula(g, scope, where=where)
        elif isinstance(f, Or):
            self.need(":disjunctive-preconditions", f.pos, "'or'")
            for g in f.args:
                self.formula(g, scope, where=where)
        elif isinstance(f, Imply):
            self.need(":disjunctive-preconditions", f.pos, "'imply'")
            self.formula(f.left, scope, where=where)
            self.formula(f.right, scope, where=where)
        elif isinstance(f, Quantified):
            req = ":universal-preconditions" if f.kind == "forall" else ":existential-preconditions"
            self.need(req, f.pos, f"'{f.kind}'")
            self.formula(f.body, self.bind(f.vars, scope), where=where)
        elif isinstance(f, Compare):
            self.need(":numeric-fluents", f.pos, "a numeric comparison")
            self.num(f.left, scope)
            self.num(f.right, scope)
        elif isinstance(f, Preference):
            self.need(":preferences", f.pos, "'preference'")
            if f.name:
                self.prefs.add(f.name)
            self.formula(f.body, scope, where=where)
        elif isinstance(f, Trajectory):
            self.need(":constraints", f.pos, f"'{f.op}'")
            for g in f.args:
                self.formula(g, scope, where=where)

    def num(self, e: NumExpr, scope: dict[str, tuple[str, ...]]) -> None:
        if isinstance(e, Num):
            return
        if isinstance(e, BinOp):
            for a in e.args:
                self.num(a, scope)
        elif isinstance(e, IsViolated):
            pass  # checked once every preference is known
        elif isinstance(e, FExp):
            if e.name == "total-time" and not e.args and "total-time" not in self.funcs:
                return
            fn = self.funcs.get(e.name)
            if fn is None:
                self.err(e.pos, f"undeclared function '{e.name}'")
                return
            if len(e.args) != len(fn.params):
                self.err(e.pos, f"'{e.name}' takes {len(fn.params)} argument(s), got {len(e.args)}")
                return
            for t, p in zip(e.args, fn.params, strict=True):
                have = self.term_types(t, scope, e.pos)
                if have is not None and not self.types.compatible(have, p.types):
                    self.err(e.pos, f"type mismatch: '{t}' is {_either(have)}, '{e.name}' wants {_either(p.types)}")

    def effect(self, e: Effect, scope: dict[str, tuple[str, ...]]) -> None:
        if isinstance(e, Atom):
            self.atom(e, scope, effect=True)
        elif isinstance(e, Not):
            assert isinstance(e.arg, Atom)
            self.atom(e.arg, scope, effect=True)
        elif isinstance(e, AndEffect):
            for x in e.args:
                self.effect(x, scope)
        elif isinstance(e, When):
            self.need(":conditional-effects", e.pos, "'when'")
            self.formula(e.cond, scope, where="precondition")
            self.effect(e.effect, scope)
        elif isinstance(e, ForallEffect):
            self.need(":conditional-effects", e.pos, "a 'forall' effect")
            self.effect(e.effect, self.bind(e.vars, scope))
        elif isinstance(e, NumericEffect):
            if e.fluent.name == "total-cost":
                self.need(":action-costs", e.pos, "'total-cost'", ":numeric-fluents")
            else:
                self.need(":numeric-fluents", e.pos, f"'{e.op}'")
            self.num(e.fluent, scope)
            self.num(e.value, scope)

    # ---------------------------------------------------------------- problem
    def problem(self, p: Problem, file: str) -> None:
        self.file = file
        self.reqs |= expand_requirements(p.requirements) if p.requirements else set()
        if p.domain != self.d.name and p.domain != "?":
            self.err(p.domain_pos or p.pos, f"problem is for domain '{p.domain}', but the domain is '{self.d.name}'")
        self.declare_objects(p.objects, "object")
        for fact in p.init:
            if isinstance(fact, NumericFact):
                self.num(fact.fluent, {})
            else:
                if any(t.startswith("?") for t in fact.args):
                    self.err(fact.pos, "initial facts must be ground (no ?variables)")
                    continue
                self.atom(fact, {}, init=True)
        if p.goal is not None:
            self.formula(p.goal, {}, where="goal")
        if p.constraints is not None:
            self.need(":constraints", p.constraints.pos, "':constraints'")
            self.formula(p.constraints, {}, where="constraint")
        if p.metric is not None:
            self.num(p.metric.expr, {})
            self.metric_prefs(p.metric.expr)

    def metric_prefs(self, e: NumExpr) -> None:
        if isinstance(e, IsViolated) and e.name not in self.prefs:
            known = ", ".join(sorted(self.prefs)) or "none"
            self.err(e.pos, f"'is-violated' names unknown preference '{e.name}'; known: {known}")
        elif isinstance(e, BinOp):
            for a in e.args:
                self.metric_prefs(a)


def _either(types: tuple[str, ...]) -> str:
    return f"'{types[0]}'" if len(types) == 1 else "(either " + " ".join(types) + ")"


def _action_prefs(domain: Domain) -> Iterator[str]:
    for a in domain.actions:
        if a.precondition is not None:
            yield from preference_names(a.precondition)


def preference_names(f: Formula | None) -> Iterator[str]:
    """Names of the preferences in a formula, in order (repeats for several occurrences)."""
    if f is None:
        return
    if isinstance(f, Preference):
        yield f.name
    elif isinstance(f, (And, Or)):
        for g in f.args:
            yield from preference_names(g)
    elif isinstance(f, Quantified):
        yield from preference_names(f.body)


def check(domain: Domain, problem: Problem | None = None, *, domain_file: str = "<domain>",
          problem_file: str = "<problem>") -> list[PDDLError]:
    """Every semantic diagnostic (errors, and warnings with ``severity == "warning"``), in source order per file."""
    c = _Checker(domain, domain_file)
    c.domain()
    c.prefs.update(_action_prefs(domain))
    if problem is not None:
        c.problem(problem, problem_file)
    return sorted(c.errors, key=lambda e: (e.file != domain_file, e.line, e.column))
