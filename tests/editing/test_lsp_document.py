"""The language server's incremental reading equals `pad check`'s reading of the whole text.

planner.lsp.document reads a document one section at a time and re-reads only what an edit
touches; planner.lsp.checking checks one action at a time. Both must give exactly what
planner.reader and planner.check give on the whole text, after any edit (seeded random edits
on the assembly domain and problem always, on the corpus when present).
"""

from __future__ import annotations

import random
from collections import Counter
from pathlib import Path

import pytest

from planner.check import check
from planner.lsp.checking import DomainChecker
from planner.lsp.document import Analysis, Reader
from planner.lsp.workspace import Workspace
from planner.model import Domain
from planner.reader import load_text

REPO = Path(__file__).resolve().parents[2]
EDITS = [" x", " ?y", " ", "-", "(foo)", ";c", "\n", "(", ")", " (p ?x)\n", "(:action a)", ""]


def _diagnostics(a: Analysis) -> Counter[tuple[int, int, str, str]]:
    return Counter((*a.real(e.line, e.column), getattr(e, "severity", "error"), e.detail) for e in a.diagnostics)


def _expected(text: str, file: str) -> tuple[object, Counter[tuple[int, int, str, str]]]:
    model, errors = load_text(text, file=file)
    return model, Counter((e.line, e.column, getattr(e, "severity", "error"), e.detail) for e in errors)


def _edit_session(path: Path, seed: int, steps: int) -> None:
    text = path.read_text(encoding="utf-8")
    file = str(path)
    rng = random.Random(seed)
    reader, checker = Reader(), DomainChecker()
    previous: Analysis | None = None
    for step in range(steps):
        a = reader.analyse(text, file, previous)
        model, expected = _expected(text, file)
        assert a.model == model, (path, step)
        assert _diagnostics(a) == expected, (path, step, text)
        if isinstance(a.model, Domain) and not any(getattr(e, "severity", "error") == "error" for e in a.diagnostics):
            mine = Counter((*a.real(e.line, e.column), e.detail) for e in checker.check(a.model, file))
            theirs = check(a.model, domain_file=file)
            assert mine == Counter((*a.real(e.line, e.column), e.detail) for e in theirs), (path, step)
        at = rng.randrange(len(text) + 1)
        cut = rng.choice([0, 0, 1, 3, 12])
        text = text[:at] + rng.choice(EDITS) + text[at + cut:]
        previous = a


@pytest.mark.parametrize("seed", range(3))
def test_assembly_domain_under_random_edits(seed: int) -> None:
    _edit_session(REPO / "domains" / "assembly" / "domain.pddl", seed, 40)


def test_assembly_problem_under_random_edits() -> None:
    _edit_session(REPO / "domains" / "assembly" / "problems" / "paper.pddl", 7, 40)


def test_corpus_files_under_random_edits(reference_dir: Path) -> None:
    files = sorted((reference_dir / "pddl").glob("**/*.pddl"))
    small = [f for f in files if f.stat().st_size < 60_000]
    rng = random.Random(0)
    for f in rng.sample(small, min(40, len(small))):
        _edit_session(f, rng.randrange(1000), 6)


def test_problem_diagnostics_need_the_domain(tmp_path: Path) -> None:
    domain = (REPO / "domains" / "assembly" / "domain.pddl").read_text(encoding="utf-8")
    problem = (REPO / "domains" / "assembly" / "problems" / "paper.pddl").read_text(encoding="utf-8")
    (tmp_path / "domain.pddl").write_text(domain, encoding="utf-8")
    ws = Workspace()
    p = str(tmp_path / "p.pddl")
    ws.update(p, problem.replace("(part-at bolt workstation)", "(part-at bolt nowhere)"))
    found = ws.diagnostics(p)  # the domain comes from the folder
    assert [d.message for d in found] == ["undeclared object or constant 'nowhere'"]
    line = problem[: problem.index("(part-at bolt workstation)")].count("\n") + 1
    assert (found[0].line, found[0].col) == (line, problem.split("\n")[line - 1].index("(") + 1)
    (tmp_path / "domain.pddl").unlink()
    ws2 = Workspace()
    ws2.update(p, problem)
    assert [d.severity for d in ws2.diagnostics(p)] == ["warning"]


def _same_as_pad_check(path: Path) -> None:
    from planner.load import diagnose

    ws = Workspace()
    ws.update(str(path), path.read_text(encoding="utf-8"))
    mine = Counter((d.line, d.col, d.severity, d.message) for d in ws.diagnostics(str(path)))
    _, _, theirs = diagnose(path)
    assert mine == Counter((e.line, e.column, getattr(e, "severity", "error"), e.detail) for e in theirs), path


def test_one_warning_per_missing_flag_as_pad_check(tmp_path: Path) -> None:
    actions = "".join(f"(:action a{k} :parameters (?x) :precondition (p ?x) :effect (and (not (p ?x)) "
                      f"(increase (total-cost) 1)))\n" for k in range(3))
    path = tmp_path / "domain.pddl"
    path.write_text(f"(define (domain d) (:predicates (p ?x)) (:functions (total-cost))\n{actions})\n")
    _same_as_pad_check(path)


@pytest.mark.slow
def test_corpus_domains_as_pad_check(reference_dir: Path) -> None:
    for f in sorted((reference_dir / "pddl").glob("**/*domain*.pddl")):
        if f.stat().st_size < 100_000:
            _same_as_pad_check(f)
