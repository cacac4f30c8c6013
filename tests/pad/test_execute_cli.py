"""`pad execute`: bad input is refused with one clear line and exit 2, before anything moves."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pad.cli import app

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = ROOT / "domains/assembly/domain.pddl"
PROBLEM = ROOT / "domains/assembly/problems/paper.pddl"
SCRIPTS = ROOT / "domains/assembly/scenarios/paper.json"
PLAN = """(inserting bolt baseboard left-gripper)
(mount-tool hammer left-gripper workstation)
(hammering bolt baseboard hammer left-gripper)
"""


def _run(tmp_path: Path, plan: str, *extra: str):
    p = tmp_path / "plan.txt"
    p.write_text(plan)
    return CliRunner().invoke(
        app, ["execute", str(DOMAIN), str(PROBLEM), str(p), "--scripts", str(SCRIPTS), *extra]
    )


def test_rejects_a_plan_for_another_domain(tmp_path):
    r = _run(tmp_path, "(stack a b)\n(unstack b a)\n")
    assert r.exit_code == 2
    assert "not an action of domain 'assembly'" in r.output and "Traceback" not in r.output


def test_rejects_a_plan_that_is_not_valid_for_the_problem(tmp_path):
    r = _run(
        tmp_path, "(hammering bolt baseboard hammer left-gripper)\n"
    )  # no tool mounted, not inserted
    assert r.exit_code == 2
    assert "not valid" in r.output


def test_rejects_a_step_without_a_learned_primitive(tmp_path):
    from domains.catalogue import load_catalogue
    from executor import teaching

    prims = teaching.train(load_catalogue(), ["hammering"], n_demos=3, seed=0)
    folder = tmp_path / "prims"
    prims["hammering"].save(folder / "hammering")
    r = _run(tmp_path, PLAN, "--primitives", str(folder))
    assert r.exit_code == 2
    assert "no learned primitive for 'inserting'" in r.output


def test_rejects_an_unreachable_target(tmp_path):
    data = json.loads(SCRIPTS.read_text())
    far = data["steps"][0]["state"]
    far["matrix"][0][3] = 2.0  # 2 m along the board: off the table, out of reach
    far["translation_mm"][0] = 2000.0
    scripts = tmp_path / "far.json"
    scripts.write_text(json.dumps(data))
    p = tmp_path / "plan.txt"
    p.write_text(PLAN)
    from domains.catalogue import load_catalogue
    from executor import teaching

    folder = tmp_path / "prims"
    for a, prim in teaching.train(
        load_catalogue(), ["inserting", "hammering"], n_demos=3, seed=0
    ).items():
        prim.save(folder / a)
    r = CliRunner().invoke(
        app,
        [
            "execute",
            str(DOMAIN),
            str(PROBLEM),
            str(p),
            "--scripts",
            str(scripts),
            "--primitives",
            str(folder),
        ],
    )
    assert r.exit_code == 2
    assert "out of the left arm's reach" in r.output


@pytest.mark.slow
def test_executes_the_hammering_script_and_writes_a_report(tmp_path):
    out = tmp_path / "report.json"
    r = _run(tmp_path, PLAN, "--json", "-o", str(out), "--export", str(tmp_path / "j.npz"))
    assert r.exit_code in (0, 1)
    report = json.loads(out.read_text())
    assert [s["step"] for s in report["steps"]][:1] == [1]
    assert (tmp_path / "j.npz").exists()


def test_rejects_an_empty_plan(tmp_path):
    r = _run(tmp_path, "; no steps\n")
    assert r.exit_code == 2
    assert "the plan has no steps" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        ("--export", "joints.csv", "expected a .npz file"),
        ("--export", "plan.txt/joints.npz", "is not a folder"),
        ("--render", "plan.txt", "is not a folder"),
        ("--out", ".", "is a folder"),
        ("--out", "plan.txt/r.json", "is not a folder"),
    ],
)
def test_rejects_an_output_path_before_anything_runs(tmp_path, monkeypatch, option, value, says):
    monkeypatch.chdir(tmp_path)
    r = _run(tmp_path, "(stack a b)\n", option, value)  # the plan is bad too: the option is checked first
    assert r.exit_code == 2, r.output
    assert option in r.output and says in r.output and "Traceback" not in r.output
    assert len([line for line in r.output.splitlines() if "error" in line]) == 1


def test_rejects_a_non_positive_trial_count(tmp_path):
    r = _run(tmp_path, PLAN, "--trials", "0")
    assert r.exit_code == 2 and "--trials" in r.output
