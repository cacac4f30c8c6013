"""Malformed PDDL: `pad check` exits 2 with one `file:line:col: error: message` line per error;
sloppy PDDL that VAL and Fast Downward accept is a `warning` (exit 0), an error under --strict.

Each case marks the expected position with '§' (removed before writing the file).
"""

from __future__ import annotations

import re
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
    ("duplicate-object", "problem", _p("bolt - part)", "bolt §bolt - part)"), "object 'bolt' declared twice"),
    ("object-undeclared-type", "problem", _p("bolt - part)", "§bolt - prat)"), "undeclared type 'prat'"),
    ("unknown-requirement", "domain", _d(":strips :typing", ":strips §:typo :typing"), "unknown requirement ':typo'"),
    ("domain-name-mismatch", "problem", _p("(:domain d)", "(:domain §other)"), "problem is for domain 'other'"),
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
    # every other message the reader and the checker can give (see test_every_message_has_a_case)
    ("list-as-name", "domain", _d("(define (domain d)", "(define (domain §(d))"), "expected domain name, got a list"),
    ("bad-domain-name", "domain", _d("(define (domain d)", "(define (domain §9d)"), "invalid domain name"),
    ("define-without-name", "domain", "(define §(domain))", "expected '(domain NAME)'"),
    ("define-of-what", "domain", "(define (§thing d))", "expected 'domain' or 'problem' after 'define'"),
    ("bare-word-section", "domain", _d("(:predicates", "§oops (:predicates"), "expected a section such as"),
    ("section-without-colon", "domain", _d("(:predicates", "§(predicates"), "expected a section keyword"),
    ("dash-first", "problem", _p("hammer - tool", "§- tool hammer - tool"), "'-' with no object before it"),
    ("list-in-typed-list", "problem", _p("hammer - tool", "§(hammer) - tool"), "expected a object name, got a list"),
    ("parameter-not-variable", "domain", _d("(?t - tool)", "(§t - tool)"), "expected a variable like '?x'"),
    ("bad-object-name", "problem", _p("hammer - tool", "§h@mmer - tool"), "invalid object name"),
    ("bad-type-list", "domain", _d("(?t - tool)", "(?t - §(tool))"), "expected a type name or '(either"),
    ("bad-type-name", "domain", _d("(?t - tool)", "(?t - §t@ol)"), "invalid type name"),
    ("formula-word", "domain", _d("(and (free) (not (holding ?t)))", "§free"), "expected a formula in parentheses"),
    ("formula-head-list", "domain", _d("(and (free) (not", "(and §((free)) (not"), "expected a predicate or connective"),
    ("not-two-args", "domain", _d("(not (holding ?t))", "§(not (holding ?t) (free))"), "'not' takes 1 formula"),
    ("imply-one-arg", "domain", _d("(and (free) (not", "(and §(imply (free)) (not"), "'imply' takes 2 formulas"),
    ("exists-no-vars", "domain", _d("(and (free) (not", "(and §(exists (free)) (not"), "'exists' takes '(?vars"),
    ("nested-preference", "problem", _p("(:goal (holding hammer))", "(:goal (or §(preference g (free))))"),
     "a preference is allowed only at the top"),
    ("preference-three-args", "problem", _p("(:goal (holding hammer))", "(:goal §(preference g (free) (free)))"),
     "'preference' takes an optional name and a formula"),
    ("compare-one-arg", "domain", _d("(and (free) (not", "(and §(< 1) (not"), "'<' takes 2 arguments"),
    ("trajectory-arity", "problem",
     _p("(:goal (holding hammer))", "(:goal (holding hammer))\n  (:constraints §(always (free) (free)))"),
     "'always' takes 1 arguments"),
    ("within-needs-number", "problem",
     _p("(:goal (holding hammer))", "(:goal (holding hammer))\n  (:constraints (within §soon (free)))"),
     "'within' expects a number here"),
    ("bad-predicate-name", "domain", _d("(and (free) (not", "(and (§fr@e) (not"), "invalid predicate name"),
    ("list-as-term", "domain", _d("(not (holding ?t))", "(not (holding §(?t)))"), "expected a term"),
    ("bad-term", "domain", _d("(not (holding ?t))", "(not (holding §t@))"), "invalid term"),
    ("bad-number", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize §@))"),
     "expected a number or numeric expression"),
    ("empty-numeric", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize §()))"),
     "expected a numeric expression"),
    ("plus-one-arg", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize (§+ 1)))"), "'+' needs 2 or more"),
    ("is-violated-two", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize (§is-violated a b)))"),
     "'is-violated' takes one preference name"),
    ("effect-word", "domain", _d("(and (holding ?t) (not (free)))", "§free"), "expected an effect in parentheses"),
    ("effect-head-list", "domain", _d("(and (holding ?t) (not (free)))", "(and §((free)))"),
     "expected a predicate or 'and'"),
    ("effect-not-two", "domain", _d("(not (free)))", "§(not (free) (free)))"), "'not' in an effect takes one atom"),
    ("effect-not-list", "domain", _d("(not (free)))", "(not §((free))))"), "expected an atom after 'not'"),
    ("effect-forall-vars", "domain", _d("(not (free)))", "§(forall (free)))"), "'forall' effect takes"),
    ("when-one-arg", "domain", _d("(not (free)))", "§(when (free)))"), "'when' takes a condition and an effect"),
    ("increase-word", "domain", _d("(not (free)))", "§(increase cost 1))"), "'increase' takes a function"),
    ("durative-action", "domain", _d("(:action pick", "§(:durative-action go) (:action pick"),
     "':durative-action' is not supported"),
    ("objects-in-domain", "domain", _d("(:predicates", "§(:objects x) (:predicates"), "belongs in a problem"),
    ("bad-derived", "domain", _d("(:action pick", "§(:derived (free)) (:action pick"), "expected '(:derived"),
    ("requirement-word", "domain", _d(":strips :typing", ":strips §strips :typing"), "expected a requirement"),
    ("predicate-word", "domain", _d("(free))", "(free) §free)"), "expected a predicate declaration"),
    ("function-type", "domain", _d("(:action pick", "(:functions (f) - §object) (:action pick"),
     "only numeric functions"),
    ("function-word", "domain", _d("(:action pick", "(:functions §f) (:action pick"),
     "expected a function declaration"),
    ("constraints-two", "domain", _d("(:action pick", "(§:constraints (free) (free)) (:action pick"),
     "':constraints' takes one formula"),
    ("action-no-name", "domain", _d("(:action pick", "§(:action) (:action pick"), "expected '(:action NAME"),
    ("field-no-value", "domain", DOMAIN.rstrip()[:-1] + "\n  (:action drop §:parameters))\n", "has no value"),
    ("field-twice", "domain", _d(":effect (and", "§:parameters () :effect (and"), "given twice"),
    ("parameters-word", "domain", _d(":parameters (?t - tool)", ":parameters §t"), "':parameters' takes a list"),
    ("domain-two-names", "problem", _p("(:domain d)", "§(:domain d e)"), "expected '(:domain NAME)'"),
    ("goal-two", "problem", _p("(:goal (holding hammer))", "(§:goal (free) (free))"), "':goal' takes one formula"),
    ("metric-direction", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (§:metric lower (f)))"),
     "expected '(:metric minimize|maximize EXPR)'"),
    ("action-in-problem", "problem", _p("(:init", "§(:action x) (:init"), "belongs in a domain"),
    ("unknown-problem-section", "problem", _p("(:init", "§(:start) (:init"), "unknown problem section"),
    ("no-domain-section", "problem", PROBLEM.replace("(define", "§(define", 1).replace("  (:domain d)\n", ""),
     "missing '(:domain NAME)'"),
    ("init-word", "problem", _p("(:init (free))", "(:init (free) §free)"), "expected an initial fact"),
    ("init-value-word", "problem", _p("(:init (free))", "(:init (free) (= (f) §x))"),
     "expected a number as the initial value"),
    ("timed-initial-literal", "problem", _p("(:init (free))", "(:init (free) (§at 3 (free)))"),
     "timed initial literals"),
    ("not-in-init", "problem", _p("(:init (free))", "(:init (free) (§not (free)))"), "is not allowed in ':init'"),
    ("type-cycle", "domain", _d("(:types part tool)", "(:types §part - tool tool - part)"), "its own ancestor"),
    ("derived-arity", "domain", _d("(:action pick", "(:derived §(free ?x) (free)) (:action pick"),
     "'free' is declared with 0 argument(s)"),
    ("derived-negation-cycle", "domain",
     _d("(free))", "(free) (odd))\n  (:derived §(odd) (not (odd)))").replace(":negative-preconditions",
                                                                         ":negative-preconditions :derived-predicates"),
     "depends on its own negation"),
    ("duplicate-parameter", "domain", _d("(?t - tool)", "(?t §?t - tool)"), "parameter '?t' of action 'pick'"),
    ("derived-in-effect", "domain",
     _d("(free))", "(free) (ready))\n  (:derived (ready) (free))").replace("(and (holding ?t) (not (free)))",
                                                                        "(and §(ready) (not (free)))"),
     "derived predicate 'ready' cannot be an effect"),
    ("derived-in-init", "problem", _p("(:init (free))", "(:init §(ready))"),
     "derived predicate 'ready' cannot be an initial fact"),
    ("equality-effect", "domain", _d("(and (holding ?t) (not (free)))", "(and §(= ?t ?t) (not (free)))"),
     "equality cannot be an effect"),
    ("equality-arity", "domain", _d("(and (free) (not", "(and §(= ?t) (not"), "'=' takes 2 terms"),
    ("before-as-predicate", "domain", _d("(and (free) (not", "(and §(before) (not"), "'before' is not PDDL 3.0"),
    ("undeclared-function", "problem",
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize §(cost)))"),
     "undeclared function 'cost'"),
    ("function-arity", "problem",
     _d("(:action pick", "(:functions (cost ?t - tool)) (:action pick") and
     _p("(:goal (holding hammer)))", "(:goal (holding hammer))\n  (:metric minimize §(cost)))"),
     "undeclared function 'cost'"),
]

#: Messages reached only through a domain and a problem together (the problem case's domain differs).
DOMAIN_FOR = {
    "derived-in-init": _d("(free))", "(free) (ready))\n  (:derived (ready) (free))").replace(
        ":negative-preconditions", ":negative-preconditions :derived-predicates"),
}

# (id, "domain"|"problem", text with '§' at the warning, fragment): exit 0 with a warning line, and
# exit 2 with an error at the same position under --strict.
WARNINGS: list[tuple[str, str, str, str]] = [
    ("duplicate-type", "domain", _d("(:types part tool)", "(:types part tool §part)"), "type 'part' declared twice"),
    ("two-parents", "domain", _d("(:types part tool)", "(:types part tool - object §part - tool)"),
     "a subtype of both 'object' and 'tool'"),
    ("undeclared-parent", "domain", _d("(:types part tool)", "(:types §part - thing tool)"),
     "type 'thing' (parent of 'part') is not declared"),
    ("repeated-predicate-parameter", "domain", _d("(at ?p - part)", "(at ?p §?p - part)"),
     "parameter '?p' of predicate 'at' declared twice"),
    ("glued-variable", "domain", _d("(not (holding ?t))", "(not (holding§?t))"), "no space before '?t'"),
    ("undeclared-derived", "domain",
     _d("(:action pick", "(:derived §(ready) (free)) (:action pick").replace(
         ":negative-preconditions", ":negative-preconditions :derived-predicates"),
     "derived predicate 'ready' is not declared"),
    ("derived-needs-requirement", "domain", _d("(free))", "(free) (ready))\n  (:derived §(ready) (free))"),
     "needs requirement ':derived-predicates'"),
    ("or-needs-requirement", "domain", _d("(and (free) (not", "(and §(or (free) (free)) (not"),
     ":disjunctive-preconditions"),
    ("not-needs-requirement", "domain",
     _d(" :negative-preconditions", "").replace("(and (free) (not", "(and (free) §(not"), ":negative-preconditions"),
    ("equality-needs-requirement", "domain", _d("(and (free) (not", "(and §(= ?t ?t) (not"), ":equality"),
    ("forall-needs-requirement", "domain", _d("(and (free) (not", "(and §(forall (?x - part) (at ?x)) (not"),
     ":universal-preconditions"),
    ("functions-need-requirement", "domain", _d("(:action pick", "(:functions §(total-cost)) (:action pick"),
     "':functions' needs requirement ':numeric-fluents'"),
    ("total-cost-needs-requirement", "domain",
     _d(":strips :typing", ":strips :typing").replace(
         "(:action pick", "(:functions (total-cost)) (:action pick").replace(
         "(not (free)))", "(not (free)) §(increase (total-cost) 1))"), ":action-costs"),
    ("typing-needs-requirement", "domain", _d(":strips :typing", ":strips").replace("(:types part", "(:types §part", 1),
     ":typing"),
    ("constraints-need-requirement", "problem",
     _p("(:goal (holding hammer))", "(:goal (holding hammer))\n  (:constraints §(sometime (free)))"),
     "needs requirement ':constraints'"),
    ("preference-needs-requirement", "problem", _p("(:goal (holding hammer))", "(:goal §(preference g (free)))"),
     "needs requirement ':preferences'"),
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


def _messages(template_source: str) -> list[str]:
    """The literal parts (longest chunk) of every message passed to ``self.err``/``self.warn``."""
    out = []
    for m in re.finditer(r"self\.(?:err|warn)\(\s*[^,]+,\s*((?:f?\"(?:[^\"\\\\]|\\\\.)*\"\s*)+)\)", template_source):
        literal = "".join(re.findall(r'f?"((?:[^"\\\\]|\\\\.)*)"', m.group(1)))
        chunks = [c for c in re.split(r"\{[^}]*\}", literal) if c.strip()]
        out.append(max(chunks, key=len) if chunks else literal)
    return out


def _first_lines(tmp_path: Path, cases: list[tuple[str, str, str | bytes, str]], *extra: str) -> list[str]:
    lines = []
    for name, kind, text, _ in cases:
        data, _, _ = _place(text)
        bad = tmp_path / f"{name}.pddl"
        bad.write_bytes(data)
        domain = tmp_path / f"{name}-domain.pddl"
        domain.write_text(DOMAIN_FOR.get(name, DOMAIN))
        args = ["check", str(bad)] if kind == "domain" else ["check", str(domain), str(bad)]
        result = CliRunner().invoke(app, [*args, *extra])
        lines += [x for x in result.stderr.splitlines() if ": error: " in x or ": warning: " in x]
    return lines


def test_every_message_has_a_case(tmp_path: Path) -> None:
    """Each message the reader and checker can give is produced by one of the cases above."""
    planner = Path(__file__).resolve().parents[2] / "planner"
    templates = [m for f in ("reader.py", "read_terms.py", "check.py") for m in _messages((planner / f).read_text())]
    assert len(templates) > 80  # the extraction found the calls
    produced = "\n".join(_first_lines(tmp_path, CASES) + _first_lines(tmp_path, WARNINGS))  # type: ignore[arg-type]
    missing = [t for t in templates if t.replace("\\'", "'") not in produced]
    assert not missing, missing


@pytest.mark.parametrize(("name", "kind", "text", "fragment"), CASES, ids=[c[0] for c in CASES])
def test_rejects_malformed_file_at_exact_position(tmp_path: Path, name: str, kind: str, text: str | bytes,
                                                  fragment: str) -> None:
    data, line, col = _place(text)
    bad = tmp_path / f"{name}.pddl"
    bad.write_bytes(data)
    if kind == "domain":
        args = ["check", str(bad)]
    else:
        (tmp_path / "domain.pddl").write_text(DOMAIN_FOR.get(name, DOMAIN))
        args = ["check", str(tmp_path / "domain.pddl"), str(bad)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [x for x in result.stderr.splitlines() if x.strip()]
    assert all(": error: " in x or ": warning: " in x for x in lines), lines
    errors = [x for x in lines if ": error: " in x]
    assert errors, "no error printed"
    first = errors[0]
    assert first.startswith(f"{bad}:{line}:{col}: error: "), first
    assert fragment in first, first
    assert "Traceback" not in result.output


@pytest.mark.parametrize(("name", "kind", "text", "fragment"), WARNINGS, ids=[c[0] for c in WARNINGS])
def test_sloppy_file_is_a_warning_and_an_error_under_strict(tmp_path: Path, name: str, kind: str, text: str,
                                                             fragment: str) -> None:
    data, line, col = _place(text)
    bad = tmp_path / f"{name}.pddl"
    bad.write_bytes(data)
    (tmp_path / "domain.pddl").write_text(DOMAIN)
    args = ["check", str(bad)] if kind == "domain" else ["check", str(tmp_path / "domain.pddl"), str(bad)]
    for strict, code, word in ((False, 0, "warning"), (True, 2, "error")):
        result = CliRunner().invoke(app, args + (["--strict"] if strict else []))
        assert result.exit_code == code, result.output
        lines = [x for x in result.stderr.splitlines() if fragment in x]
        assert lines and lines[0].startswith(f"{bad}:{line}:{col}: {word}: "), result.stderr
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
