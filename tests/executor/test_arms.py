"""Two arms: clearance between them, parking the idle one, motions checked before they run."""

from __future__ import annotations

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.se3 import rot_x_T, trans
from executor.arms import PARK_CLEARANCE, densify
from executor.clearance import arm_contacts
from executor.reach import ReachModel
from executor.sim.scene import random_setup
from executor.skills import Cell
from robots import baxter


@pytest.fixture()
def cell() -> Cell:
    cat = load_catalogue()
    setup = random_setup(cat, ["baseboard", "bolt", "hammer"], np.random.default_rng(0))
    return Cell(cat, setup, {}, robot=baxter.load(), seed=0)


def _home(cell: Cell, arm: str) -> np.ndarray:
    assert cell.world.robot is not None
    return np.asarray(cell.world.robot.arms[arm].home, dtype=float)


def test_a_mounted_tool_moves_with_its_arm(cell: Cell) -> None:
    c = cell.coordinator
    assert c is not None
    home = {a: _home(cell, a) for a in cell.world.arms}
    bare = c.clearance.between(home, "left", "right")
    cell.world.mount("right", "hammer", cell.mount_pose("right", "hammer"))
    assert c.clearance.held("right") == "hammer"
    assert c.clearance.between(home, "left", "right") < bare  # the hammer reaches towards the left arm


def test_the_idle_arm_parks_clear_of_the_working_arms_configurations(cell: Cell) -> None:
    c = cell.coordinator
    assert c is not None
    # the left arm will reach across the board towards the right side
    inward = _home(cell, "left") + np.array([-0.9, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    cell.drivers["right"].move_joints(_home(cell, "right"), 1.0)  # both arms at home first
    out = c.prepare("left", [inward])
    assert out.ok, out.detail
    assert c.clearance.between({"left": inward}, "left", "right") >= PARK_CLEARANCE


def test_a_motion_into_the_other_arm_is_refused_or_replanned_before_it_runs(cell: Cell) -> None:
    c = cell.coordinator
    assert c is not None and cell.world.robot is not None
    left, right = cell.drivers["left"], cell.drivers["right"]
    model = ReachModel(cell.world.robot)
    right.move_joints(_home(cell, "right"), 1.0)
    # the left gripper waits above the board's centre; the right one goes next to it
    q_left = model.joints("left", trans(0.65, 0.03, 0.0) @ rot_x_T(np.pi))
    q = model.joints("right", trans(0.65, -0.01, 0.0) @ rot_x_T(np.pi))
    assert q_left is not None and q is not None
    assert left.move_joints(q_left, 1.5).ok
    path = densify(np.vstack([right.q(), q]))
    assert c.clearance.along("right", path, "left").distance < 0.01
    verdict = c.check_motion("right", path)
    if verdict.ok:  # re-planned: the left arm parked out of the way first
        assert c.replanned == 1
        assert c.clearance.along("right", path, "left").distance >= 0.01
    else:
        assert verdict.cause == "collision" and "would pass" in verdict.detail and "left arm" in verdict.detail
    assert not arm_contacts(cell.world)


def test_reach_rejects_configurations_against_the_robots_body() -> None:
    robot = baxter.load()
    model = ReachModel(robot)
    home = np.asarray(robot.arms["right"].home, dtype=float)
    assert model.body_hit("right", home) == ""
    inward = home + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # swung across the robot's front
    hit = model.body_hit("right", inward)
    assert hit.startswith("right_") and ("torso" in hit or "head" in hit)


@pytest.mark.slow
def test_the_two_arm_paper_plan_executes_with_no_arm_contact() -> None:
    from pathlib import Path

    from domains.skills import read_skill_script
    from executor import teaching
    from executor.execution import execute_plan, prepare
    from planner.load import load_domain
    from planner.model import Problem
    from planner.reader import load_text
    from planner.solve import plan

    root = Path(__file__).resolve().parents[2] / "domains" / "assembly"
    problem, errors = load_text((root / "problems/paper-two-arms.pddl").read_text(), file="paper-two-arms.pddl")
    assert not errors and isinstance(problem, Problem)
    result = plan(load_domain(root / "domain.pddl"), problem, planner="fast-downward", timeout=60.0)
    assert result.plan is not None
    cat = load_catalogue()
    task = prepare(result.plan, read_skill_script(root / "scenarios/paper.json"), cat, lambda: teaching.cached(cat))
    assert {s.arm for s in task.steps} == {"left", "right"}
    (report,) = execute_plan(task, baxter.load(), trials=1, seed=0)  # `pad execute`'s default scene
    assert report.success, report.failure
    assert report.extra["arms"]["arm_contacts"] == 0


def test_clearance_to_objects_where_they_are_observed(cell: Cell) -> None:
    c = cell.coordinator
    assert c is not None
    home = cell.drivers["right"].q()  # where it stands (parked)
    hand = cell.drivers["right"].gripper_pose()
    at_hand = {"bolt": trans(0.0, 0.0, -0.02) @ hand}  # observed just below the grasp centre
    far = {"bolt": trans(0.6, 0.5, -0.15)}
    assert c.clearance.to_objects("right", home[None], at_hand, 0.05).distance < 0.01
    assert c.clearance.to_objects("right", home[None], far, 0.05).distance == 0.05
    assert c.clearance.to_objects("right", home[None], {}, 0.05).distance == 0.05
