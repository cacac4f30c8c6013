"""Faults as `pad execute --fault NAME@STEP` names them: checked against the plan before anything moves."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from domains.errors import InputError
from domains.skills import read_skill_script
from executor.grounding import ground
from executor.sim.faults import Fault, FaultSpec, _to_push, parse_fault
from pad.cli import app
from planner.plans import parse_plan

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = ROOT / "domains/assembly/domain.pddl"
PROBLEM = ROOT / "domains/assembly/problems/paper.pddl"
SCRIPT = ROOT / "domains/assembly/scenarios/paper.json"
PLAN = """(inserting bolt baseboard left-gripper)
(mount-tool hammer left-gripper workstation)
(hammering bolt baseboard hammer left-gripper)
(unmount-tool hammer left-gripper workstation)
(mount-tool wrench left-gripper workstation)
(wrenching bolt baseboard wrench left-gripper)
(unmount-tool wrench left-gripper workstation)
(aligning nut cp3 left-gripper)
(inserting screw cp4 left-gripper)
(mount-tool screwdriver left-gripper workstation)
(screwing screw cp4 screwdriver left-gripper)
"""


@pytest.fixture(scope="module")
def steps():
    return ground(parse_plan(PLAN), read_skill_script(SCRIPT))


def test_each_fault_names_what_it_acts_on(steps):
    assert parse_fault("slip@8", steps) == FaultSpec(Fault.SLIP, 8, "nut")
    assert parse_fault("tool-drop@2", steps) == FaultSpec(Fault.TOOL_DROP, 2, "hammer")
    assert parse_fault("tool-drop@3", steps).subject == "hammer"
    assert parse_fault("missing@9", steps).subject == "screw"
    assert parse_fault("UNDONE@1", steps) == FaultSpec(Fault.UNDONE, 1, "bolt")
    assert str(parse_fault("out-of-reach@9", steps)) == "out-of-reach@9"
    assert parse_fault("push@1", steps).subject == ""


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("bogus@1", "unknown fault 'bogus'; known: slip, push, tool-drop, out-of-reach, missing, undone"),
        ("slip@0", "step 0 is out of range: the plan has 11 steps"),
        ("slip@12", "step 12 is out of range"),
        ("slip", "expected NAME@STEP"),
        ("slip@x", "expected NAME@STEP"),
        ("slip@2", "slip needs an inserting or aligning step"),
        ("tool-drop@1", "tool-drop needs a mount-tool step or a step with a tool"),
        ("undone@2", "undone needs a step acting on a part"),
        ("push@11", "push needs a step with a part still to carry after it"),
    ],
)
def test_a_fault_that_does_not_fit_is_one_line(steps, text, says):
    with pytest.raises(InputError) as err:
        parse_fault(text, steps)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_push_chooses_among_parts_still_to_carry(steps):
    assert _to_push(steps, 1) == ["nut", "screw"]
    assert _to_push(steps, 8) == ["screw"]
    assert _to_push(steps, 9) == []


@pytest.mark.parametrize(("fault", "says"), [("nothing@1", "unknown fault"), ("slip@99", "out of range")])
def test_pad_execute_refuses_a_bad_fault_with_exit_2(tmp_path, fault, says):
    plan = tmp_path / "plan.txt"
    plan.write_text(PLAN)
    r = CliRunner().invoke(app, ["execute", str(DOMAIN), str(PROBLEM), str(plan), "--scripts", str(SCRIPT),
                                 "--replan", "--fault", fault])
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("pad: error: --fault") and says in lines[0]
