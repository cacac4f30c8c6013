"""Reading domain and problem files into checked models (every error at once)."""

from __future__ import annotations

from pathlib import Path

from domains.errors import PDDLError, PDDLSemanticError
from planner.check import check
from planner.model import Domain, Problem
from planner.reader import load_file, raise_errors


def _load(path: str | Path, kind: type, errors: list[PDDLError]) -> Domain | Problem | None:
    model, errs = load_file(path)
    errors.extend(errs)
    if model is not None and not isinstance(model, kind):
        want = "domain" if kind is Domain else "problem"
        got = "problem" if isinstance(model, Problem) else "domain"
        line, col = (model.pos.line, model.pos.col) if model.pos else (1, 1)
        errors.append(PDDLSemanticError(f"expected a {want} file, got a {got}", file=str(path), line=line, column=col))
        return None
    return model


def diagnose(domain_path: str | Path, problem_path: str | Path | None = None) -> tuple[
        Domain | None, Problem | None, list[PDDLError]]:
    """Read and check the files: (domain, problem, every error found), nothing raised for PDDL errors."""
    errors: list[PDDLError] = []
    domain = _load(domain_path, Domain, errors)
    problem = _load(problem_path, Problem, errors) if problem_path is not None else None
    if not errors and isinstance(domain, Domain):
        prob = problem if isinstance(problem, Problem) else None
        errors += check(domain, prob, domain_file=str(domain_path), problem_file=str(problem_path or "<problem>"))
    return (domain if isinstance(domain, Domain) else None, problem if isinstance(problem, Problem) else None,
            errors)


def load_task(domain_path: str | Path, problem_path: str | Path) -> tuple[Domain, Problem]:
    """Checked domain and problem; raises PDDLError/PDDLErrors listing every problem found."""
    domain, problem, errors = diagnose(domain_path, problem_path)
    raise_errors(errors)
    assert domain is not None and problem is not None
    return domain, problem


def load_domain(path: str | Path) -> Domain:
    """A checked domain; raises on any error."""
    domain, _, errors = diagnose(path)
    raise_errors(errors)
    assert domain is not None
    return domain
