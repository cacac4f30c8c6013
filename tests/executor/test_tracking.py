"""executor.tracking follows pose trajectories with mink within limits and clear of the table."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import robots
from domains.errors import IKError
from executor import tracking
from robots.baxter import TABLE_TOP_Z, mujoco_model
from robots.mjcf import velocity_limits

ROBOT = robots.load("baxter")
DT = 0.01


def _home_site_pose(arm: str) -> np.ndarray:
    m = mujoco_model.model(scene=False)
    d = mujoco.MjData(m)
    mujoco_model.set_joints(m, d, ROBOT.home(), ctrl=False)
    mujoco.mj_kinematics(m, d)
    T = np.eye(4)
    T[:3, :3] = d.site(f"{arm}_gripper").xmat.reshape(3, 3)
    T[:3, 3] = d.site(f"{arm}_gripper").xpos
    return T


def _line(T0: np.ndarray, delta: np.ndarray, n: int) -> np.ndarray:
    poses = np.repeat(T0[None], n, axis=0)
    poses[:, :3, 3] += np.linspace(0.0, 1.0, n)[:, None] * delta
    return poses


def test_follows_a_straight_line_closely_within_velocity_limits() -> None:
    poses = _line(_home_site_pose("left"), np.array([0.1, 0.0, -0.2]), 150)
    r = tracking.track(ROBOT, "left_gripper", poses, np.array(ROBOT.arms["left"].home), DT)
    assert r.q.shape == (150, 7)
    assert r.error_pos.max() < 1e-4
    assert r.error_rot.max() < 1e-3
    vmax = velocity_limits(mujoco_model.model(scene=False))
    limit = np.array([vmax[j] for j in ROBOT.arms["left"].joints])
    assert np.all(np.abs(np.diff(r.q, axis=0)) / DT <= limit + 1e-6)


def test_stops_above_the_table_when_asked_to_go_through_it() -> None:
    T0 = _home_site_pose("right")
    T0[0, 3] = 0.7
    poses = _line(T0, np.array([0.0, 0.0, -0.6]), 200)  # ends 0.2 m below the table top
    tracker = tracking.Tracker(ROBOT, "right_gripper")
    r = tracker.track(poses, np.array(ROBOT.arms["right"].home), DT)
    m = tracker.model
    d = mujoco.MjData(m)
    mujoco_model.set_joints(
        m, d, dict(zip(ROBOT.arms["right"].joints, r.q[-1], strict=True)), ctrl=False
    )
    mujoco.mj_forward(m, d)
    table = m.geom("table_top").id
    touching = [c for c in d.contact[: d.ncon] if table in (c.geom1, c.geom2)]
    assert touching == []
    assert d.site("right_gripper").xpos[2] > TABLE_TOP_Z
    assert r.error_pos[-1] > 0.05  # it did not reach the unreachable end


def test_other_arm_and_head_stay_where_they_were() -> None:
    tracker = tracking.Tracker(ROBOT, "left_gripper", collision=False)
    poses = _line(_home_site_pose("left"), np.array([0.0, 0.1, 0.0]), 50)
    rest = {"right_s0": 0.3, "head_pan": 0.2}
    tracker.track(poses, np.array(ROBOT.arms["left"].home), DT, q_rest=rest)
    m = tracker.model
    q = tracker.configuration.q
    assert q[m.joint("right_s0").qposadr[0]] == pytest.approx(0.3)
    assert q[m.joint("head_pan").qposadr[0]] == pytest.approx(0.2)


def test_rejects_poses_of_the_wrong_shape_and_unknown_sites() -> None:
    with pytest.raises(IKError, match=r"\(n, 4, 4\)"):
        tracking.track(ROBOT, "left_gripper", np.eye(4), np.zeros(7), DT)
    with pytest.raises(IKError, match="unknown site"):
        tracking.track(ROBOT, "torso", np.eye(4)[None], np.zeros(7), DT)
