"""`pad plan|validate|check` on bad options and malformed plans: exit 2 with one line, before work."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pad.cli import app

MINI = Path(__file__).parent / "fixtures" / "mini"
runner = CliRunner()
TASK = [str(MINI / "domain.pddl"), str(MINI / "problem.pddl")]


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0"])
def test_plan_refuses_a_timeout_that_is_no_positive_number(value: str) -> None:
    res = runner.invoke(app, ["plan", *TASK, "--timeout", value])
    assert res.exit_code == 2, res.output
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "--timeout" in lines[0], lines


@pytest.mark.parametrize("where", ["folder", "proc", "file-as-folder"])
def test_plan_refuses_an_output_it_cannot_write_before_planning(where: str, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = {"folder": tmp_path, "proc": Path("/proc/x.plan"), "file-as-folder": blocker / "x.plan"}[where]
    res = runner.invoke(app, ["plan", *TASK, "-o", str(out), "--planner", "fast-downward"])
    assert res.exit_code == 2, res.output
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "--out" in lines[0] and "Traceback" not in res.output, lines
    assert not list(tmp_path.glob(".*.tmp"))


def test_validate_unknown_action_is_malformed_input_at_its_position() -> None:
    plan = MINI / "bad-unknown-action.plan"
    res = runner.invoke(app, ["validate", *TASK, str(plan)])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith(f"{plan}:2:2: error: unknown action 'fly'"), res.stderr


def test_validate_wrong_type_is_malformed_input() -> None:
    plan = MINI / "bad-wrong-type.plan"
    res = runner.invoke(app, ["validate", *TASK, str(plan)])
    assert res.exit_code == 2 and ": error: " in res.stderr, res.output


def test_validate_broken_precondition_is_a_negative_answer() -> None:
    res = runner.invoke(app, ["validate", *TASK, str(MINI / "bad-precondition.plan")])
    assert res.exit_code == 1 and res.stdout.startswith("invalid plan: step "), res.output


def test_validate_empty_plan_names_the_initial_state(tmp_path: Path) -> None:
    empty = tmp_path / "empty.plan"
    empty.write_text("; nothing to do\n")
    res = runner.invoke(app, ["validate", *TASK, str(empty)])
    assert res.exit_code == 1
    assert "step 1" not in res.stdout
    assert res.stdout.startswith("invalid plan: the empty plan: the goal does not hold in the initial state"), res.stdout


def test_problem_for_another_domain_points_at_its_domain_line(tmp_path: Path) -> None:
    problem = tmp_path / "p.pddl"
    problem.write_text((MINI / "problem.pddl").read_text().replace("(:domain ", "(:domain other-", 1))
    res = runner.invoke(app, ["check", TASK[0], str(problem)])
    assert res.exit_code == 2
    text = problem.read_text()
    line = text[: text.index("(:domain")].count("\n") + 1
    col = text.splitlines()[line - 1].index("other-") + 1
    assert res.stderr.startswith(f"{problem}:{line}:{col}: error: problem is for domain"), res.stderr


@pytest.mark.parametrize("command", ["plan", "validate", "check"])
def test_errors_with_json_are_one_object_on_stdout(tmp_path: Path, command: str) -> None:
    bad = tmp_path / "d.pddl"
    bad.write_text("(define (domain d) (:predicates (p)) (:action a :parameters () :effect (q)))\n")
    extra = [str(MINI / "good.plan")] if command == "validate" else []
    res = runner.invoke(app, [command, str(bad), TASK[1], *extra, "--json"])
    assert res.exit_code == 2
    obj = json.loads(res.stdout)
    assert obj["exit_code"] == 2 and obj["file"] == str(bad) and obj["line"] == 1 and obj["col"] == 72
    assert obj["error"].startswith("undeclared predicate 'q'")


def test_optimal_and_anytime_exclude_each_other() -> None:
    res = runner.invoke(app, ["plan", *TASK, "--optimal", "--anytime"])
    assert res.exit_code == 2 and "exclude" in res.stderr
