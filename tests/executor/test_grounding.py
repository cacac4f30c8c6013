"""Plan steps -> skills: objects, arm, goal state S'i from the scripts; clear errors otherwise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from domains.errors import ExecutionError
from domains.skills import read_skill_script
from executor.grounding import check_primitives, ground
from planner.plans import parse_plan

PAPER = Path(__file__).resolve().parents[2] / "domains/assembly/scenarios/paper.json"


@pytest.fixture(scope="module")
def script():
    return read_skill_script(PAPER)


def test_grounds_tool_and_composite_reference_steps(script):
    steps = ground(
        parse_plan(
            "(mount-tool screwdriver left-gripper workstation)\n"
            "(screwing screw cp4 screwdriver left-gripper)"
        ),
        script,
    )
    assert (
        steps[0].action == "mount-tool"
        and steps[0].tool == "screwdriver"
        and steps[0].arm == "left"
    )
    s = steps[1]
    assert (s.part, s.reference, s.frame, s.tool) == ("screw", "cp4", "baseboard", "screwdriver")
    assert np.allclose(s.goal[:3, 3], [-0.045, 0.0, -0.051])


def test_rejects_an_action_without_a_robot_skill(script):
    with pytest.raises(ExecutionError, match="no robot skill for 'juggling'"):
        ground(parse_plan("(juggling bolt baseboard left-gripper)"), script)


def test_rejects_a_step_the_scripts_do_not_know(script):
    with pytest.raises(ExecutionError, match="step 1"):
        ground(parse_plan("(inserting nut baseboard left-gripper)"), script)


def test_rejects_an_unknown_gripper(script):
    with pytest.raises(ExecutionError, match="unknown gripper"):
        ground(parse_plan("(inserting bolt baseboard tentacle)"), script)


def test_names_the_step_without_a_learned_primitive(script):
    steps = ground(parse_plan("(inserting bolt baseboard left-gripper)"), script)
    with pytest.raises(ExecutionError, match="no learned primitive for 'inserting'"):
        check_primitives(steps, {"hammering": object()})
