"""planner.fmt: canonical layout; parse -> format -> parse gives the same model on every fixture."""

from __future__ import annotations

from pathlib import Path

import pytest

from domains.errors import PDDLSyntaxError
from planner.fmt import format_text
from planner.reader import load_text
from planner.writer import write_domain, write_problem

REPO = Path(__file__).resolve().parents[2]
FIXTURES = sorted((Path(__file__).parent / "fixtures").rglob("*.pddl")) + sorted(
    (REPO / "domains").rglob("*.pddl")
)


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: str(p.relative_to(REPO)))
def test_format_round_trip_keeps_model_and_is_idempotent(path: Path) -> None:
    text = path.read_text()
    model, errors = load_text(text)
    assert not [e for e in errors if e.severity == "error"]
    formatted = format_text(text)
    again, errors2 = load_text(formatted)
    assert not [e for e in errors2 if e.severity == "error"]
    assert again == model
    assert format_text(formatted) == formatted


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: str(p.relative_to(REPO)))
def test_model_writer_round_trip(path: Path) -> None:
    model, _ = load_text(path.read_text())
    written = write_domain(model) if type(model).__name__ == "Domain" else write_problem(model)  # type: ignore[arg-type]
    again, errors = load_text(written)
    assert not errors and again == model


def test_keeps_comments_and_lowercases() -> None:
    text = "; header\n(define (domain D) ; trailing\n  (:predicates (P ?X)) ; after\n)\n"
    out = format_text(text)
    assert out == "; header\n(define (domain d)\n  ; trailing\n  (:predicates\n    (p ?x))\n  ; after\n)\n"


def test_breaks_long_lists_one_entry_per_line() -> None:
    atoms = " ".join(f"(at obj{i} place{i})" for i in range(12))
    out = format_text(f"(define (problem p) (:domain d) (:objects a b - t c - u) (:init {atoms}) (:goal (and {atoms})))")
    lines = out.splitlines()
    assert "  (:objects" in lines and "    a b - t" in lines and "    c - u)" in lines
    assert "    (at obj0 place0)" in lines
    assert all(len(line) <= 100 for line in lines)


def test_refuses_unparsable_text() -> None:
    with pytest.raises(PDDLSyntaxError):
        format_text("(define (domain d)")
