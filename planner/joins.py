"""Static pre-joins: each action's static precondition atoms replaced by one table joined here."""

from __future__ import annotations

from dataclasses import replace

from planner.compile import conjoin
from planner.derived import changed_predicates
from planner.model import (
    Action,
    And,
    Atom,
    Domain,
    Predicate,
    Problem,
)
from planner.world import World

# ---------------------------------------------------------------- static pre-joins
MAX_JOIN = 200_000


def static_predicates(domain: Domain) -> set[str]:
    """Predicates no action changes (no add or delete effect anywhere), derived ones excepted."""
    return {p.name for p in domain.predicates} - changed_predicates(domain) - {r.pred for r in domain.derived}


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
