"""The STRIPS fragment of our model as the `pddl` package's model, written by its formatter.

STRIPS-only engines (pyperplan) get the compiled task as the `pddl` package models and writes
it: its consistency checks (declared types, predicates, arities) are a second, independent
opinion that the compilation produced plain STRIPS + typing, and its formatter writes the
text. The problem carries no ``:requirements`` (pyperplan rejects them in a problem).
"""

from __future__ import annotations

from domains.errors import UnsupportedFeature
from planner.model import And, AndEffect, Atom, Domain, Effect, Formula, Not, Problem, Typed


def _types(t: Typed) -> set[str]:
    return set() if t.types == ("object",) else set(t.types)


def to_pddl_package(domain: Domain, problem: Problem) -> tuple[object, object]:
    """(pddl.core.Domain, pddl.core.Problem) of a STRIPS + typing task."""
    from pddl.action import Action as PAction
    from pddl.core import Domain as PDomain
    from pddl.core import Problem as PProblem
    from pddl.logic import Constant, Predicate, Variable
    from pddl.logic.base import And as PAnd
    from pddl.logic.base import Not as PNot
    from pddl.requirements import Requirements

    def const(t: Typed) -> object:
        if len(t.types) > 1:
            raise UnsupportedFeature("'either' types are not STRIPS + typing")
        return Constant(t.name, None if t.types == ("object",) else t.types[0])

    constants = {c.name: const(c) for c in domain.constants}
    objects = {o.name: const(o) for o in problem.objects}

    def term(name: str, scope: dict[str, Variable]) -> object:
        if name.startswith("?"):
            return scope[name]
        if name in constants:
            return constants[name]
        return objects.get(name, Constant(name))

    def atom(a: Atom, scope: dict[str, Variable]) -> object:
        if a.pred == "=":
            raise UnsupportedFeature("equality is not STRIPS")
        return Predicate(a.pred, *(term(t, scope) for t in a.args))

    def formula(f: Formula | None, scope: dict[str, Variable]) -> object:
        if f is None:  # no precondition, no hard goal: the empty conjunction (the formatter drops None)
            return PAnd()
        if isinstance(f, Atom):
            return atom(f, scope)
        if isinstance(f, And):
            parts = [formula(g, scope) for g in f.args]
            return PAnd(*parts) if len(parts) != 1 else parts[0]
        raise UnsupportedFeature(f"'{type(f).__name__.lower()}' in a precondition or goal is not STRIPS")

    def effect(e: Effect | None, scope: dict[str, Variable]) -> object | None:
        if e is None:
            return None
        if isinstance(e, Atom):
            return atom(e, scope)
        if isinstance(e, Not) and isinstance(e.arg, Atom):
            return PNot(atom(e.arg, scope))
        if isinstance(e, AndEffect):
            parts = [effect(x, scope) for x in e.args]
            return PAnd(*parts) if len(parts) != 1 else parts[0]
        raise UnsupportedFeature(f"'{type(e).__name__}' effects are not STRIPS")

    from pddl.exceptions import PDDLValidationError

    def params(ps: tuple[Typed, ...]) -> dict[str, Variable]:
        for p in ps:
            if len(p.types) > 1:
                raise UnsupportedFeature("'either' types are not STRIPS + typing")
        return {p.name: Variable(p.name[1:], _types(p)) for p in ps}

    predicates = [Predicate(p.name, *params(p.params).values()) for p in domain.predicates]
    actions = []
    for a in domain.actions:
        scope = params(a.params)
        actions.append(PAction(a.name, list(scope.values()), formula(a.precondition, scope), effect(a.effect, scope)))
    types: dict[str, str | None] = {t.name: (t.types[0] if t.types != ("object",) else None) for t in domain.types}
    reqs = {Requirements.STRIPS} | ({Requirements.TYPING} if types else set())
    try:
        pdomain = PDomain(domain.name, requirements=reqs, types=types or None, constants=list(constants.values()),
                          predicates=predicates, actions=actions)
    except PDDLValidationError as err:
        raise UnsupportedFeature(f"the compiled task is not valid STRIPS + typing: {err}") from None
    init = [atom(f, {}) for f in problem.init if isinstance(f, Atom)]
    try:
        pproblem = PProblem(problem.name, domain_name=domain.name, requirements=None,
                            objects=list(objects.values()), init=init, goal=formula(problem.goal, {}))
    except PDDLValidationError as err:
        raise UnsupportedFeature(f"the compiled problem is not valid STRIPS + typing: {err}") from None
    return pdomain, pproblem


def write_strips(domain: Domain, problem: Problem) -> tuple[str, str]:
    """Domain and problem text of a STRIPS + typing task, written by the `pddl` package."""
    from pddl.formatter import domain_to_string, problem_to_string

    pdomain, pproblem = to_pddl_package(domain, problem)
    return domain_to_string(pdomain), problem_to_string(pproblem)  # type: ignore[arg-type]
