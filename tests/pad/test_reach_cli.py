"""`pad reach`: the reach of each arm in a scene, and the problem with those facts."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from pad.cli import app

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = ROOT / "domains/assembly/domain.pddl"
SCRIPTS = ROOT / "domains/assembly/scenarios/paper.json"


def test_the_right_arm_alone_gets_no_plan_and_no_false_fact(tmp_path: Path) -> None:
    prob = tmp_path / "right.pddl"
    r = CliRunner().invoke(app, ["reach", str(SCRIPTS), "--arms", "right", "--problem", str(prob),
                                 "--name", "right", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert "screw" not in out["reach"]["right-gripper"]
    assert {m["part"] for m in out["misses"]} >= {"screw"}
    text = prob.read_text()
    assert "left-gripper" not in text and "(gripper-can-reach right-gripper screw)" not in text
    r = CliRunner().invoke(app, ["plan", str(DOMAIN), str(prob)])
    assert r.exit_code == 1 and "unsolvable" in r.output


def test_bad_arms_are_refused(tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["reach", str(SCRIPTS), "--arms", "middle"])
    assert r.exit_code == 2 and "unknown arm 'middle'" in r.output


def test_learn_refuses_a_bad_scene_before_any_work(tmp_path: Path) -> None:
    bad = tmp_path / "scene.json"
    bad.write_text('{"format": "nope"}')
    r = CliRunner().invoke(app, ["learn", str(tmp_path / "demo"), "--out", str(tmp_path / "out"), "--scene", str(bad)])
    assert r.exit_code == 2 and "not a pad.scene/1 file" in r.output
    assert not (tmp_path / "out").exists()


def test_learn_states_the_reach_of_the_scene_it_writes(tmp_path: Path) -> None:
    from executor.scene_file import read_scene
    from pad.commands.learning import _reach

    scripts = tmp_path / "scripts.json"
    scripts.write_text(SCRIPTS.read_text())
    rm = _reach(scripts, None, 0, ["right"], None)
    assert list(rm.reach) == ["right-gripper"] and "screw" not in rm.reach["right-gripper"]
    assert "screw" in read_scene(tmp_path).placements  # the scene the facts hold for
    # the same scene again (as `pad check --scene` reads it): the same facts
    assert _reach(scripts, tmp_path, 0, ["right"], None).reach == rm.reach


def test_check_warns_where_a_reach_fact_contradicts_the_scene(tmp_path: Path) -> None:
    scene = tmp_path / "scene.json"
    r = CliRunner().invoke(app, ["reach", str(SCRIPTS), "--scene-out", str(scene)])
    assert r.exit_code == 0, r.output
    right = tmp_path / "right.pddl"
    right.write_text((ROOT / "domains/assembly/problems/paper.pddl").read_text().replace("left-gripper", "right-gripper"))
    r = CliRunner().invoke(app, ["check", str(DOMAIN), str(right), "--scene", str(scene), "--scripts", str(SCRIPTS)])
    assert r.exit_code == 0, r.output
    warned = [ln for ln in r.stderr.splitlines() if ": warning: " in ln]
    assert len(warned) == 2 and all(ln.startswith(f"{right}:") for ln in warned)
    assert "(gripper-can-reach right-gripper screw) contradicts the geometry" in r.stderr
    two = ROOT / "domains/assembly/problems/paper-two-arms.pddl"
    r = CliRunner().invoke(app, ["check", str(DOMAIN), str(two), "--scene", str(scene), "--scripts", str(SCRIPTS)])
    assert r.exit_code == 0 and ": warning: " not in r.stderr
    r = CliRunner().invoke(app, ["check", str(DOMAIN), "--scene", str(scene)])
    assert r.exit_code == 2 and "--scene needs a problem file" in r.output
