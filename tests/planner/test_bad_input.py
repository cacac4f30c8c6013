"""Malformed PDDL: `pad check` exits 2 with one `file:line:col: error: message` line per error.

Each case marks the expected error position with '§' (removed before writing the file).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from pad.cli import app

DOMAIN = """(define (domain d)
  (:requirements :strips :typing :negative-preconditions)
  (:types part tool)
  (:constants base - part)
  (:predicates (at ?p - part) (holding ?t - tool) (free))
  (:action pick
    :parameters (?t - tool)
    :precondition (and (free) (not (holding ?t)))
    :effect (and (holding ?t) (not (free)))))
"""
PROBLEM = """(define (problem p)
  (:domain d)
  (:objects hammer - tool bolt - part)
  (:init (free))
  (:goal (holding hammer)))
"""


def _d(old: str, new: str) -> str:
    assert old in DOMAIN
    return DOMAIN.replace(old, new, 1)


def _p(old: str, new: str) -> str:
    assert old in PROBLEM
    return PROBLEM.replace(old, new, 1)


# (id, "domain"|"problem", text with '§' at the error, fragment of the message)
CASES: list[tuple[str, str, str | bytes, str]] = [
    ("empty-file", "domain", "§", "empty file"),
    ("only-comments", "domain", "§; nothing here\n; at all\n", "empty file"),
    ("binary-file", "domain", b"\x00\x01\x02PDDL", "binary"),
    ("not-utf8", "domain", b"(define (domain d)\n  (:types \xff\xfe))", "not UTF-8"),
    ("unmatched-close", "domain", DOMAIN + "§)\n", "unmatched ')'"),
    ("unclosed-open", "domain", _d("(:predicates (at ?p - part)", "§(:predicates (at ?p - part"), "unclosed '('"),
    ("not-define", "domain", "§(domain d (:types a))", "expected '(define"),
    ("text-after-definition", "domain", DOMAIN + "§(extra)\n", "text after the end"),
    ("space-after-colon", "problem", _p("(:domain d)", "§(: domain d)"), "no space after the colon"),
    ("before-is-not-pddl", "problem",
     _p("(:goal (holding hammer))", "(:goal (holding hammer))\n  (:constraints §(before (free) (free)))"),
     "did you mean 'sometime-before'"),
    ("undeclared-predicate", "domain", _d("(and (free) (not", "(and §(fre) (not"), "undeclared predicate 'fre'"),
    ("wrong-arity", "domain", _d("(not (holding ?t))", "(not §(holding ?t ?t))"), "takes 1 argument"),
    ("undeclared-type", "domain", _d("(?t - tool)", "(§?t - tol)"), "undeclared type 'tol'"),
    ("undeclared-constant", "domain", _d("(and (free) (not", "(and §(at bse) (free) (not"),
     "undeclared object or constant 'bse'"),
    ("unbound-variable", "domain", _d("(and (free) (not", "(and §(at ?x) (free) (not"), "unbound variable '?x'"),
    ("type-mismatch", "domain", _d("(and (free) (not", "(and §(at ?t) (free) (not"), "type mismatch"),
    ("duplicate-predicate", "domain", _d("(free))", "(free) §(free))"), "predicate 'free' declared twice"),
    ("duplicate-action", "domain", DOMAIN.rstrip()[:-1] + "\n  §(:action pick :parameters ()))\n",
     "action 'pick' declared twice"),
    ("duplicate-type", "domain", _d("(:types part tool)", "(:types part tool §part)"), "type 'part' declared twice"),
    ("duplicate-object", "problem", _p("bolt - part)", "bolt §bolt - part)"), "object 'bolt' declared twice"),
    ("object-undeclared-type", "problem", _p("bolt - part)", "§bolt - prat)"), "undeclared type 'prat'"),
    ("or-needs-requirement", "domain", _d("(and (free) (not", "(and §(or (free) (free)) (not"),
     ":disjunctive-preconditions"),
    ("not-needs-requirement", "domain",
     _d(" :negative-preconditions", "").replace("(and (free) (not", "(and (free) §(not"), ":negative-preconditions"),
    ("forall-needs-requirement", "domain", _d("(and (free) (not", "(and §(forall (?x - part) (at ?x)) (not"),
     ":universal-preconditions"),
    ("constraints-need-requirement", "problem",
     _p("(:goal (holding hammer))", "(:goal (holding hammer))\n  (:constraints §(sometime (free)))"),
     "needs requirement ':constraints'"),
    ("preference-needs-requirement", "problem", _p("(:goal (holding hammer))", "(:goal §(preference g (free)))"),
     "needs requirement ':preferences'"),
    ("unknown-requirement", "domain", _d(":strips :typing", ":strips §:typo :typing"), "unknown requirement ':typo'"),
    ("domain-name-mismatch", "problem", _p("(:domain d)", "(:domain other)").replace("(define", "§(define", 1),
     "problem is for domain 'other'"),
    ("init-not-ground", "problem", _p("(:init (free))", "(:init (free) §(at ?x))"), "must be ground"),
    ("is-violated-unknown", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize §(is-violated nope)))"),
     "unknown preference 'nope'"),
    ("unknown-section", "domain", _d("(:predicates", "§(:predicate"), "unknown domain section ':predicate'"),
    ("or-in-effect", "domain", _d("(and (holding ?t) (not (free)))", "(and §(or (holding ?t)) (not (free)))"),
     "not allowed in an effect"),
    ("trajectory-in-goal", "problem", _p("(:goal (holding hammer))", "(:goal §(sometime (holding hammer)))"),
     "allowed only in ':constraints'"),
    ("dangling-dash", "problem", _p("bolt - part)", "bolt §-)"), "expected a type after '-'"),
    ("misspelt-action-field", "domain", _d(":precondition", "§:precondtion"), "expected ':parameters'"),
    ("goal-undeclared-object", "problem", _p("(:goal (holding hammer))", "(:goal §(holding hamer))"),
     "undeclared object or constant 'hamer'"),
    ("problem-given-as-domain", "domain", "§" + PROBLEM, "expected a domain file"),
]


def _place(text: str | bytes) -> tuple[bytes, int, int]:
    """Remove the '§' marker; (bytes, line, column) of where it was (1:1 for binary cases)."""
    if isinstance(text, bytes):
        if b"\xff" in text:
            before = text.split(b"\xff")[0]
            return text, before.count(b"\n") + 1, len(before.rsplit(b"\n", 1)[-1]) + 1
        return text, 1, 1
    before, _, after = text.partition("§")
    line = before.count("\n") + 1
    col = len(before.rsplit("\n", 1)[-1]) + 1
    return (before + after).encode(), line, col


def test_suite_has_at_least_25_cases() -> None:
    assert len(CASES) >= 25


@pytest.mark.parametrize(("name", "kind", "text", "fragment"), CASES, ids=[c[0] for c in CASES])
def test_rejects_malformed_file_at_exact_position(tmp_path: Path, name: str, kind: str, text: str | bytes,
                                                  fragment: str) -> None:
    data, line, col = _place(text)
    bad = tmp_path / f"{name}.pddl"
    bad.write_bytes(data)
    if kind == "domain":
        args = ["check", str(bad)]
    else:
        (tmp_path / "domain.pddl").write_text(DOMAIN)
        args = ["check", str(tmp_path / "domain.pddl"), str(bad)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [x for x in result.stderr.splitlines() if x.strip()]
    assert lines, "no error printed"
    assert all(": error: " in x for x in lines)
    first = lines[0]
    assert first.startswith(f"{bad}:{line}:{col}: error: "), first
    assert fragment in first, first
    assert "Traceback" not in result.output


def test_valid_files_pass(tmp_path: Path) -> None:
    (tmp_path / "d.pddl").write_text(DOMAIN)
    (tmp_path / "p.pddl").write_text(PROBLEM)
    result = CliRunner().invoke(app, ["check", str(tmp_path / "d.pddl"), str(tmp_path / "p.pddl")])
    assert result.exit_code == 0, result.output


def test_reports_several_errors_at_once(tmp_path: Path) -> None:
    text = _d("(and (free) (not", "(and (fre) (at ?x) (holding base) (not")
    (tmp_path / "d.pddl").write_text(text)
    result = CliRunner().invoke(app, ["check", str(tmp_path / "d.pddl")])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 3
    assert "undeclared predicate 'fre'" in lines[0]
    assert "unbound variable '?x'" in lines[1]
    assert "type mismatch" in lines[2]


def test_missing_file_is_bad_input(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["check", str(tmp_path / "nope.pddl")])
    assert result.exit_code == 2
    assert "cannot read" in result.stderr
