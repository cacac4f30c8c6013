"""`pad check|fmt|plan|validate|planners`: output shapes and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pad.cli import app

DOMAIN = """(define (domain t)
  (:requirements :strips :typing :negative-preconditions :constraints)
  (:types part)
  (:predicates (done ?p - part))
  (:action work :parameters (?p - part) :precondition (not (done ?p)) :effect (done ?p)))
"""
PROBLEM = """(define (problem t1) (:domain t)
  (:objects a b - part)
  (:init)
  (:goal (and (done a) (done b)))
  (:constraints (sometime-before (done a) (done b))))
"""
runner = CliRunner()


@pytest.fixture()
def task(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "d.pddl").write_text(DOMAIN)
    (tmp_path / "p.pddl").write_text(PROBLEM)
    return tmp_path / "d.pddl", tmp_path / "p.pddl"


def test_plan_prints_steps_then_cost_and_writes_plan_file(task: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "out.plan"
    res = runner.invoke(app, ["plan", str(task[0]), str(task[1]), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines() == ["(work b)", "(work a)", "; cost = 2 (unit cost)"]
    assert out.read_text() == res.stdout


def test_plan_json_shape(task: tuple[Path, Path]) -> None:
    res = runner.invoke(app, ["plan", str(task[0]), str(task[1]), "--json", "--planner", "pyperplan"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert {"status", "planner", "plan", "cost", "time_s"} <= set(obj)
    assert obj["status"] == "solved" and obj["planner"] == "pyperplan"
    assert obj["plan"] == ["(work b)", "(work a)"] and obj["cost"] == 2


def test_plan_unsolvable_exits_1(task: tuple[Path, Path], tmp_path: Path) -> None:
    bad = tmp_path / "u.pddl"
    bad.write_text(PROBLEM.replace("(sometime-before (done a) (done b))",
                                   "(and (sometime-before (done a) (done b)) (sometime-before (done b) (done a)))"))
    res = runner.invoke(app, ["plan", str(task[0]), str(bad), "--json"])
    assert res.exit_code == 1
    assert json.loads(res.stdout)["status"] == "unsolvable"


def test_plan_timeout_exits_3(task: tuple[Path, Path]) -> None:
    res = runner.invoke(app, ["plan", str(task[0]), str(task[1]), "--timeout", "0.01", "--json"])
    assert res.exit_code == 3
    assert json.loads(res.stdout)["status"] == "timeout"


def test_plan_unknown_planner_exits_2_listing_known(task: tuple[Path, Path]) -> None:
    res = runner.invoke(app, ["plan", str(task[0]), str(task[1]), "--planner", "fdd"])
    assert res.exit_code == 2
    assert "unknown planner 'fdd'; known: fast-downward, pyperplan" in res.stderr


def test_validate_json_valid_and_invalid(task: tuple[Path, Path], tmp_path: Path) -> None:
    good = tmp_path / "good.plan"
    good.write_text("(work b)\n(work a)\n")
    res = runner.invoke(app, ["validate", str(task[0]), str(task[1]), str(good), "--json"])
    assert res.exit_code == 0
    assert json.loads(res.stdout).items() >= {"valid": True, "metric": 2.0, "violated": [], "failure": None}.items()
    bad = tmp_path / "bad.plan"
    bad.write_text("(work a)\n(work b)\n")
    res = runner.invoke(app, ["validate", str(task[0]), str(task[1]), str(bad), "--json"])
    assert res.exit_code == 1
    obj = json.loads(res.stdout)
    assert obj["valid"] is False and obj["failure"]["step"] == 1
    assert "sometime-before" in obj["failure"]["reason"]


def test_validate_malformed_plan_exits_2(task: tuple[Path, Path], tmp_path: Path) -> None:
    bad = tmp_path / "bad.plan"
    bad.write_text("(work a\n")
    res = runner.invoke(app, ["validate", str(task[0]), str(task[1]), str(bad)])
    assert res.exit_code == 2
    assert f"{bad}:1:1: error:" in res.stderr


def test_planners_json_lists_registry() -> None:
    res = runner.invoke(app, ["planners", "--json"])
    assert res.exit_code == 0
    rows = json.loads(res.stdout)
    names = [r["name"] for r in rows]
    assert names[:2] == ["fast-downward", "pyperplan"]
    assert all({"name", "installed", "features"} <= set(r) for r in rows)
    assert ":negative-preconditions" not in rows[1]["features"]


def test_fmt_check_write_and_refusal(tmp_path: Path) -> None:
    f = tmp_path / "d.pddl"
    f.write_text(DOMAIN)
    assert runner.invoke(app, ["fmt", "--check", str(f)]).exit_code == 1
    assert runner.invoke(app, ["fmt", "--write", str(f)]).exit_code == 0
    assert f.read_text() != DOMAIN
    assert runner.invoke(app, ["fmt", "--check", str(f)]).exit_code == 0
    broken = tmp_path / "b.pddl"
    broken.write_text("(define (domain x)\n")
    res = runner.invoke(app, ["fmt", "--write", str(broken)])
    assert res.exit_code == 2 and broken.read_text() == "(define (domain x)\n"
    assert not list(tmp_path.glob("*.tmp*"))


def test_fmt_prints_canonical_text(tmp_path: Path) -> None:
    f = tmp_path / "d.pddl"
    f.write_text(DOMAIN)
    res = runner.invoke(app, ["fmt", str(f)])
    assert res.exit_code == 0 and res.stdout.startswith("(define (domain t)\n  (:requirements")


def test_check_json_lists_errors(tmp_path: Path) -> None:
    f = tmp_path / "d.pddl"
    f.write_text(DOMAIN.replace(":effect (done ?p)", ":effect (done ?p ?p)"))
    res = runner.invoke(app, ["check", str(f), "--json"])
    assert res.exit_code == 2
    obj = json.loads(res.stdout)
    assert obj["ok"] is False and obj["errors"][0]["line"] == 5


def test_check_passes_on_bundled_domain_and_paper_problem(repo_root: Path) -> None:
    prob = repo_root / "domains/assembly/problems/paper.pddl"
    if not prob.exists():
        pytest.skip("paper problem not in the repo yet")
    res = runner.invoke(app, ["check", str(repo_root / "domains/assembly/domain.pddl"), str(prob)])
    assert res.exit_code == 0, res.output
