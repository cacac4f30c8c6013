"""The Baxter MJCF files load, step, and carry the names and limits the rest of PAD relies on."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import robots
from robots.baxter import mujoco_model

MODEL_FILES = sorted((Path(robots.__file__).parent).glob("*/*.xml"))


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_model_file_loads_and_steps(path: Path) -> None:
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, 200)
    assert np.isfinite(d.qpos).all()
    assert d.time == pytest.approx(200 * m.opt.timestep)


def test_robot_protocol_names_exist_in_model() -> None:
    robot = robots.load("baxter")
    assert isinstance(robot, robots.Robot)
    m = mujoco_model.model()
    for arm in robot.arms.values():
        assert len(arm.joints) == 7
        assert m.site(arm.site).id >= 0
        for j, q in zip(arm.joints, arm.home, strict=True):
            lo, hi = m.jnt_range[m.joint(j).id]
            assert lo <= q <= hi
            assert m.actuator(j).id >= 0
            assert m.sensor(f"{j}_torque").id >= 0


def test_actuator_force_limits_follow_urdf_efforts() -> None:
    m = mujoco_model.model(scene=False)
    expected = {"s0": 50, "s1": 100, "e0": 50, "e1": 50, "w0": 15, "w1": 15, "w2": 15}
    for side in ("left", "right"):
        for suffix, effort in expected.items():
            a = m.actuator(f"{side}_{suffix}")
            assert tuple(a.forcerange) == (-effort, effort)
            np.testing.assert_allclose(a.ctrlrange, m.jnt_range[m.joint(f"{side}_{suffix}").id])
    vel = mujoco_model.velocity_limits(m)
    assert vel["left_s0"] == 1.5 and vel["right_w2"] == 4.0


def test_home_pose_is_held_without_contacts() -> None:
    m = mujoco_model.model()
    d = mujoco_model.home_data(m)
    home = robots.load("baxter").home()
    mujoco.mj_step(m, d, 500)
    for name, q in home.items():
        assert d.qpos[m.joint(name).qposadr[0]] == pytest.approx(q, abs=2e-3)
    robot_contacts = [
        c for c in d.contact[: d.ncon] if m.geom_bodyid[c.geom1] != 0 or m.geom_bodyid[c.geom2] != 0
    ]
    assert robot_contacts == []


def test_gripper_closes_and_opens() -> None:
    m = mujoco_model.model()
    d = mujoco_model.home_data(m)
    act = m.actuator("left_gripper").id
    jl = m.joint("left_l_finger_joint").qposadr[0]
    jr = m.joint("left_r_finger_joint").qposadr[0]
    d.ctrl[act] = 0.0
    mujoco.mj_step(m, d, 300)
    assert d.qpos[jl] < 2e-3 and d.qpos[jr] < 2e-3
    d.ctrl[act] = 0.02
    mujoco.mj_step(m, d, 300)
    assert d.qpos[jl] == pytest.approx(0.02, abs=2e-3)
    assert d.qpos[jr] == pytest.approx(d.qpos[jl], abs=1e-3)


def test_spec_accepts_runtime_parts_on_the_workstation() -> None:
    spec = mujoco_model.spec()
    body = spec.worldbody.add_body(name="probe", pos=[0.65, 0.0, -0.15 + 0.02])
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.02], mass=0.1)
    m = spec.compile()
    d = mujoco_model.home_data(m)
    mujoco.mj_step(m, d, 500)
    # the box rests on the table top (z = -0.15) instead of falling through it
    assert d.body("probe").xpos[2] == pytest.approx(-0.15 + 0.02, abs=2e-3)


def test_home_keyframe_matches_load_home() -> None:
    m = mujoco_model.model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    for name, q in robots.load("baxter").home().items():
        assert d.qpos[m.joint(name).qposadr[0]] == pytest.approx(q)
        aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert d.ctrl[aid] == pytest.approx(q)


def test_joint_torque_sensors_see_a_push_on_the_gripper() -> None:
    m = mujoco_model.model()
    d = mujoco_model.home_data(m)
    mujoco.mj_step(m, d, 200)
    quiet = d.sensor("left_s1_torque").data[0]
    quiet_force = d.sensor("left_wrist_force").data.copy()  # the gripper's weight
    body = m.body("left_hand").id
    d.xfrc_applied[body, 2] = -30.0  # 30 N down on the hand
    mujoco.mj_step(m, d, 300)
    loaded = d.sensor("left_s1_torque").data[0]
    # 30 N with a lever arm of about 0.26 m about the shoulder pitch axis at home: about 8 N m
    assert 5.0 < abs(loaded - quiet) < 12.0
    assert np.linalg.norm(d.sensor("left_wrist_force").data - quiet_force) == pytest.approx(
        30.0, rel=0.1
    )


def test_robot_description_pickles_and_hashes_for_parallel_trials() -> None:
    import pickle

    robot = robots.load("baxter")
    copy = pickle.loads(pickle.dumps(robot))
    assert copy == robot and hash(copy) == hash(robot)
    with pytest.raises(TypeError):
        copy.arms["left"] = copy.arms["right"]  # type: ignore[index]
