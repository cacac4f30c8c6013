"""executor.ik.solve reaches forward-kinematics targets, respects limits, fails cleanly."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import robots
from domains.errors import IKError
from executor import ik
from robots.baxter import mujoco_model

ROBOT = robots.load("baxter")


def _mujoco_site_pose(arm: str, q: np.ndarray) -> np.ndarray:
    """The arm's gripper-site pose (4x4, base frame) computed by MuJoCo, independent of the IK's model."""
    m = mujoco_model.model(scene=False)
    d = mujoco.MjData(m)
    mujoco_model.set_joints(m, d, dict(zip(ROBOT.arms[arm].joints, q, strict=True)), ctrl=False)
    mujoco.mj_kinematics(m, d)
    T = np.eye(4)
    T[:3, :3] = d.site(ROBOT.arms[arm].site).xmat.reshape(3, 3)
    T[:3, 3] = d.site(ROBOT.arms[arm].site).xpos
    return T


def _random_arm_q(rng: np.random.Generator, arm: str) -> np.ndarray:
    s = ik.solver(ROBOT, ROBOT.arms[arm].site)
    return rng.uniform(s.lower, s.upper)


@pytest.mark.parametrize("arm", ["left", "right"])
def test_reaches_forward_kinematics_targets_within_tolerance(arm: str) -> None:
    rng = np.random.default_rng(7)
    site = ROBOT.arms[arm].site
    solved = 0
    for _ in range(20):
        T = _mujoco_site_pose(arm, _random_arm_q(rng, arm))
        # generous budget: the test checks correctness, not speed, on a shared machine
        r = ik.solve(ROBOT, site, T, timeout=0.5)
        if r.success:
            solved += 1
            T_got = _mujoco_site_pose(arm, r.q)
            assert np.linalg.norm(T_got[:3, 3] - T[:3, 3]) < 1e-5 + 1e-7
            cos = (np.trace(T_got[:3, :3].T @ T[:3, :3]) - 1) / 2
            assert np.arccos(np.clip(cos, -1, 1)) < 1e-5 + 1e-6
            assert r.error_pos <= 1e-5 and r.error_rot <= 1e-5
    assert solved == 20


def test_solutions_respect_joint_limits() -> None:
    rng = np.random.default_rng(3)
    s = ik.solver(ROBOT, "left_gripper")
    for _ in range(20):
        T = _mujoco_site_pose("left", _random_arm_q(rng, "left"))
        r = ik.solve(ROBOT, "left_gripper", T, q_seed=rng.uniform(s.lower, s.upper), timeout=0.5)
        assert r.q.shape == (7,)
        assert np.all(r.q >= s.lower - 1e-12) and np.all(r.q <= s.upper + 1e-12)


def test_unreachable_target_fails_cleanly_with_closest_configuration() -> None:
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.0]  # 3 m in front of the base: beyond the 1.2 m reach
    r = ik.solve(ROBOT, "right_gripper", T, timeout=0.01)
    assert r.success is False
    assert r.error_pos > 1.0
    assert r.iterations > 0
    s = ik.solver(ROBOT, "right_gripper")
    assert np.all(r.q >= s.lower) and np.all(r.q <= s.upper)


def test_rejects_unknown_site_listing_known_sites() -> None:
    with pytest.raises(IKError, match="unknown site 'left_hand'.*left_gripper, right_gripper"):
        ik.solve(ROBOT, "left_hand", np.eye(4))


def test_rejects_target_that_is_not_a_rigid_transform() -> None:
    with pytest.raises(IKError, match="4x4"):
        ik.solve(ROBOT, "left_gripper", np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(IKError, match="rigid"):
        ik.solve(ROBOT, "left_gripper", bad)


def test_rejects_unknown_backend() -> None:
    with pytest.raises(IKError, match="unknown IK backend 'kdl'; known: mink, pinocchio-dls"):
        ik.solve(ROBOT, "left_gripper", np.eye(4), backend="kdl")


def test_same_query_gives_the_same_answer() -> None:
    rng = np.random.default_rng(11)
    T = _mujoco_site_pose("left", _random_arm_q(rng, "left"))
    a = ik.solve(ROBOT, "left_gripper", T, timeout=0.5)
    ik.solve(
        ROBOT, "left_gripper", _mujoco_site_pose("left", _random_arm_q(rng, "left")), timeout=0.5
    )
    b = ik.solve(ROBOT, "left_gripper", T, timeout=0.5)
    assert a.success and b.success
    np.testing.assert_array_equal(a.q, b.q)
    assert a.iterations == b.iterations


def test_result_is_frozen_and_q_read_only() -> None:
    T = _mujoco_site_pose("right", np.array(ROBOT.arms["right"].home))
    r = ik.solve(ROBOT, "right_gripper", T, q_seed=np.array(ROBOT.arms["right"].home))
    assert r.success and r.iterations == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.success = False  # type: ignore[misc]
    with pytest.raises(ValueError):
        r.q[0] = 0.0


def test_mink_backend_reaches_an_easy_target() -> None:
    home = np.array(ROBOT.arms["left"].home)
    q_goal = home + 0.1
    T = _mujoco_site_pose("left", q_goal)
    r = ik.solve(
        ROBOT,
        "left_gripper",
        T,
        q_seed=home,
        backend="mink",
        tol_pos=1e-4,
        tol_rot=1e-3,
        timeout=1.0,
    )
    assert r.success
    assert r.error_pos <= 1e-4
