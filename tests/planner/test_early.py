"""planner.early: which command lines start Fast Downward before the CLI loads, and the run's fate."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner import early
from planner.fast_downward import downward_dir

REPO = Path(__file__).resolve().parents[2]
DOMAIN = REPO / "domains" / "assembly" / "domain.pddl"
PROBLEM = REPO / "domains" / "assembly" / "problems" / "paper.pddl"


def words(*args: str) -> tuple[Path, Path, float] | None:
    return early.plan_words(list(args))


def test_a_default_plan_is_recognised() -> None:
    d, p = str(DOMAIN), str(PROBLEM)
    assert words("plan", d, p) == (DOMAIN, PROBLEM, 60.0)
    assert words("-q", "--seed", "3", "plan", d, p, "--timeout", "20", "-o", "x.plan", "--json") == (DOMAIN, PROBLEM,
                                                                                                    20.0)
    assert words("plan", d, p, "--timeout=7.5", "--planner=fast-downward", "--no-optimise", "-vv") == (DOMAIN, PROBLEM,
                                                                                                      7.5)


@pytest.mark.parametrize("extra", [["--optimal"], ["--anytime"], ["--planner", "pyperplan"], ["--planner=up:x"],
                                   ["--help"], ["--timeout", "nan"], ["--timeout", "-1"], ["--timeout", "x"],
                                   ["--bogus"], ["third"], ["--timeout"]])
def test_anything_else_is_not(extra: list[str]) -> None:
    assert words("plan", str(DOMAIN), str(PROBLEM), *extra) is None


def test_other_commands_and_missing_files_are_not() -> None:
    assert words("check", str(DOMAIN), str(PROBLEM)) is None
    assert words("--verbose-ish", "plan", str(DOMAIN), str(PROBLEM)) is None
    assert words("plan", str(DOMAIN), "missing.pddl") is None
    assert words("plan", str(DOMAIN)) is None
    assert words() is None


def test_only_the_pad_command_starts_a_run() -> None:
    assert early.is_pad_command("/usr/bin/pad") and early.is_pad_command(str(REPO / "pad" / "__main__.py"))
    assert not early.is_pad_command("/usr/bin/pytest")
    early.start(["/usr/bin/pytest", "plan", str(DOMAIN), str(PROBLEM)])
    assert early.claim(DOMAIN, PROBLEM, 10.0) is None


TINY_DOMAIN = """(define (domain lights) (:requirements :strips)
  (:predicates (on ?x) (off ?x))
  (:action switch :parameters (?x) :precondition (off ?x) :effect (and (on ?x) (not (off ?x)))))
"""
TINY_PROBLEM = """(define (problem two) (:domain lights) (:objects a b) (:init (off a) (off b))
  (:goal (and (on a) (on b))))
"""


@pytest.mark.skipif(downward_dir() is None, reason="Fast Downward not installed")
def test_a_run_on_other_files_is_cancelled(tmp_path: Path) -> None:
    d, p = tmp_path / "d.pddl", tmp_path / "p.pddl"
    d.write_text(TINY_DOMAIN)
    p.write_text(TINY_PROBLEM)
    early.start(["/x/pad", "plan", str(d), str(p), "--timeout", "30"])
    assert early.claim(d, d, 10.0) is None  # not these files: cancelled
    early.start(["/x/pad", "plan", str(d), str(p), "--timeout", "30"])
    run = early.claim(d, p, 10.0)
    assert run is not None
    try:
        result = run.finish()
        assert result.status.value == "solved" and sorted(result.steps) == [("switch", ("a",)), ("switch", ("b",))]
    finally:
        run.cancel()


def test_the_command_plans_as_in_process(tmp_path: Path) -> None:
    """`python -m pad plan` (which starts Fast Downward early) prints the plan the CLI runner prints."""
    from typer.testing import CliRunner

    from pad.cli import app

    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "pad", "plan", str(DOMAIN), str(PROBLEM), "--timeout", "60"],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    inside = CliRunner().invoke(app, ["plan", str(DOMAIN), str(PROBLEM), "--timeout", "60"])
    assert proc.returncode == inside.exit_code == 0, proc.stderr
    assert proc.stdout == inside.stdout
    assert not list(Path(tmp_path).iterdir())
