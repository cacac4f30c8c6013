"""planner.check for edited documents, one action at a time.

The checker's findings for an action depend only on the action and the declarations
(requirements, types, constants, predicates, functions); so an action whose model object is
unchanged (planner.lsp.document keeps one per section text) keeps its findings while the
declarations are unchanged. Every finding still comes from ``planner.check.check``: on the
declarations alone, on the declarations with one action, and on the declarations with every
action stripped to its name (which finds the names declared twice).
"""

from __future__ import annotations

import dataclasses
import re
from collections import Counter

from domains.errors import PDDLError
from planner.check import check, preference_names
from planner.model import Action, Domain, Problem


def _key(e: PDDLError) -> tuple[str, int, int, str, str]:
    return (e.file, e.line, e.column, getattr(e, "severity", "error"), e.detail)


def _minus(errors: list[PDDLError], known: list[PDDLError]) -> list[PDDLError]:
    """``errors`` without one occurrence of each of ``known``."""
    left = Counter(_key(e) for e in known)
    out = []
    for e in errors:
        k = _key(e)
        if left[k] > 0:
            left[k] -= 1
        else:
            out.append(e)
    return out


#: The checker's warning for a missing requirement flag: one per flag and file, at its first use.
_FLAG = re.compile(r"needs requirement '(:[a-z-]+)'")


def _first_flag_warnings(found: list[PDDLError]) -> list[PDDLError]:
    """Keep only the first missing-flag warning per flag and file, as one whole check gives."""
    told: set[tuple[str, str]] = set()
    out = []
    for e in found:
        m = _FLAG.search(e.detail) if getattr(e, "severity", "error") == "warning" else None
        if m is not None:
            if (e.file, m.group(1)) in told:
                continue
            told.add((e.file, m.group(1)))
        out.append(e)
    return out


class DomainChecker:
    """``check(domain)`` with each action's findings kept while it and the declarations stay the same.

    Findings come in the checker's own order (declarations, actions, constraints), so that its
    one-warning-per-missing-flag rule keeps the same first use.
    """

    def __init__(self) -> None:
        self._decls: tuple[object, ...] | None = None
        self._decl_errors: list[PDDLError] = []
        self._base: list[PDDLError] = []
        self._actions: dict[int, tuple[Action, list[PDDLError]]] = {}

    def check(self, domain: Domain, file: str) -> list[PDDLError]:
        """Every finding of ``planner.check.check(domain)`` (order aside)."""
        decls = (domain.name, domain.requirements, *map(id, domain.types), "|", *map(id, domain.constants), "|",
                 *map(id, domain.predicates), "|", *map(id, domain.functions), "|", id(domain.constraints),
                 *(id(x) for x in getattr(domain, "derived", ())))
        bare = dataclasses.replace(domain, actions=(), constraints=None)
        if decls != self._decls:
            self._decls = decls
            self._keep = domain  # the ids above stay valid while it lives
            self._decl_errors = check(dataclasses.replace(domain, actions=()), domain_file=file)
            self._base = check(bare, domain_file=file)
            self._actions = {}
        out = list(self._base)
        names = [a.name for a in domain.actions]
        if len(set(names)) < len(names):  # stubs (a name, nothing else) can only be found declared twice
            stubs = tuple(Action(a.name, (), None, None, a.pos) for a in domain.actions)
            out += _minus(check(dataclasses.replace(bare, actions=stubs), domain_file=file), self._base)
        fresh: dict[int, tuple[Action, list[PDDLError]]] = {}
        for a in domain.actions:
            known = self._actions.get(id(a))
            if known is None or known[0] is not a:
                known = (a, _minus(check(dataclasses.replace(bare, actions=(a,)), domain_file=file), self._base))
            fresh[id(a)] = known
            out += known[1]
        self._actions = fresh
        out += _minus(self._decl_errors, self._base)  # the constraints, checked last
        return _first_flag_warnings(out)


def check_problem(domain: Domain, problem: Problem, domain_file: str, problem_file: str) -> list[PDDLError]:
    """The findings ``planner.check.check(domain, problem)`` has in the problem file.

    They depend on the declarations and on the preferences named in action preconditions (a
    metric may count their violations), so only actions with preferences are kept.
    """
    kept = tuple(a for a in domain.actions if any(True for _ in preference_names(a.precondition)))
    found = check(dataclasses.replace(domain, actions=kept), problem, domain_file=domain_file,
                  problem_file=problem_file)
    return [e for e in found if e.file == problem_file]
