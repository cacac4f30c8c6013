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

from domains.errors import UnsupportedFeature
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
    Metric,
    Not,
    NumericEffect,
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
    metric = problem.metric
    if metric is not None and _mentions_violated(metric):
        metric = None
    return (
        replace(domain, actions=actions, constraints=_drop(domain.constraints),
                requirements=tuple(r for r in domain.requirements if r != ":preferences")),
        replace(problem, goal=_drop(problem.goal), constraints=_drop(problem.constraints), metric=metric,
                requirements=tuple(r for r in problem.requirements if r != ":preferences")),
    )


def _mentions_violated(metric: Metric) -> bool:
    from planner.model import BinOp, IsViolated

    def walk(e: object) -> bool:
        return isinstance(e, IsViolated) or (isinstance(e, BinOp) and any(walk(a) for a in e.args))

    return walk(metric.expr)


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
    # a group whose predicates are added conditionally cannot use the simple monitor
    cond_added = {a.pred for act in domain.actions for a, top in _adds(act.effect) if not top}
    for key in list(groups):
        if key[0] in cond_added or key[1] in cond_added or _tuple_count(world, preds[key[0]]) > MAX_TUPLES:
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
        actions.append(replace(act, precondition=conjoin(pre_parts), effect=_effects(eff_parts)))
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


def _effects(parts: list[Effect]) -> Effect | None:
    flat: list[Effect] = []
    for p in parts:
        flat.extend(p.args if isinstance(p, AndEffect) else (p,))
    return flat[0] if len(flat) == 1 else AndEffect(tuple(flat)) if flat else None


def _tuple_count(world: World, pred: Predicate) -> int:
    n = 1
    for p in pred.params:
        n *= len(world.objects_of(p.types))
    return n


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
        return _effects([x for x in (_mirror(a, preds) for a in e.args) if x is not None])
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
    if not negs:
        return domain, problem
    world = World(domain, problem)
    preds = {p.name: p for p in domain.predicates}
    init = {(f.pred, *f.args) for f in problem.init if isinstance(f, Atom)}
    extra: list[Atom] = []
    for name in sorted(negs):
        if _tuple_count(world, preds[name]) > MAX_TUPLES:
            raise UnsupportedFeature(f"negative precondition on '{name}' has too many ground atoms to compile")
        for combo in itertools.product(*(world.objects_of(p.types) for p in preds[name].params)):
            if (name, *combo) not in init:
                extra.append(Atom(f"pad-not-{name}", combo))
    new_preds = domain.predicates + tuple(Predicate(f"pad-not-{n}", preds[n].params) for n in sorted(negs))
    actions = tuple(replace(a, precondition=_positive(a.precondition, negs),
                            effect=_effects([x for x in (_mirror(a.effect, negs),) if x is not None]))
                    for a in domain.actions)
    reqs = tuple(r for r in domain.requirements if r != ":negative-preconditions")
    return (replace(domain, predicates=new_preds, actions=actions, requirements=reqs),
            replace(problem, init=problem.init + tuple(extra), goal=_positive(problem.goal, negs)))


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
    if any(len(t.types) > 1 for a in domain.actions for t in a.params):
        used.add(":either")
    return used


# ---------------------------------------------------------------- ADL preconditions -> STRIPS
MAX_DISJUNCTS = 64
SPLIT = "--pad"


def _nnf(f: Formula, neg: bool = False) -> Formula:
    """Negation normal form (``imply`` expanded); raises UnsupportedFeature for ``forall``."""
    if isinstance(f, Atom):
        return Not(f) if neg else f
    if isinstance(f, Not):
        return _nnf(f.arg, not neg)
    if isinstance(f, Imply):
        return _nnf(Or((Not(f.left), f.right)), neg)
    if isinstance(f, (And, Or)):
        kind = (Or if isinstance(f, And) else And) if neg else type(f)
        return kind(tuple(_nnf(g, neg) for g in f.args))
    if isinstance(f, Quantified) and (f.kind == "exists") != neg:
        return Quantified("exists", f.vars, _nnf(f.body, neg))
    raise UnsupportedFeature("a universally quantified precondition cannot be compiled to STRIPS")


def _dnf(f: Formula, counter: list[int]) -> list[tuple[tuple[Typed, ...], tuple[Formula, ...]]]:
    """Disjuncts (existential variables lifted to parameters, literals) of an NNF formula."""
    if isinstance(f, (Atom, Not)):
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
        disjuncts = _dnf(_nnf(act.precondition), [0])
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


# ---------------------------------------------------------------- static pre-joins
MAX_JOIN = 200_000


def static_predicates(domain: Domain) -> set[str]:
    """Predicates no action changes (no add or delete effect anywhere)."""
    changed: set[str] = set()

    def walk(e: Effect | None) -> None:
        if isinstance(e, Atom):
            changed.add(e.pred)
        elif isinstance(e, Not) and isinstance(e.arg, Atom):
            changed.add(e.arg.pred)
        elif isinstance(e, AndEffect):
            for x in e.args:
                walk(x)
        elif isinstance(e, (When, ForallEffect)):
            walk(e.effect)

    for a in domain.actions:
        walk(a.effect)
    return {p.name for p in domain.predicates} - changed


def _join(atoms: list[Atom], facts: dict[str, list[tuple[str, ...]]], domains: dict[str, set[str]]
          ) -> list[dict[str, str]] | None:
    """Bindings satisfying every static atom (hash joins, most selective atom first); None if too many."""
    def rows(a: Atom) -> list[dict[str, str]]:
        out = []
        for f in facts.get(a.pred, []):
            b: dict[str, str] = {}
            ok = True
            for term, value in zip(a.args, f, strict=True):
                if term.startswith("?"):
                    if b.get(term, value) != value or value not in domains[term]:
                        ok = False
                        break
                    b[term] = value
                elif term != value:
                    ok = False
                    break
            if ok:
                out.append(b)
        return out

    tables = sorted((rows(a) for a in atoms), key=len)
    result = tables.pop(0)
    while tables:
        bound = set(result[0]) if result else set()
        # next: the smallest table sharing a variable with what is bound (else the smallest)
        k = next((i for i, t in enumerate(tables) if t and bound & set(t[0])), 0)
        table = tables.pop(k)
        if not result or not table:
            return []
        shared = sorted(bound & set(table[0]))
        index: dict[tuple[str, ...], list[dict[str, str]]] = {}
        for r in table:
            index.setdefault(tuple(r[v] for v in shared), []).append(r)
        joined = []
        for r in result:
            for m in index.get(tuple(r[v] for v in shared), ()):
                joined.append({**r, **m})
                if len(joined) > MAX_JOIN:
                    return None
        result = joined
    return result


def compile_static_joins(domain: Domain, problem: Problem) -> tuple[Domain, Problem]:
    """Replace each action's static precondition atoms by one pre-joined static table.

    Grounders (Fast Downward's Datalog model, pyperplan's instantiation) otherwise join
    static relations in an order blind to their sizes; in assembly tasks the join of
    ``gripper-can-reach`` with itself before ``mates`` grows with the square of the parts.
    """
    statics = static_predicates(domain)
    world = World(domain, problem)
    facts: dict[str, list[tuple[str, ...]]] = {}
    for f in problem.init:
        if isinstance(f, Atom):
            facts.setdefault(f.pred, []).append(f.args)
    new_preds: list[Predicate] = []
    new_init: list[Atom] = []
    actions: list[Action] = []
    for act in domain.actions:
        pre = act.precondition
        conj = list(pre.args) if isinstance(pre, And) else [pre] if pre is not None else []
        static = [c for c in conj if isinstance(c, Atom) and c.pred in statics and c.pred != "="
                  and all(not t.startswith("?") or t in {p.name for p in act.params} for t in c.args)]
        if len(static) < 2:
            actions.append(act)
            continue
        used = [p for p in act.params if any(p.name in a.args for a in static)]
        domains = {p.name: set(world.objects_of(p.types)) for p in used}
        rows = _join(static, facts, domains)
        if rows is None:
            actions.append(act)
            continue
        name = f"pad-static-{act.name}"
        new_preds.append(Predicate(name, tuple(used)))
        new_init += [Atom(name, tuple(r[p.name] for p in used)) for r in rows]
        rest = [c for c in conj if not any(c is s for s in static)]
        actions.append(replace(act, precondition=conjoin([Atom(name, tuple(p.name for p in used)), *rest])))
    if not new_preds:
        return domain, problem
    return (replace(domain, predicates=domain.predicates + tuple(new_preds), actions=tuple(actions)),
            replace(problem, init=problem.init + tuple(new_init)))
