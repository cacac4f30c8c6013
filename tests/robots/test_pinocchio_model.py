"""Pinocchio helpers: duplicate frame names are made unique so reduced models can be built."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pinocchio as pin
import pytest

import robots
from robots import pinocchio_model
from robots.mjcf import urdf_from_mujoco

# a fixed joint named like its child link, with a frame below it, as in Rethink's URDF
DUPLICATE_URDF = """<robot name="dup">
  <link name="base"/>
  <link name="upper"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="hand"><inertial><mass value="0.1"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="other"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="hand" type="fixed"><parent link="upper"/><child link="hand"/><origin xyz="0 0 0.3"/></joint>
  <link name="camera"/>
  <joint name="camera" type="fixed"><parent link="hand"/><child link="camera"/><origin xyz="0.05 0 0"/></joint>
  <joint name="j2" type="revolute"><parent link="base"/><child link="other"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_duplicate_frame_names_break_reduced_models_until_renamed(tmp_path: Path) -> None:
    urdf = tmp_path / "dup.urdf"
    urdf.write_text(DUPLICATE_URDF)
    raw = pin.buildModelFromUrdf(str(urdf))
    with pytest.raises(ValueError, match="Several frames match"):
        pin.buildReducedModel(raw, [raw.getJointId("j1")], pin.neutral(raw))
    fixed = pinocchio_model.from_urdf(urdf)
    reduced = pin.buildReducedModel(fixed, [fixed.getJointId("j1")], pin.neutral(fixed))
    assert reduced.nq == 1
    names = [f.name for f in reduced.frames]
    assert len(names) == len(set(names))
    assert reduced.frames[reduced.getFrameId("hand")].type == pin.FrameType.BODY


def test_urdf_export_keeps_limits_and_masses_of_the_mjcf() -> None:
    robot = robots.load("baxter")
    m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    model = pin.buildModelFromXML(urdf_from_mujoco(m))
    jid = model.getJointId("left_s1")
    iq = model.joints[jid].idx_q
    assert model.lowerPositionLimit[iq] == pytest.approx(-2.147)
    assert model.upperPositionLimit[iq] == pytest.approx(1.047)
    assert model.upperEffortLimit[iq] == pytest.approx(100.0)
    assert model.upperVelocityLimit[iq] == pytest.approx(1.5)
    total = sum(model.inertias[i].mass for i in range(model.njoints))
    assert total == pytest.approx(float(m.body_mass.sum()), rel=1e-9)


def test_arm_model_rejects_unknown_arm() -> None:
    with pytest.raises(KeyError, match="unknown arm 'middle'; known: left, right"):
        pinocchio_model.arm_model(robots.load("baxter"), "middle")
