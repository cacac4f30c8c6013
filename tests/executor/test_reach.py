"""Reach facts from the robot's geometry (executor.reach) and the two-arm paper problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.errors import ExecutionError
from domains.problem import build_problem
from domains.skills import read_skill_script
from executor import teaching
from executor.grounding import ground
from executor.reach import (
    ReachModel,
    check_steps,
    contradictions,
    reach_map,
    scene_objects,
    trans,
)
from executor.scene_file import trial_setup
from planner.plans import parse_plan
from robots import baxter

ROOT = Path(__file__).resolve().parents[2] / "domains" / "assembly"
PAPER = ROOT / "scenarios" / "paper.json"
TWO_ARMS = ROOT / "problems" / "paper-two-arms.pddl"


@pytest.fixture(scope="module")
def world():  # type: ignore[no-untyped-def]
    cat = load_catalogue()
    script = read_skill_script(PAPER)
    robot = baxter.load()
    setup = trial_setup(cat, scene_objects(script, cat), seed=0)
    return cat, script, robot, setup, teaching.cached(cat), ReachModel(robot)


@pytest.fixture(scope="module")
def paper_reach(world):  # type: ignore[no-untyped-def]
    cat, script, robot, setup, prims, model = world
    return reach_map(robot, cat, script, setup.placements, prims, model=model)


def test_paper_two_arms_pddl_is_build_problem_of_the_default_scene(world, paper_reach) -> None:  # type: ignore[no-untyped-def]
    _, script, *_ = world
    body = "".join(line + "\n" for line in TWO_ARMS.read_text().splitlines() if not line.startswith(";"))
    expected = build_problem(script, name="paper-two-arms", grippers=("left-gripper", "right-gripper"),
                             reach=paper_reach.reach)
    assert body == expected


def test_the_right_arm_misses_the_parts_standing_left(paper_reach) -> None:  # type: ignore[no-untyped-def]
    reach = paper_reach.reach
    assert set(reach["left-gripper"]) == set(paper_reach.objects)  # the parts stand on its side
    assert "bolt" in reach["right-gripper"] and "baseboard" in reach["right-gripper"]
    assert "screw" not in reach["right-gripper"]
    missed = {m.subject: m for m in paper_reach.misses if m.arm == "right"}
    assert "screw" in missed and "screw at [" in missed["screw"].message()
    assert missed["screw"].error_m > 1e-3


def test_a_pose_out_of_reach_and_one_at_home(world) -> None:  # type: ignore[no-untyped-def]
    _, _, robot, _, _, model = world
    far = trans(2.0, 0.0, 0.0)
    ok, err = model.pose("left", far)
    assert not ok and err > 0.5
    fresh = ReachModel(robot)  # the answer does not depend on earlier queries or on the clock
    assert fresh.pose("left", far) == (ok, err)


def test_the_pre_check_names_the_step_its_arm_cannot_make(world) -> None:  # type: ignore[no-untyped-def]
    cat, script, _, setup, prims, model = world
    right = ground(parse_plan("(inserting bolt baseboard right-gripper)\n(aligning nut cp3 right-gripper)"), script)
    with pytest.raises(ExecutionError, match=r"step 2 \(aligning nut cp3 right-gripper\): nut at .* right arm's reach"):
        check_steps(right, setup.placements, cat, prims, model)
    left = ground(parse_plan("(inserting bolt baseboard left-gripper)\n(aligning nut cp3 left-gripper)"), script)
    check_steps(left, setup.placements, cat, prims, model)


def test_stated_reach_the_geometry_denies(world, paper_reach) -> None:  # type: ignore[no-untyped-def]
    robot = world[2]
    stated = [("left-gripper", "screw"), ("right-gripper", "screw"), ("right-gripper", "bolt"),
              ("middle-gripper", "bolt"), ("left-gripper", "lid")]
    found = {(c.gripper, c.part): c.why for c in contradictions(stated, paper_reach, robot)}
    assert set(found) == {("right-gripper", "screw"), ("middle-gripper", "bolt"), ("left-gripper", "lid")}
    assert "out of the right arm's reach" in found[("right-gripper", "screw")]


def test_reach_moves_with_the_scene(world) -> None:  # type: ignore[no-untyped-def]
    cat, script, robot, setup, prims, model = world
    # the screw and nut moved to the right side of the board: now the left arm misses them
    placements = dict(setup.placements)
    for part in ("nut", "screw"):
        T = np.array(placements[part])
        T[1, 3] = -T[1, 3]
        placements[part] = T
    rm = reach_map(robot, cat, script, placements, prims, model=model)
    assert "screw" in rm.reach["right-gripper"]
    assert "screw" not in rm.reach["left-gripper"]


def test_the_one_arm_paper_problem_claims_only_what_the_left_arm_can_do(world, paper_reach) -> None:  # type: ignore[no-untyped-def]
    _, script, *_ = world
    paper = ROOT / "problems" / "paper.pddl"
    body = "".join(line + "\n" for line in paper.read_text().splitlines() if not line.startswith(";"))
    left = {"left-gripper": paper_reach.reach["left-gripper"]}
    assert body == build_problem(script, name="paper", reach=left)


def test_the_two_arm_paper_plan_uses_both_grippers_and_passes_the_pre_check(world) -> None:  # type: ignore[no-untyped-def]
    from executor.run import Executor
    from planner.load import load_domain
    from planner.model import Problem
    from planner.reader import load_text
    from planner.solve import plan

    cat, script, robot, setup, prims, _ = world
    problem, errors = load_text(TWO_ARMS.read_text(), file=str(TWO_ARMS))
    assert not errors and isinstance(problem, Problem)
    result = plan(load_domain(ROOT / "domain.pddl"), problem, planner="fast-downward", timeout=60.0)
    assert result.plan is not None, result.status
    steps = ground(result.plan, script)
    assert {s.arm for s in steps} == {"left", "right"}
    # the right arm never acts on the parts it misses where they stand
    assert not {s.part for s in steps if s.arm == "right"} & {"nut", "screw"}
    Executor(cat, setup, prims, robot=robot, seed=0).check_reachable(steps)


def test_grasps_keep_the_finger_tips_above_the_table() -> None:
    import mujoco

    from executor.sim.contacts import part_extent_of
    from executor.skill_poses import FINGER_REACH, TIP_CLEARANCE, grasp_options

    # the pads' reach beyond the grasp centre is the robot model's
    m = mujoco.MjModel.from_xml_path(str(baxter.SCENE_PATH))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mount = d.body("left_tool_mount")
    R = mount.xmat.reshape(3, 3)
    tips = []
    for name in ("left_l_finger", "left_r_finger"):
        for g in np.flatnonzero(m.geom_bodyid == m.body(name).id):
            if m.geom_contype[g] or m.geom_conaffinity[g]:
                local = R.T @ (d.geom_xpos[g] - mount.xpos)
                tips.append(local[2] + m.geom_size[g][2])
    assert tips and abs(max(tips) - FINGER_REACH) < 1e-3
    cat = load_catalogue()
    for oid in ("bolt", "nut", "screw"):
        spec = cat.get(oid)
        lo, _, _ = part_extent_of(spec)
        for G in grasp_options(spec):
            assert (G[:3, 3] + FINGER_REACH * G[:3, 2])[2] >= lo + TIP_CLEARANCE - 1e-9
    nut = cat.get("nut")
    assert grasp_options(nut)[0][2, 3] > np.asarray(nut.grasps[0])[2, 3]  # backed off: the nut is short
    bolt = cat.get("bolt")
    assert np.isclose(grasp_options(bolt)[0][2, 3], np.asarray(bolt.grasps[0])[2, 3])  # the bolt's head is high enough


def test_a_straight_approach_stays_on_its_ik_branch(world) -> None:  # type: ignore[no-untyped-def]
    from domains.se3 import rot_x_T
    from executor.reach_ik import LINE_JUMP, Need

    _, _, _, _, _, model = world
    above = trans(0.65, 0.15, 0.0) @ rot_x_T(np.pi)
    down = trans(0.0, 0.0, -0.08) @ above
    q0 = model.joints("left", above)
    assert q0 is not None
    q1 = model.joints_near("left", down, q0)
    assert q1 is not None and np.abs(q1 - q0).max() < 4 * LINE_JUMP  # the same branch, 8 cm lower
    assert model.meets("left", Need("x", "bolt", ((above, down),), straight=True)) is None
    far = trans(2.0, 0.0, 0.0) @ above
    miss = model.meets("left", Need("x", "bolt", ((above, far),), straight=True))
    assert miss is not None and "out of the left arm's reach" in miss.message()
