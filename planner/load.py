"""Reading domain and problem files into checked models (every diagnostic at once)."""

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


def strictly(diagnostics: list[PDDLError]) -> list[PDDLError]:
    """The diagnostics with every warning turned into an error at the same position."""
    return [PDDLSemanticError(d.detail, file=d.file, line=d.line, column=d.column) if d.severity == "warning" else d
            for d in diagnostics]


def diagnose(domain_path: str | Path, problem_path: str | Path | None = None, *, strict: bool = False) -> tuple[
        Domain | None, Problem | None, list[PDDLError]]:
    """Read and check the files: (domain, problem, every diagnostic found), nothing raised for PDDL errors.

    The list holds errors and warnings (``PDDLError.severity`` is ``"error"`` or ``"warning"``),
    the domain's first (each file's structural ones in reading order, then its semantic ones in
    source order); with ``strict`` every warning is an error.
    """
    found: list[PDDLError] = []
    domain = _load(domain_path, Domain, found)
    problem = _load(problem_path, Problem, found) if problem_path is not None else None
    if not any(e.severity == "error" for e in found) and isinstance(domain, Domain):
        prob = problem if isinstance(problem, Problem) else None
        found += check(domain, prob, domain_file=str(domain_path), problem_file=str(problem_path or "<problem>"))
    return (domain if isinstance(domain, Domain) else None, problem if isinstance(problem, Problem) else None,
            strictly(found) if strict else found)


def load_task(domain_path: str | Path, problem_path: str | Path, *, strict: bool = False) -> tuple[Domain, Problem]:
    """Checked domain and problem; raises PDDLError/PDDLErrors listing every error found (warnings pass)."""
    domain, problem, errors = diagnose(domain_path, problem_path, strict=strict)
    raise_errors(errors)
    assert domain is not None and problem is not None
    return domain, problem


def domain_file_for(problem: str | Path) -> Path | None:
    """The domain file beside a problem, by Fast Downward's naming rules (``domain.pddl``,
    ``NAME-domain.pddl``, ``pNN-domain.pddl``, ``domain_NAME``, ``domain-NAME``) and the
    IPC-2006 layouts (``../domain.pddl``, ``../domains/domain-N.pddl`` for ``instance-N.pddl``)."""
    p = Path(problem)
    d = p.parent
    names = [d / "domain.pddl", d / f"{p.stem}-domain{p.suffix}", d / f"{p.name[:3]}-domain.pddl",
             d / f"domain_{p.name}", d / f"domain-{p.name}", d.parent / "domain.pddl",
             d.parent / "domains" / p.name.replace("instance", "domain")]
    return next((x for x in names if x.is_file() and x != p), None)


def load_domain(path: str | Path) -> Domain:
    """A checked domain; raises on any error."""
    domain, _, errors = diagnose(path)
    raise_errors(errors)
    assert domain is not None
    return domain
